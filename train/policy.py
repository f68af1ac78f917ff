"""A trained policy as one object: ``Policy.load(run_dir)`` reads a run directory's
``config.json``, ``spec.json`` (N, the roll axis, the type vocabulary) and the latest
checkpoint's policy item, and plans (``plan``, ``search``: ``train.beam``) or evaluates
(``evaluate``: ``train.evaluate``) on tasks of that vocabulary."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from envs.bank import bank_from_tasks
from envs.env import Env, EnvParams, from_bank
from envs.mask import MAX_MODULES
from reconfig.arm.feasibility import with_arm_mask
from reconfig.core import rules
from reconfig.core.io import FormatError
from reconfig.core.successors import MoveModel
from reconfig.core.task import Plan, SuiteEntry, Task
from reconfig.plan.shorten import shorten
from train.beam import COST_RANKINGS, SearchOptions, run_search
from train.checkpoint import load_config, load_policy, load_spec
from train.config import Config
from train.cost_to_go import load_cost_model
from train.evaluate import evaluate
from train.networks import ActorCritic, EnvSpec, make_actor_critic


@dataclasses.dataclass(frozen=True, eq=False)
class Policy:
    """A run's config, its env spec (``spec.json``) and the policy parameters of its latest checkpoint."""

    run_dir: Path
    config: Config
    spec: dict[str, Any]
    params: dict
    _networks: dict = dataclasses.field(default_factory=dict, init=False, repr=False)

    @classmethod
    def load(cls, run_dir: str | Path) -> Policy:
        """The policy of ``run_dir``; FormatError naming the directory when it holds no run
        (no directory, no ``config.json`` or ``spec.json``, no readable checkpoint)."""
        run_dir = Path(run_dir)
        if not run_dir.is_dir():
            raise FormatError(f"{run_dir}: no such training run directory")
        load_config(run_dir)
        spec = load_spec(run_dir)
        config, item = load_policy(run_dir)
        return cls(run_dir, config, spec, item["params"])

    @property
    def n_modules(self) -> int:
        return int(self.spec["n_modules"])

    @property
    def n_rolls(self) -> int:
        return int(self.spec["n_rolls"])

    @property
    def type_names(self) -> tuple[str, ...]:
        return tuple(self.spec["type_names"])

    @property
    def has_value_head(self) -> bool:
        return bool({"critic", "shared"} & set(self.params))

    def network(self, n_modules: int) -> ActorCritic:
        """The policy's ``ActorCritic`` for N modules (one object per N, so jitted searches are reused)."""
        if n_modules not in self._networks:
            spec = EnvSpec(n_modules, self.n_rolls, len(self.type_names))
            self._networks[n_modules] = make_actor_critic(self.config.network, spec)
        return self._networks[n_modules]

    def check(self, tasks: Sequence[Task]) -> None:
        """FormatError (naming the task and this run) when a task does not fit the policy:
        type names outside its vocabulary, another roll setting, another N of a paper network."""
        names = self.type_names
        for task in tasks:
            unknown = sorted(set(task.types) - set(names))
            if unknown:
                raise FormatError(f"{task.name}: types {unknown} were not seen in training the policy of "
                                  f"{self.run_dir} (its types: {', '.join(names)})")
            if task.n_rolls != self.n_rolls:
                raise FormatError(f"{task.name}: roll_actions={task.roll_actions} but the policy of {self.run_dir} "
                                  f"was trained with {'roll actions' if self.n_rolls == 4 else 'no roll actions'}")
            if self.config.network.kind == "paper" and task.n_modules != self.n_modules:
                raise FormatError(f"{task.name}: {task.n_modules} modules, but the paper network of {self.run_dir} "
                                  f"was trained for {self.n_modules} (the attention network works for any N)")

    def env(self, tasks: Sequence[Task], max_steps: int | None = None) -> Env:
        """An env over ``tasks`` (same N) in the policy's type vocabulary, with its training
        episode length unless ``max_steps`` is given, its arm mask when trained with one, and its
        action form (``env.actions``; the factorised one beyond the dense form's 32 modules: the
        same rules and masks)."""
        self.check(tasks)
        params = EnvParams(max_steps=max_steps or self.config.env.max_steps)
        n = tasks[0].n_modules
        actions = "factored" if n > MAX_MODULES else self.config.env.actions
        env = from_bank(bank_from_tasks(tasks, self.type_names), n_modules=n,
                        roll_actions=self.n_rolls == 4, type_names=self.type_names, params=params, actions=actions)
        return with_arm_mask(env, self.config.env.arm_mask)

    def evaluate(self, tasks: Sequence[Task | SuiteEntry], max_steps: int | None = None, *, seed: int = 0,
                 no_revisit: bool = True) -> dict[str, np.ndarray]:
        """Greedy episodes of every task in one vmapped program (``train.evaluate.evaluate``)."""
        env = self.env([t.task if isinstance(t, SuiteEntry) else t for t in tasks], max_steps)
        return evaluate(env, self.network(env.n_modules).logits, self.params, tasks, seed=seed, no_revisit=no_revisit)

    def search_options(self, max_steps: int | None = None, **options) -> SearchOptions:
        """``SearchOptions`` with the training episode length as the default step limit."""
        return SearchOptions(max_steps=max_steps or self.config.env.max_steps, **options)

    def search(self, tasks: Sequence[Task], opt: SearchOptions, seed: int = 0,
               cost_checkpoint: str | Path | None = None) -> dict[str, np.ndarray]:
        """``train.beam.run_search`` of the policy on a list of same-size tasks (host arrays);
        ``cost_checkpoint``: the cost-to-go run folder (``train.cost_to_go``) of the cost rankings."""
        env = self.env(tasks, opt.max_steps)
        if opt.rank == "logp+value" and not self.has_value_head:
            raise FormatError(f"{self.run_dir}: the policy has no value head (trained with SAC?); use --rank logp")
        if (opt.rank in COST_RANKINGS) != (cost_checkpoint is not None):
            raise FormatError(f"rank {opt.rank}: " + ("needs a cost-to-go run folder (--cost-checkpoint DIR)"
                                                       if cost_checkpoint is None else
                                                       "takes no --cost-checkpoint (use --rank cost or logp+cost)"))
        cost = None if cost_checkpoint is None else load_cost_model(str(cost_checkpoint))
        return run_search(env.replace(source=None), self.network(env.n_modules), self.params, tasks, opt, seed, cost)

    def plan(self, task: Task, max_steps: int | None = None, cost_checkpoint: str | Path | None = None,
             shortened: bool = True, **options) -> Plan:
        """The policy's plan for ``task`` as a ``Plan`` (planner ``policy``): the greedy rollout, or
        with ``width``/``samples`` (and ``rank``, ``value_weight``, ``temperature``) the search of
        ``train.beam`` (``cost_checkpoint`` for the cost rankings); a solved plan goes through
        ``shorten`` unless ``shortened`` is False. ``extra`` holds ``solved``, ``checkpoint``,
        ``nodes`` and ``found_moves`` (before the shortening); an unsolved plan (the step limit or
        a dead end) comes back with ``solved: false``."""
        out = self.search([task], self.search_options(max_steps, **options), cost_checkpoint=cost_checkpoint)
        found = self.found_actions(task, out)
        solved = bool(rules.check_plan(task, found).solved)
        actions = self.shorten(task, found) if solved and shortened else found
        return Plan(task.name, "policy", actions, {"solved": solved, "checkpoint": str(self.run_dir),
                                                   "nodes": int(out["nodes"][0]), "found_moves": len(found)})

    @staticmethod
    def found_actions(task: Task, out: dict[str, np.ndarray], lane: int = 0) -> tuple:
        """The moves that lane ``lane`` of a ``search``/``evaluate`` result took, as rule actions."""
        return tuple(rules.unflatten(task, int(a)) for a in out["actions"][lane][:int(out["moves"][lane])])

    def shorten(self, task: Task, actions) -> tuple:
        """A solved plan of ``task`` with pairs of moves merged (``reconfig.plan.shorten``, as the
        greedy planner does), or as it is for a policy trained under the arm mask, whose every
        move the arm can make (merged moves would need that check again)."""
        return tuple(actions) if self.config.env.arm_mask else shorten(MoveModel(task), actions)


@functools.lru_cache(maxsize=4)
def _cached(run_dir: str) -> Policy:
    return Policy.load(run_dir)


def loaded(run_dir: str | Path) -> Policy:
    """``Policy.load`` kept for the process (the last four run directories), for planning many
    tasks one call at a time without reading the checkpoint or compiling again."""
    return _cached(str(run_dir))
