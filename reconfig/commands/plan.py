"""``reconfig plan TASK --planner {astar,wastar,greedy,policy} [--arm-aware]``: plan a task, print the moves."""

from __future__ import annotations

from reconfig.commands.errors import InputError
from reconfig.commands.planners import PLANNERS, plan
from reconfig.core import lattice
from reconfig.core.task import load_task, save_plan
from reconfig.plan.search import HEURISTICS


def register(sub) -> None:
    parser = sub.add_parser("plan", help="plan a task with a search planner or a trained policy")
    parser.add_argument("task", help="task file (reconfig-task/1)")
    parser.add_argument("--planner", choices=tuple(PLANNERS), default="astar",
                        help="astar: optimal; wastar: within --weight of optimal; greedy: fast, no bound; "
                             "policy: a trained checkpoint (default astar)")
    parser.add_argument("--out", "-o", default=None, help="plan file to write (reconfig-plan/1)")
    parser.add_argument("--weight", type=float, default=None, help="wastar weight w >= 1 (default 2)")
    parser.add_argument("--heuristic", choices=(*HEURISTICS, "learned"), default=None,
                        help="A* heuristic (default assignment; misplaced and assignment are admissible; learned: "
                             "max(assignment, a learned cost-to-go of --checkpoint DIR), not admissible, no bound)")
    parser.add_argument("--node-budget", type=int, default=None, help="stop after this many expansions")
    parser.add_argument("--time-budget", type=float, default=None, help="stop after this many seconds")
    parser.add_argument("--checkpoint", default=None,
                        help="policy checkpoint directory (--planner policy; default the shipped one for the task's "
                             "N); with --heuristic learned: the cost-to-go run folder (train.cost_to_go)")
    add_search_arguments(parser)
    parser.add_argument("--max-steps", type=int, default=None,
                        help="policy: step limit of the rollout or search (default: the training episode length)")
    parser.add_argument("--arm-aware", action="store_true",
                        help="only moves the walking arm can execute (astar, wastar, greedy): the arm-feasibility "
                             "mask, then the handling executes the plan and replans where a move fails (slower)")
    parser.set_defaults(run=run)


def add_search_arguments(parser) -> None:
    """The policy planner's search options (``train.beam``), shared with ``reconfig eval``."""
    parser.add_argument("--beam", type=int, default=None, metavar="W",
                        help="policy: beam search keeping the W best distinct states per depth (1: greedy)")
    parser.add_argument("--samples", type=int, default=None, metavar="K",
                        help="policy: best of K sampled rollouts (slot 0 greedy), shortest solved plan")
    parser.add_argument("--rank", choices=("logp", "logp+value", "cost", "logp+cost", "logp+distance"), default=None,
                        help="policy beam ranking: path log-probability, optionally + value-weight x critic; cost: "
                             "a learned cost-to-go of --cost-checkpoint; logp+cost: log-probability - value-weight x "
                             "it; logp+distance: log-probability - value-weight x the unmet goal entries")
    parser.add_argument("--cost-checkpoint", default=None, metavar="DIR",
                        help="policy: cost-to-go run folder (train.cost_to_go) for --rank cost / logp+cost")
    parser.add_argument("--value-weight", type=float, default=None, help="policy: weight of the value (default 1)")
    parser.add_argument("--temperature", type=float, default=None,
                        help="policy: sampling temperature, and the temperature of the log-probabilities a beam "
                             "ranks paths by (default 1)")


def search_options(args) -> dict:
    """Policy search options given on the command line; InputError for values out of range."""
    given = {"beam": args.beam, "samples": args.samples, "rank": args.rank, "value_weight": args.value_weight,
             "temperature": args.temperature, "max_steps": getattr(args, "max_steps", None),
             "cost_checkpoint": args.cost_checkpoint}
    options = {k: v for k, v in given.items() if v is not None}
    for flag, key in (("--beam", "beam"), ("--samples", "samples"), ("--max-steps", "max_steps")):
        if key in options and options[key] < 1:
            raise InputError(f"{flag}: must be >= 1, got {options[key]}")
    if "temperature" in options and options["temperature"] <= 0:
        raise InputError(f"--temperature: must be > 0, got {options['temperature']}")
    if "beam" in options and "samples" in options:
        raise InputError("--beam and --samples: choose one")
    return options


def _options(args) -> dict:
    given = {
        "weight": args.weight, "heuristic": args.heuristic, "node_budget": args.node_budget,
        "time_budget": args.time_budget, "checkpoint": args.checkpoint,
    }
    options = {k: v for k, v in given.items() if v is not None}
    options.update(search_options(args))
    if args.arm_aware:
        if args.planner == "policy":
            raise InputError("--arm-aware: for astar, wastar and greedy (a policy uses the env option env.arm_mask)")
        options["arm_aware"] = True
    if "weight" in options and options["weight"] < 1:
        raise InputError(f"--weight: must be >= 1, got {options['weight']}")
    for name in ("node_budget", "time_budget"):
        if name in options and options[name] <= 0:
            raise InputError(f"--{name.replace('_', '-')}: must be positive, got {options[name]}")
    return options


def run(args) -> int:
    task = load_task(args.task)
    try:
        result = plan(task, args.planner, **_options(args))
    except ValueError as err:  # FormatError too: a checkpoint or task the policy cannot take
        raise InputError(str(err)) from None
    for s, (i, j, k, r) in enumerate(result.actions):
        roll = f", roll {r}" if task.roll_actions else ""
        print(f"{s + 1:3d}. module {i} ({task.module_types[i]}) onto face {k} of module {j}"
              f" ({lattice.FACE_NAMES[k]} in its body frame){roll}")
    for ev in result.extra.get("replaced", ()):
        print(f"replanned at move {ev['move'] + 1}: the arm cannot execute {ev['action']}: {ev['reason']}")
    arm = ", arm-aware" if args.arm_aware else ""
    print(f"{task.name}: {args.planner}{arm}: {result.message}")
    if args.out is not None:
        if result.plan is None:
            print(f"no plan written to {args.out}: the task was not solved")
        else:
            save_plan(result.plan, args.out)
            print(f"wrote {args.out}")
    return 0 if result.solved else 1
