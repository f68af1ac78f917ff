"""Plan with a trained policy: greedy rollout of the checkpoint's actor on one task."""

from __future__ import annotations

import functools
from pathlib import Path

from envs.bank import bank_from_tasks
from envs.env import EnvParams, from_bank
from reconfig import rules
from reconfig.task import FormatError, Plan, Task
from train.checkpoint import load_policy, load_spec
from train.evaluate import evaluate
from train.networks import EnvSpec, make_actor_critic


@functools.lru_cache(maxsize=4)
def _load(checkpoint_dir: str):
    config, policy = load_policy(checkpoint_dir)
    return config, policy, load_spec(checkpoint_dir)


def policy_env(task_list, checkpoint_dir: str | Path, max_steps: int | None = None):
    """(env over ``task_list`` in the checkpoint's type vocabulary, logits function, params)."""
    config, policy, spec = _load(str(checkpoint_dir))
    names = tuple(spec["type_names"])
    n = task_list[0].n_modules
    for task in task_list:
        unknown = sorted(set(task.types) - set(names))
        if unknown:
            raise FormatError(f"{task.name}: types {unknown} were not seen in training ({', '.join(names)})")
        if (4 if task.roll_actions else 1) != spec["n_rolls"]:
            raise FormatError(f"{task.name}: roll_actions={task.roll_actions} but the policy was trained with "
                              f"{'roll actions' if spec['n_rolls'] == 4 else 'no roll actions'}")
        if config.network.kind == "paper" and task.n_modules != spec["n_modules"]:
            raise FormatError(f"{task.name}: {task.n_modules} modules, but the paper network was trained for "
                              f"{spec['n_modules']} (the attention network works for any N)")
    params = EnvParams(max_steps=max_steps or config.env.max_steps)
    env = from_bank(bank_from_tasks(task_list, names), n_modules=n, roll_actions=spec["n_rolls"] == 4,
                    type_names=names, params=params)
    ac = make_actor_critic(config.network, EnvSpec(n, spec["n_rolls"], len(names)))
    return env, ac.logits, policy["params"]


def plan_with_policy(task: Task, checkpoint_dir: str | Path, max_steps: int | None = None) -> Plan:
    """The greedy policy's moves on ``task`` as a ``Plan`` (planner ``policy``).

    ``extra`` holds ``solved`` and ``checkpoint``; an unsolved plan (the policy ran out of steps
    or reached a dead end) is returned with ``solved: false`` so callers can report it.
    """
    env, logits, params = policy_env([task], checkpoint_dir, max_steps)
    out = evaluate(env, logits, params, [task])
    moves = int(out["moves"][0])
    actions = tuple(rules.unflatten(task, int(a)) for a in out["actions"][0][:moves])
    check = rules.check_plan(task, actions)
    return Plan(task.name, "policy", actions, {"solved": bool(check.solved), "checkpoint": str(checkpoint_dir)})
