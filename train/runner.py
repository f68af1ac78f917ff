"""The typed state a training program carries from update to update, one lane (seed, sweep member).

``Runner`` holds what every algorithm carries; an algorithm with more state subclasses it
(``gail.GailRunner``: the discriminator; ``sac.SacRunner``: the replay buffer). Checkpoints
written before the runner was typed kept those extra fields in a dict ``extra``; ``legacy_tree``
and ``from_legacy`` translate a runner to and from that layout so such runs still resume.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import jax
from flax import struct

from train.rollout import RunningEpisodes


@struct.dataclass
class Runner:
    """Everything a run carries from update to update (one lane)."""

    params: Any  # actor-critic params, or sac.SACState
    opt_state: Any
    env_state: Any
    obs: Any
    stats: RunningEpisodes
    key: jax.Array
    updates: jax.Array
    hyper: dict  # this lane's float hyper-parameters (train.hyper), () -> float32

    #: Fields of a subclass that checkpoints of the untyped runner kept under ``extra``.
    LEGACY_EXTRA: ClassVar[tuple[str, ...]] = ()


def legacy_tree(runner: Runner) -> dict[str, Any]:
    """``runner`` in the layout of the untyped runner: its own fields, the subclass's under ``extra``."""
    own = {f.name: getattr(runner, f.name) for f in dataclasses.fields(runner) if f.name not in runner.LEGACY_EXTRA}
    return {**own, "extra": {name: getattr(runner, name) for name in runner.LEGACY_EXTRA}}


def from_legacy(template: Runner, tree: dict[str, Any]) -> Runner:
    """The runner of ``template``'s type from a tree in the untyped layout (``legacy_tree``)."""
    own = {k: v for k, v in tree.items() if k != "extra"}
    return type(template)(**own, **tree["extra"])
