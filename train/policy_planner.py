"""Plan with a trained policy: greedy rollout, beam search or best-of-K sampling (``train.beam``)
of a checkpoint's network on one task or a suite; the shipped checkpoints of
``experiments/checkpoints/nN/`` when no checkpoint is named."""

from __future__ import annotations

import functools
from pathlib import Path

from envs.bank import bank_from_tasks
from envs.env import EnvParams, from_bank
from reconfig.core import rules
from reconfig.core.io import FormatError
from reconfig.core.task import Plan, Task
from train.beam import COST_RANKINGS, SearchOptions, run_search
from train.checkpoint import load_policy, load_spec
from train.cost_to_go import load_cost_model
from train.networks import EnvSpec, make_actor_critic
from train.shipped import SHIPPED_POLICIES, shipped_policy


def shipped_checkpoint(n_modules: int) -> Path:
    """The shipped checkpoint for ``n_modules`` modules; FormatError naming those that exist."""
    folder = shipped_policy(n_modules)
    if folder is not None:
        return folder
    have = sorted(p.name for p in SHIPPED_POLICIES.glob("n*") if (p / "config.json").is_file())
    raise FormatError(f"no shipped policy for {n_modules} modules in {SHIPPED_POLICIES} (there are: "
                      f"{', '.join(have) or 'none'}); name one with --checkpoint DIR")


@functools.lru_cache(maxsize=4)
def _load(checkpoint_dir: str):
    config, policy = load_policy(checkpoint_dir)
    return config, policy, load_spec(checkpoint_dir)


@functools.lru_cache(maxsize=8)
def _network(checkpoint_dir: str, n_modules: int):
    """The checkpoint's ActorCritic for N modules (one object per N, so jitted searches are reused)."""
    config, _policy, spec = _load(checkpoint_dir)
    return make_actor_critic(config.network, EnvSpec(n_modules, spec["n_rolls"], len(spec["type_names"])))


def _checked(task_list, checkpoint_dir: str):
    config, _policy, spec = _load(checkpoint_dir)
    names = tuple(spec["type_names"])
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
    return config, names


def policy_env(task_list, checkpoint_dir: str | Path, max_steps: int | None = None):
    """(env over ``task_list`` in the checkpoint's type vocabulary, logits function, params)."""
    env, ac, params = policy_network(task_list, checkpoint_dir, max_steps)
    return env, ac.logits, params


def policy_network(task_list, checkpoint_dir: str | Path, max_steps: int | None = None):
    """(env over ``task_list``, the checkpoint's ``ActorCritic``, its params); FormatError when a
    task does not fit the policy (unknown type names, roll setting, N of a paper network)."""
    checkpoint_dir = str(checkpoint_dir)
    config, names = _checked(task_list, checkpoint_dir)
    _config, policy, spec = _load(checkpoint_dir)
    n = task_list[0].n_modules
    params = EnvParams(max_steps=max_steps or config.env.max_steps)
    env = from_bank(bank_from_tasks(task_list, names), n_modules=n, roll_actions=spec["n_rolls"] == 4,
                    type_names=names, params=params)
    return env, _network(checkpoint_dir, n), policy["params"]


def search_options(checkpoint_dir: str | Path, max_steps: int | None = None, **options) -> SearchOptions:
    """``SearchOptions`` with the checkpoint's training episode length as the default step limit."""
    config, _policy, _spec = _load(str(checkpoint_dir))
    return SearchOptions(max_steps=max_steps or config.env.max_steps, **options)


def search_suite(task_list, checkpoint_dir: str | Path, opt: SearchOptions, seed: int = 0,
                 cost_checkpoint: str | Path | None = None):
    """``train.beam.run_search`` of the checkpoint on a list of same-size tasks (host arrays);
    ``cost_checkpoint``: the cost-to-go run folder (``train.cost_to_go``) of the cost rankings."""
    env, ac, params = policy_network(task_list, checkpoint_dir, opt.max_steps)
    if opt.rank == "logp+value" and not {"critic", "shared"} & set(params):
        raise FormatError(f"{checkpoint_dir}: the policy has no value head (trained with SAC?); use --rank logp")
    if (opt.rank in COST_RANKINGS) != (cost_checkpoint is not None):
        raise FormatError(f"rank {opt.rank}: " + ("needs a cost-to-go run folder (--cost-checkpoint DIR)"
                                                   if cost_checkpoint is None else
                                                   "takes no --cost-checkpoint (use --rank cost or logp+cost)"))
    cost = None if cost_checkpoint is None else load_cost_model(str(cost_checkpoint))
    return run_search(env.replace(source=None), ac, params, task_list, opt, seed, cost)


def plan_with_policy(task: Task, checkpoint_dir: str | Path | None = None, max_steps: int | None = None,
                     cost_checkpoint: str | Path | None = None, **options) -> Plan:
    """The policy's plan for ``task`` as a ``Plan`` (planner ``policy``): the greedy rollout, or
    with ``width``/``samples`` (and ``rank``, ``value_weight``, ``temperature``) the search of
    ``train.beam``. ``checkpoint_dir`` None takes the shipped checkpoint for the task's N;
    ``cost_checkpoint`` is the cost-to-go of ``rank="cost"`` or ``"logp+cost"``.

    ``extra`` holds ``solved``, ``checkpoint`` and ``nodes``; an unsolved plan (the step limit or
    a dead end) is returned with ``solved: false`` so callers can report it.
    """
    checkpoint_dir = str(shipped_checkpoint(task.n_modules) if checkpoint_dir is None else checkpoint_dir)
    opt = search_options(checkpoint_dir, max_steps, **options)
    out = search_suite([task], checkpoint_dir, opt, cost_checkpoint=cost_checkpoint)
    moves = int(out["moves"][0])
    actions = tuple(rules.unflatten(task, int(a)) for a in out["actions"][0][:moves])
    check = rules.check_plan(task, actions)
    return Plan(task.name, "policy", actions,
                {"solved": bool(check.solved), "checkpoint": checkpoint_dir, "nodes": int(out["nodes"][0])})
