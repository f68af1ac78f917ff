"""The demo's stages on a tiny task, inside the test suite."""

import io
import json
import os

from reconfig.commands.demo import main, run_demo
from reconfig.core import generate, rules
from reconfig.core.task import load_plan, load_task


def _tiny():
    return generate.scrambled_task(3, 5, 3)


def test_demo_tiny_task_end_to_end(tmp_path):
    entry = _tiny()
    log = io.StringIO()
    demo = run_demo(tmp_path, entry, planners=("astar",), figures=False, video=False, log=log)
    task = load_task(tmp_path / "task.json")
    plan = load_plan(tmp_path / "plan.json")
    assert task.name == entry.task.name
    assert rules.check_plan(task, plan.actions).ok
    stages = {s.name: s for s in demo.stages}
    for name in ("task", "plan reference", "plan astar", "plan astar-arm", "best plan", "handle", "validate", "frame",
                 "viewer"):
        if name == "frame" and "RECONFIG_GL_UNAVAILABLE" in os.environ:  # tests/conftest.py: no GL here
            assert "offscreen rendering is not available" in stages[name].detail
            continue
        assert stages[name].ok, (name, stages[name].detail)
    assert rules.check_plan(task, load_plan(tmp_path / "plan-astar.json").actions).ok
    # plan.json is the arm-aware plan, and the demo says so
    assert demo.best_plan().planner == "astar-arm" and plan.extra["arm_aware"]
    assert len(plan.actions) == min(len(p.plan.actions) for p in demo.plans if p.plan.extra.get("arm_aware"))
    assert "arm-aware" in stages["best plan"].detail and "plan.json: astar-arm" in log.getvalue()
    assert (tmp_path / "motion.npz").exists() and (tmp_path / "validation.json").exists()
    if "RECONFIG_GL_UNAVAILABLE" not in os.environ:
        assert stages["frame"].detail.endswith("(arm motion)")
        assert (tmp_path / "frame.png").stat().st_size > 1000
    assert (tmp_path / "viewer.html").stat().st_size > 100_000
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["best"] == demo.best_plan().planner
    assert summary["executable_moves"] == f"{len(plan.actions)}/{len(plan.actions)}"
    assert summary["validation"].endswith(f"/{len(plan.actions)} moves pass")
    assert [s["name"] for s in summary["stages"]] == [s.name for s in demo.stages]
    assert "== summary" in log.getvalue()


def test_demo_failed_stage_is_reported_and_demo_goes_on(tmp_path):
    entry = _tiny()
    bad = type(entry)(entry.task, entry.scramble_depth, entry.reference_plan[:-1] + ((0, 1, 0, 0),))
    demo = run_demo(tmp_path, bad, planners=(), arm_aware=False, figures=False, video=False, log=io.StringIO())
    by_name = {s.name: s for s in demo.stages}
    assert not by_name["plan reference"].ok and "breaks R1" in by_name["plan reference"].detail
    assert not by_name["best plan"].ok and "no planner" in by_name["best plan"].detail
    assert (tmp_path / "summary.json").exists()


def test_demo_stage_time_limit_and_budget(tmp_path):
    import sys

    from reconfig.commands.demo import Demo

    demo = Demo(tmp_path, budget=30, log=io.StringIO())
    assert not demo.stage("sleep", lambda: demo.run("sleep", [sys.executable, "-c", "import time; time.sleep(30)"],
                                                    limit=2, reserve=0))
    assert "time limit of 2 s" in demo.stages[-1].detail and demo.stages[-1].seconds < 10
    demo.deadline = 0
    assert not demo.stage("late", lambda: demo.run("late", [sys.executable, "-c", "pass"], limit=10))
    assert demo.stages[-1].detail.startswith("skipped")


def test_demo_main_exit_status(tmp_path):
    assert main(["--out", str(tmp_path), "--modules", "5", "--depth", "3", "--no-policy", "--no-figures",
                 "--budget", "5"]) == 0


def test_figures_runner_reports_each_script(tmp_path):
    import sys

    import pytest

    from experiments.figures import figure_scripts, run_script, script_command

    good = tmp_path / "fig1.py"
    good.write_text("import argparse, pathlib\np = argparse.ArgumentParser(); p.add_argument('--out')\n"
                    "a = p.parse_args()\npathlib.Path(a.out).write_bytes(b'png')\nprint('wrote', a.out)\n")
    out = tmp_path / "figs"
    out.mkdir()
    cmd = script_command(good, out, quick=True, checkpoint="runs/x")
    assert cmd == [sys.executable, str(good), "--out", str(out / "fig1.png")]
    assert run_script(cmd, timeout=60) == f"wrote {out / 'fig1.png'}"
    assert (out / "fig1.png").read_bytes() == b"png"
    with pytest.raises(RuntimeError, match="exit 1: no data for this figure"):
        run_script([sys.executable, "-c", "raise SystemExit('no data for this figure')"], timeout=60)
    scripts = {p.stem: p for p in figure_scripts()}
    if "fig9" in scripts:
        assert "runs/x" in script_command(scripts["fig9"], out, quick=True, checkpoint="runs/x")
    if "fig8" in scripts:
        assert script_command(scripts["fig8"], out, quick=True, checkpoint="runs/x") is None


def test_demo_plans_with_the_shipped_policy_for_the_task_size(tmp_path):
    from reconfig.commands.demo import Demo, _plan_shipped

    demo = Demo(tmp_path, budget=300, log=io.StringIO())
    small = generate.scrambled_task(3, 5, 3).task
    _plan_shipped(demo, small, tmp_path, (1,))
    assert demo.facts["policy_shipped"] == "none for 5 modules" and not demo.stages
    task = generate.scrambled_task(10_000, 8, 8).task
    demo.write_task(task, tmp_path / "policy")
    _plan_shipped(demo, task, tmp_path / "policy", (4,))
    assert [s.name for s in demo.stages] == ["plan policy-beam4 (policy)"] and demo.stages[0].ok, demo.stages
    assert demo.plans[0].planner == "policy-beam4" and demo.plans[0].good
    assert "n8 (" in demo.facts["policy_shipped"]
