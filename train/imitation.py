"""The imitation phase before RL (``imitation.kind``, ``IL+A3C`` etc.): the actor (and a shared
torso) from a behaviour cloning or a GAIL run, the critic as initialised."""

from __future__ import annotations

from collections.abc import Callable

from train import bc, gail
from train.config import Config, replace
from train.trainer import no_pretraining


def _actor_of(trained: dict, params: dict) -> dict:
    return {k: (params[k] if k == "critic" else trained[k]) for k in params}


def pretrainer(config: Config) -> Callable:
    """``pretrain(env, expert, ac, params, key, hyper) -> params`` of ``config``'s imitation phase,
    traceable inside an algorithm's ``init``."""
    i = config.imitation
    if i.kind == "none":
        return no_pretraining
    if i.kind == "bc":
        def by_bc(env, expert, ac, params, key, h):
            trained, _ = bc.train(params, ac.logits, expert, key, steps=i.steps, batch_size=i.batch_size, lr=h["lr"])
            return _actor_of(trained, params)

        return by_bc
    sub = replace(config, algo={"name": "gail"}, imitation={"kind": "none"},
                  train={"total_steps": i.steps, "chunks": 1, "sweep": {}})

    def by_gail(env, expert, ac, params, key, h):
        runner, _ = gail.make_train(sub, env, expert)(key, h)
        return _actor_of(runner.params, params)

    return by_gail
