"""Each algorithm's training program by name (``algo.name``): ``make_train(config, env, expert)``."""

from __future__ import annotations

from envs.env import Env
from train import a2c, bc, data, gail, imitation, ppo, sac
from train.config import Config
from train.trainer import Trainer

#: ``algo.name`` -> ``make_train(config, env, expert, pretrain)`` beside that algorithm's loss.
FACTORIES = {"a2c": a2c.make_train, "ppo": ppo.make_train, "gail": gail.make_train, "sac": sac.make_train,
             "bc": bc.make_train}


def make_train(config: Config, env: Env | None = None, expert: dict | None = None) -> Trainer:
    """The training program of ``config`` on ``env`` with ``expert`` pairs (``train.data``; made
    from the config when not given), the imitation phase (``train.imitation``) included."""
    if env is None:
        env, made = data.prepare(config)
        expert = made if expert is None else expert
    elif expert is None:
        expert = data.make_expert(config, env)
    return FACTORIES[config.algo.name](config, env, expert, imitation.pretrainer(config))
