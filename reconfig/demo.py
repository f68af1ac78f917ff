"""``python -m reconfig.demo --out out/demo``: the whole pipeline on the paper's 16-module case.

Stages, each timed; a stage that fails prints why and the demo goes on with the next one:

1. ``task``: generate the demo task (``generate.paper_task``), write ``task.json``, show it.
2. ``plan <planner>``: every planner available; each plan is checked with ``rules.check_plan``
   and written to ``plan-<planner>.json``; the shortest legal, solving plan becomes ``plan.json``.

The summary (moves per planner, verdicts, time per stage) is printed as a table and written to
``summary.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

from reconfig import generate, rules
from reconfig.commands import task as task_command
from reconfig.task import Plan, SuiteEntry, Task, save_plan, save_task, write_json_atomic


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
    plan: Plan | None
    check: rules.PlanCheck | None
    seconds: float
    error: str = ""

    @property
    def good(self) -> bool:
        return self.check is not None and self.check.ok


class Demo:
    """Runs stages in order, records their outcome, and never lets one failure stop the rest."""

    def __init__(self, out: Path, log=sys.stdout):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.log = log
        self.stages: list[StageResult] = []
        self.plans: list[PlanResult] = []

    def say(self, text: str) -> None:
        print(text, file=self.log, flush=True)

    def stage(self, name: str, fn: Callable[[], str]):
        """Run ``fn`` (returns a detail line) as stage ``name``; False when it raised."""
        self.say(f"\n== {name}")
        start = time.perf_counter()
        try:
            detail = fn() or ""
            ok = True
        except Exception as err:  # a stage failing must not stop the demo
            detail = f"{type(err).__name__}: {err}".splitlines()[0]
            ok = False
            self.say(f"{name} failed: {detail}")
            self.say("".join(traceback.format_exception(err, limit=-3)).rstrip())
        seconds = time.perf_counter() - start
        self.stages.append(StageResult(name, ok, seconds, detail))
        self.say(f"-- {name}: {'ok' if ok else 'FAILED'} in {seconds:.1f} s" + (f" ({detail})" if detail else ""))
        return ok

    # -- stages ---------------------------------------------------------------------------

    def write_task(self, task: Task) -> str:
        path = self.out / "task.json"
        save_task(task, path)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            task_command.run_show(SimpleNamespace(task=str(path)))
        self.say(buf.getvalue().rstrip())
        return f"{task.name}: {task.n_modules} modules, distance {rules.distance(task, rules.State.of(task))}"

    def add_plan(self, task: Task, planner: str, make: Callable[[], Plan]) -> str:
        """Plan with ``make``, check the plan, write it; raises when it is not a legal solution."""
        start = time.perf_counter()
        plan = make()
        seconds = time.perf_counter() - start
        check = rules.check_plan(task, plan.actions)
        save_plan(plan, self.out / f"plan-{planner}.json")
        self.plans.append(PlanResult(planner, plan, check, seconds))
        if not check.ok:
            raise RuntimeError(f"plan is not a solution: {check.message}")
        return f"{len(plan.actions)} moves, {check.message}"

    def best_plan(self) -> PlanResult | None:
        good = [p for p in self.plans if p.good]
        return min(good, key=lambda p: len(p.plan.actions)) if good else None

    def write_best(self) -> str:
        best = self.best_plan()
        if best is None:
            raise RuntimeError("no planner produced a legal, solving plan")
        save_plan(best.plan, self.out / "plan.json")
        return f"plan.json from {best.planner}: {len(best.plan.actions)} moves"

    # -- summary ----------------------------------------------------------------------------

    def summary(self) -> dict:
        return {
            "stages": [dataclasses.asdict(s) for s in self.stages],
            "plans": [
                {
                    "planner": p.planner,
                    "moves": None if p.plan is None else len(p.plan.actions),
                    "legal_and_solved": p.good,
                    "verdict": p.error or (p.check.message if p.check else ""),
                    "seconds": p.seconds,
                }
                for p in self.plans
            ],
            "best": None if self.best_plan() is None else self.best_plan().planner,
        }

    def print_summary(self) -> None:
        self.say("\n== summary")
        self.say(f"{'planner':<16s} {'moves':>5s}  verdict")
        for p in self.plans:
            moves = "-" if p.plan is None else str(len(p.plan.actions))
            self.say(f"{p.planner:<16s} {moves:>5s}  {p.error or p.check.message}")
        self.say(f"\n{'stage':<24s} {'result':<7s} {'time':>7s}  detail")
        for s in self.stages:
            self.say(f"{s.name:<24s} {'ok' if s.ok else 'FAILED':<7s} {s.seconds:6.1f}s  {s.detail}")
        total = sum(s.seconds for s in self.stages)
        self.say(f"{'total':<24s} {'':<7s} {total:6.1f}s")


def reference_planner(entry: SuiteEntry) -> Plan:
    """The paper's expert: the reversed scramble walk stored with the task."""
    return Plan(entry.task.name, "reference", tuple(entry.reference_plan))


def run_demo(out, entry: SuiteEntry, log=sys.stdout) -> Demo:
    """Run every stage on ``entry`` into folder ``out``; returns the Demo with its results."""
    demo = Demo(Path(out), log)
    task = entry.task
    start = time.perf_counter()
    if not demo.stage("task", lambda: demo.write_task(task)):
        return demo
    if entry.reference_plan is not None:
        demo.stage("plan reference", lambda: demo.add_plan(task, "reference", lambda: reference_planner(entry)))
    demo.stage("best plan", demo.write_best)
    demo.print_summary()
    write_json_atomic(demo.out / "summary.json", {**demo.summary(), "seconds": time.perf_counter() - start})
    demo.say(f"\nwrote {demo.out}/")
    return demo


def demo_entry(modules: int, seed: int, depth: int) -> SuiteEntry:
    """The paper's 16-function case for 16 modules, a scrambled task otherwise."""
    if modules == 16:
        return generate.paper_task(seed, depth)
    return generate.scrambled_task(seed, modules, depth)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reconfig.demo", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    parser.add_argument("--modules", type=int, default=16, help="modules (16: the paper's case; default 16)")
    parser.add_argument("--seed", type=int, default=0, help="task seed (default 0)")
    parser.add_argument("--depth", type=int, default=20, help="scramble depth f (default 20)")
    args = parser.parse_args(argv)
    demo = run_demo(args.out, demo_entry(args.modules, args.seed, args.depth))
    return 0 if demo.best_plan() is not None else 1


if __name__ == "__main__":
    sys.exit(main())
