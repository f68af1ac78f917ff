"""The demo's stages on a tiny task, inside the test suite."""

import io
import json

from reconfig import generate, rules
from reconfig.demo import main, run_demo
from reconfig.task import load_plan, load_task


def test_demo_tiny_task_writes_checked_plan_and_summary(tmp_path):
    entry = generate.scrambled_task(3, 5, 3)
    log = io.StringIO()
    demo = run_demo(tmp_path, entry, log=log)
    task = load_task(tmp_path / "task.json")
    plan = load_plan(tmp_path / "plan.json")
    assert task.name == entry.task.name
    assert rules.check_plan(task, plan.actions).ok
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["best"] == demo.best_plan().planner
    assert {s["name"] for s in summary["stages"]} >= {"task", "plan reference", "best plan"}
    assert "== summary" in log.getvalue()


def test_demo_failed_stage_is_reported_and_demo_goes_on(tmp_path):
    entry = generate.scrambled_task(3, 5, 3)
    bad = type(entry)(entry.task, entry.scramble_depth, entry.reference_plan[:-1] + ((0, 1, 0, 0),))
    demo = run_demo(tmp_path, bad, log=io.StringIO())
    by_name = {s.name: s for s in demo.stages}
    assert not by_name["plan reference"].ok and "breaks R1" in by_name["plan reference"].detail
    assert not by_name["best plan"].ok
    assert (tmp_path / "summary.json").exists()


def test_demo_main_exit_status(tmp_path):
    assert main(["--out", str(tmp_path), "--modules", "5", "--depth", "3"]) == 0
