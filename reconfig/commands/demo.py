"""``python -m reconfig.demo --out out/demo``: the whole pipeline on the paper's 16-module case.

Stages, each timed and each with a time limit inside one overall budget (default 9 minutes);
a stage that fails or runs out of time says why and the demo goes on with the next one:

1. ``task``: the demo task (``generate.paper_task``) to ``task.json``, shown as by ``reconfig
   task show``.
2. ``plan <planner>``: the reference plan (the paper's reversed scramble walk) and every
   ``reconfig plan`` planner, then ``astar-arm``: ``reconfig plan --planner astar --arm-aware``
   (only moves the walking arm can execute, checked by the handling, replanned where one fails);
   each plan is checked with ``rules.check_plan`` and written to ``plan-<planner>.json``; the
   shortest legal, solving arm-aware plan becomes ``plan.json`` (the shortest of all when no
   arm-aware plan came), and the demo says which.
3. ``handle``: ``reconfig handle`` executes ``plan.json`` with the arm: ``motion.npz``.
4. ``validate``: ``reconfig validate`` checks the motion in physics (C MuJoCo back end):
   ``validation.json``.
5. ``video``, ``frame``, ``viewer``: ``demo.mp4``, ``frame.png`` and ``viewer.html``.
   With a shipped 16-module policy (``experiments/checkpoints/n16/``, trained on a GPU by
   ``experiments/ship_policy.py``) ``reconfig plan --planner policy`` plans the task too, greedy
   and with ``--beam 16``, so the policy rows never wait for training.
6. ``train policy`` and ``plan policy``: the 8-module variant task in ``policy/`` is planned by
   its reference, A* and the shipped 8-module policy (``--beam 16``); then ``reconfig train``
   with ``experiments/demo.toml`` trains a short run on the spot (an 8-module policy over the
   catalogue types) and ``reconfig plan --planner policy`` plans the variant with it (row
   ``policy-trained``; from its last saved chunk when training was cut off at its time limit).
7. ``figures``: the other issues' quick figure scripts (``experiments/figures.py --quick
   --scripts-only``; fig9 from the policy just trained, or from the shipped 8-module policy when
   training saved nothing) into ``figures/``.

Commands run as subprocesses of the ``reconfig`` CLI (output in ``logs/``), so that a stage
that hangs is stopped at its limit. The summary (moves per planner, executable moves,
validation verdicts, time per stage) is printed and written to ``summary.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

from reconfig.core import generate, rules
from reconfig.core.describe import describe
from reconfig.core.io import write_json_atomic
from reconfig.core.task import Plan, SuiteEntry, Task, load_plan, save_plan, save_task
from reconfig.physics.report import load_report, task_moves
from train.heldout import load_heldout
from train.shipped import shipped_policy

#: Search planners of ``reconfig plan`` tried by the demo, best guarantee first.
SEARCH_PLANNERS = ("astar", "wastar", "greedy")
#: Time budget (s) given to each search planner; it stops and says so when it runs out.
SEARCH_TIME = 30
#: Time limit (s) of each stage; the overall budget cuts them further.
LIMITS = {"plan": 45, "plan-arm": 150, "train": 330, "handle": 90, "validate": 120, "video": 150, "frame": 40,
          "viewer": 60, "figures": 90}
#: Seconds of the budget a stage leaves to the stages after it, unless it says otherwise.
RESERVE = 20
#: Beam width of the demo's shipped-policy rows.
BEAM = 16


class StageError(RuntimeError):
    """A stage failed; the message is its one-line reason."""


@dataclasses.dataclass
class StageResult:
    """Outcome of one demo stage: ``ok``, wall time, and a one-line detail (the reason on failure)."""

    name: str
    ok: bool
    seconds: float
    detail: str


@dataclasses.dataclass
class PlanResult:
    """One planner's plan and its check under the rules."""

    planner: str
    plan: Plan
    check: rules.PlanCheck
    seconds: float
    folder: Path

    @property
    def good(self) -> bool:
        return self.check.ok


class Demo:
    """Runs stages in order within a time budget, records their outcome, and never lets one
    failure stop the rest."""

    def __init__(self, out: Path, budget: float = 540.0, log=sys.stdout):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "logs").mkdir(exist_ok=True)
        self.log = log
        self.deadline = time.monotonic() + budget
        self.stages: list[StageResult] = []
        self.plans: list[PlanResult] = []
        self.facts: dict = {}

    def say(self, text: str) -> None:
        print(text, file=self.log, flush=True)

    def left(self) -> float:
        return self.deadline - time.monotonic()

    def stage(self, name: str, fn: Callable[[], str]) -> bool:
        """Run ``fn`` (returns a detail line) as stage ``name``; False when it raised."""
        self.say(f"\n== {name}")
        start = time.perf_counter()
        try:
            detail, ok = fn() or "", True
        except StageError as err:
            detail, ok = str(err), False
        except Exception as err:  # a stage failing must not stop the demo
            detail, ok = f"{type(err).__name__}: {err}".splitlines()[0], False
            self.say("".join(traceback.format_exception(err, limit=-3)).rstrip())
        seconds = time.perf_counter() - start
        self.stages.append(StageResult(name, ok, seconds, detail))
        self.say(f"-- {name}: {'ok' if ok else 'FAILED'} in {seconds:.1f} s" + (f" ({detail})" if detail else ""))
        return ok

    def run(self, name: str, argv: list[str], limit: float, reserve: float = RESERVE, ok_codes=(0,)) -> str:
        """Run a command (``reconfig ...`` when argv starts with a subcommand) with its output in
        ``logs/<name>.log``; its last output line, or StageError with the reason (an exit status
        not in ``ok_codes``, the time limit, or too little of the budget left)."""
        timeout = min(limit, self.left() - reserve)
        if timeout < min(5, limit):
            raise StageError(f"skipped: {max(self.left(), 0):.0f} s left of the demo's time budget")
        cmd = argv if argv[0] == sys.executable else [sys.executable, "-m", "reconfig", *argv]
        logfile = self.out / "logs" / ("-".join(name.replace("(", "").replace(")", "").split()) + ".log")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        env.setdefault("MUJOCO_GL", "egl")
        with open(logfile, "w") as logf:
            logf.write("$ " + " ".join(cmd) + "\n")
            logf.flush()
            proc = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT, env=env, start_new_session=True)
            try:
                code = proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, 9)
                proc.wait()
                raise StageError(f"stopped at its time limit of {timeout:.0f} s (log: {logfile})") from None
        lines = [ln.strip() for ln in logfile.read_text().splitlines()[1:] if ln.strip() and "\r" not in ln]
        for ln in lines[-6:]:
            self.say(f"   {ln}")
        last = lines[-1] if lines else ""
        if code not in ok_codes:
            raise StageError(f"exit {code}: {last[:200]}")
        return last[:200]

    # -- stages ---------------------------------------------------------------------------

    def write_task(self, task: Task, folder: Path | None = None) -> str:
        path = (folder or self.out) / "task.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        save_task(task, path)
        self.say(describe(task))
        return f"{task.name}: {task.n_modules} modules, distance {rules.distance(task, rules.State.of(task))}"

    def add_plan(self, task: Task, planner: str, plan: Plan, seconds: float, folder: Path | None = None) -> str:
        """Check ``plan`` under the rules and write it to ``folder`` (default the output folder);
        StageError when it is not a solution."""
        folder = folder or self.out
        check = rules.check_plan(task, plan.actions)
        save_plan(plan, folder / f"plan-{planner}.json")
        self.plans.append(PlanResult(planner, plan, check, seconds, folder))
        if not check.ok:
            raise StageError(f"plan is not a solution: {check.message}")
        return f"{len(plan.actions)} moves, {check.message}"

    def plan_with_cli(self, task: Task, planner: str, extra: list[str] = (), folder: Path | None = None,
                      row: str | None = None, limit: float = LIMITS["plan"]) -> str:
        """``reconfig plan`` with ``planner``; the plan is recorded as ``row`` (default the planner)."""
        folder = folder or self.out
        row = row or planner
        path = folder / f"plan-{row}.json"
        path.unlink(missing_ok=True)
        start = time.perf_counter()
        label = f"plan {row}" + ("" if folder == self.out else f" ({folder.name})")
        self.run(label, ["plan", str(folder / "task.json"), "--planner", planner,
                                                   *extra, "--out", str(path)], limit)
        return self.add_plan(task, row, load_plan(path), time.perf_counter() - start, folder)

    def best_plan(self) -> PlanResult | None:
        """The shortest legal, solving arm-aware plan of the demo task, else the shortest of all."""
        good = [p for p in self.plans if p.good and p.folder == self.out]
        arm = [p for p in good if p.plan.extra.get("arm_aware")]
        return min(arm or good, key=lambda p: len(p.plan.actions)) if good else None

    def write_best(self) -> str:
        best = self.best_plan()
        if best is None:
            raise StageError("no planner produced a legal, solving plan")
        save_plan(best.plan, self.out / "plan.json")
        extra = best.plan.extra
        if extra.get("arm_aware"):
            replans = extra.get("replans", 0)
            how = "as planned" if not replans else f"after {replans} replan(s) where a move failed"
            kind = f"arm-aware: every move executed by the walking arm in planning, {how}"
        else:
            kind = "pure sequence: no arm-aware plan came, moves the arm cannot do are replanned in handle"
        self.facts["plan"] = f"{best.planner}, {len(best.plan.actions)} moves ({kind})"
        return f"plan.json from {best.planner}: {len(best.plan.actions)} moves, {kind}"

    def handle(self) -> str:
        from reconfig.arm.motion import load_motion

        path = self.out / "motion.npz"
        path.unlink(missing_ok=True)
        # exit 1: the motion is written but some move is not executable
        self.run("handle", ["handle", str(self.out / "task.json"), str(self.out / "plan.json"),
                            "--out", str(path)], LIMITS["handle"], ok_codes=(0, 1))
        motion = load_motion(path)
        executable = sum(bool(r.get("executable")) for r in motion.report)
        self.facts["executable_moves"] = f"{executable}/{len(motion.report)}"
        return f"{executable} of {len(motion.report)} moves executable, {motion.duration:.0f} s of arm motion"

    def validate(self) -> str:
        path = self.out / "validation.json"
        path.unlink(missing_ok=True)
        # exit 1: the report is written but some move fails
        self.run("validate", ["validate", str(self.out / "task.json"), str(self.out / "motion.npz"),
                              "--backend", "cpu", "--json", str(path)], LIMITS["validate"], ok_codes=(0, 1))
        moves = task_moves(load_report(path))
        passed = sum(bool(m["passed"]) for m in moves)
        self.facts["validation"] = f"{passed}/{len(moves)} moves pass"
        failed = [m for m in moves if not m["passed"]]
        reason = f"; first failure: move {failed[0]['move']}: {failed[0].get('reason')}" if failed else ""
        return f"{passed} of {len(moves)} moves pass physics validation{reason}"

    def train(self, config: str, run_dir: Path) -> str:
        try:
            # leaves the figures their full limit: on a busy machine training is what gets cut
            last = self.run("train policy", ["train", "--config", config, "--out", str(run_dir), "--fresh"],
                            LIMITS["train"], reserve=LIMITS["figures"] + RESERVE)
        except StageError as err:
            chunks = _saved_chunks(run_dir)
            saved = f"after {chunks[-1]} saved chunk(s)" if chunks else "before its first chunk"
            self.facts["policy_training"] = f"cut off {saved} ({err})"
            raise StageError(f"training cut off {saved}: {err}") from None
        chunks = _saved_chunks(run_dir)
        self.facts["policy_training"] = f"finished, {len(chunks)} chunk(s) saved in {run_dir}"
        h = load_heldout(run_dir)
        if h is None:
            return last
        moves = "none solved" if h["mean_moves"] is None else f"{h['mean_moves']:.1f} moves on average"
        self.facts["policy_heldout"] = (f"{100 * h['success_rate']:.0f}% of {h['tasks']} held-out tasks solved, "
                                        f"{moves} ({h['suite']})")
        return f"{config}: {self.facts['policy_heldout']}"

    def visual(self, name: str, target: str, extra: list[str]) -> str:
        motion = self.out / "motion.npz"
        with_motion = ["--motion", str(motion)] if motion.exists() else []
        command = "view" if target.endswith(".html") else "render"
        self.run(name, [command, str(self.out / "task.json"), str(self.out / "plan.json"), *with_motion,
                        "--out", str(self.out / target), *extra], LIMITS[name], reserve=10)
        return f"{target}" + (" (arm motion)" if with_motion else " (moves without the arm: no motion)")

    # -- summary ----------------------------------------------------------------------------

    def summary(self) -> dict:
        best = self.best_plan()
        return {
            "stages": [dataclasses.asdict(s) for s in self.stages],
            "plans": [{"task": p.plan.task, "planner": p.planner, "moves": len(p.plan.actions),
                       "legal_and_solved": p.good, "verdict": p.check.message, "seconds": p.seconds}
                      for p in self.plans],
            "best": None if best is None else best.planner,
            **self.facts,
        }

    def print_summary(self) -> None:
        self.say("\n== summary")
        self.say(f"{'task':<22s} {'planner':<14s} {'moves':>5s} {'time':>7s}  verdict")
        for p in self.plans:
            self.say(f"{p.plan.task:<22s} {p.planner:<14s} {len(p.plan.actions):>5d} {p.seconds:6.1f}s  "
                     f"{p.check.message}")
        for key, label in (("plan", "plan.json"), ("executable_moves", "executable moves"), ("validation", "physics validation"),
                           ("policy_shipped", "shipped policies"), ("policy_heldout", "policy trained here"),
                           ("policy_training", "policy training")):
            self.say(f"{label}: {self.facts.get(key, 'not available (see stages)')}")
        self.say(f"\n{'stage':<24s} {'result':<7s} {'time':>7s}  detail")
        for s in self.stages:
            detail = s.detail if len(s.detail) <= 100 else s.detail[:97] + "..."
            self.say(f"{s.name:<24s} {'ok' if s.ok else 'FAILED':<7s} {s.seconds:6.1f}s  {detail}")
        self.say(f"{'total':<24s} {'':<7s} {sum(s.seconds for s in self.stages):6.1f}s")


def _saved_chunks(run_dir: Path) -> list[int]:
    """Chunks of a training run saved so far (orbax step folders)."""
    folder = Path(run_dir) / "checkpoints"
    return sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit()) if folder.is_dir() else []


def _plan_shipped(demo: Demo, task: Task, folder: Path, widths) -> None:
    """Rows of the shipped policy for the task's N: greedy (width 1) and ``--beam W``."""
    ckpt = shipped_policy(task.n_modules)
    found = demo.facts.setdefault("policy_shipped", "")
    if ckpt is None:
        demo.facts["policy_shipped"] = (found + "; " if found else "") + f"none for {task.n_modules} modules"
        return
    shown = ckpt.relative_to(Path.cwd()) if ckpt.is_relative_to(Path.cwd()) else ckpt
    demo.facts["policy_shipped"] = (found + "; " if found else "") + f"n{task.n_modules} ({shown})"
    for w in widths:
        row = "policy" if w == 1 else f"policy-beam{w}"
        args = ["--checkpoint", str(ckpt)] + ([] if w == 1 else ["--beam", str(w)])
        demo.stage(f"plan {row}" + ("" if folder == demo.out else f" ({folder.name})"),
                   lambda row=row, args=args: demo.plan_with_cli(task, "policy", args, folder, row))


def run_demo(out, entry: SuiteEntry, *, budget: float = 540.0, planners=SEARCH_PLANNERS, arm_aware: bool = True,
             policy_entry: SuiteEntry | None = None, train_config: str = "experiments/demo.toml",
             figures: bool = True, video: bool = True, log=sys.stdout) -> Demo:
    """Run every stage on ``entry`` into folder ``out`` within ``budget`` seconds; ``arm_aware``:
    plan with arm-aware A* too (row ``astar-arm``), whose plan ``plan.json`` then is.

    With ``policy_entry`` a policy is trained with ``train_config`` and plans that task (the
    policy knows the types and sizes it was trained on), next to its reference and A* plans.
    """
    demo = Demo(Path(out), budget, log)
    task = entry.task
    start = time.perf_counter()
    if demo.stage("task", lambda: demo.write_task(task)):
        _plan_all(demo, entry, planners, demo.out)
        if arm_aware:
            demo.stage("plan astar-arm", lambda: demo.plan_with_cli(
                task, "astar", ["--arm-aware", "--time-budget", str(SEARCH_TIME)], row="astar-arm",
                limit=LIMITS["plan-arm"]))
        if policy_entry is not None:
            _plan_shipped(demo, task, demo.out, (1, BEAM))
        if demo.stage("best plan", demo.write_best):
            if demo.stage("handle", demo.handle):
                demo.stage("validate", demo.validate)
    if demo.best_plan() is not None:
        if video:
            demo.stage("video", lambda: demo.visual("video", "demo.mp4", ["--max-frames", "300", "--quiet"]))
        demo.stage("frame", lambda: demo.visual("frame", "frame.png", []))
        demo.stage("viewer", lambda: demo.visual("viewer", "viewer.html", ["--max-frames", "600"]))
    if policy_entry is not None:
        folder = demo.out / "policy"
        ckpt = folder / "run"
        if demo.stage("policy task", lambda: demo.write_task(policy_entry.task, folder)):
            _plan_all(demo, policy_entry, planners[:1], folder)
            _plan_shipped(demo, policy_entry.task, folder, (BEAM,))
            if demo.stage("train policy", lambda: demo.train(train_config, ckpt)) or _saved_chunks(ckpt):
                demo.stage("plan policy-trained", lambda: demo.plan_with_cli(
                    policy_entry.task, "policy", ["--checkpoint", str(ckpt)], folder, "policy-trained"))
    if figures:
        # fig9 shows the policy trained here, or the shipped 8-module one when training saved nothing
        trained = demo.out / "policy" / "run"
        policy = trained if _saved_chunks(trained) or shipped_policy(8) is None else shipped_policy(8)
        demo.stage("figures", lambda: demo.run("figures", [
            sys.executable, "-m", "experiments.figures", "--quick", "--scripts-only", "--out", str(demo.out / "figures"),
            "--checkpoint", str(policy)],
            LIMITS["figures"], reserve=5))
    demo.print_summary()
    write_json_atomic(demo.out / "summary.json", {**demo.summary(), "seconds": time.perf_counter() - start})
    demo.say(f"\nwrote {demo.out}/")
    return demo


def _plan_all(demo: Demo, entry: SuiteEntry, planners, folder: Path) -> None:
    task = entry.task
    suffix = "" if folder == demo.out else f" ({folder.name})"
    if entry.reference_plan is not None:
        plan = Plan(task.name, "reference", tuple(entry.reference_plan))
        demo.stage(f"plan reference{suffix}", lambda: demo.add_plan(task, "reference", plan, 0.0, folder))
    for name in planners:
        demo.stage(f"plan {name}{suffix}", lambda name=name: demo.plan_with_cli(
            task, name, ["--time-budget", str(SEARCH_TIME)], folder=folder))


def demo_entry(modules: int, seed: int, depth: int) -> SuiteEntry:
    """The paper's 16-function case for 16 modules, a scrambled task otherwise."""
    if modules == 16:
        return generate.paper_task(seed, depth)
    return generate.scrambled_task(seed, modules, depth)


def policy_demo_entry(seed: int) -> SuiteEntry:
    """The 8-module variant the demo policy plans: a held-out scramble of ``experiments/demo.toml``'s
    size and types (``heldout-n8``'s generator; its first task for seed 0)."""
    return generate.scrambled_task(10_000 + seed, 8, 8)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reconfig.demo", description="The whole pipeline on the paper's 16-module case, "
                                     "within a time budget; see docs/viewer.md.")
    parser.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    parser.add_argument("--modules", type=int, default=16, help="modules (16: the paper's case; default 16)")
    parser.add_argument("--seed", type=int, default=0, help="task seed (default 0)")
    parser.add_argument("--depth", type=int, default=20, help="scramble depth f (default 20)")
    parser.add_argument("--budget", type=float, default=540.0, help="overall time budget in s (default 540)")
    parser.add_argument("--train-config", default="experiments/demo.toml", help="policy config (default %(default)s)")
    parser.add_argument("--no-policy", action="store_true", help="skip training and the policy planner")
    parser.add_argument("--no-arm-aware", action="store_true",
                        help="skip the arm-aware A* plan (plan.json is then the shortest pure-sequence plan)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    args = parser.parse_args(argv)
    demo = run_demo(args.out, demo_entry(args.modules, args.seed, args.depth), budget=args.budget,
                    arm_aware=not args.no_arm_aware,
                    policy_entry=None if args.no_policy else policy_demo_entry(args.seed),
                    train_config=args.train_config, figures=not args.no_figures)
    return 0 if demo.best_plan() is not None else 1


if __name__ == "__main__":
    sys.exit(main())
