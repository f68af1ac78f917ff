"""``reconfig validate``: plan, motion file and suite inputs, per-move report, bad input."""

import numpy as np

from reconfig import cli
from reconfig.arm import handling
from reconfig.arm.motion import save_motion
from reconfig.core import generate
from reconfig.core.io import read_json
from reconfig.core.task import Plan, save_plan, save_suite, save_task
from reconfig.physics.report import load_report


def test_plan_and_motion_give_the_same_report(tmp_path, capsys):
    entry = generate.scrambled_task(0, 6, 3)
    save_task(entry.task, tmp_path / "task.json")
    save_plan(Plan(entry.task.name, "expert", tuple(entry.reference_plan)), tmp_path / "plan.json")
    save_motion(handling.execute_plan(entry.task, entry.reference_plan, dt=0.05), tmp_path / "motion.npz")
    code = cli.main(["validate", str(tmp_path / "task.json"), str(tmp_path / "plan.json"), "--json", str(tmp_path / "a.json")])
    out = capsys.readouterr().out
    assert code == 0, out
    assert out.count("move ") == len(entry.reference_plan) and "1/1 tasks pass" in out
    assert cli.main(["validate", str(tmp_path / "task.json"), str(tmp_path / "motion.npz"), "--json", str(tmp_path / "b.json")]) == 0
    a, b = load_report(tmp_path / "a.json"), load_report(tmp_path / "b.json")
    assert a["format"] == "reconfig-validation/1"
    assert [m["passed"] for m in a["tasks"][0]["moves"]] == [m["passed"] for m in b["tasks"][0]["moves"]]
    np.testing.assert_allclose([m["max_error"] for m in a["tasks"][0]["moves"]],
                               [m["max_error"] for m in b["tasks"][0]["moves"]])


def test_suite_mode_reports_every_task(tmp_path, capsys):
    entries = [generate.scrambled_task(s, 5, 2) for s in range(2)]
    save_suite("tiny", entries, tmp_path / "suite.json")
    code = cli.main(["validate", "--suite", str(tmp_path / "suite.json"), "--json", str(tmp_path / "r.json")])
    report = read_json(tmp_path / "r.json")
    assert len(report["tasks"]) == 2
    assert code == (0 if all(t["passed"] for t in report["tasks"]) else 1)
    assert "tasks pass physics validation" in capsys.readouterr().out


def test_bad_input_is_one_line(tmp_path, capsys):
    assert cli.main(["validate", "--suite", "x.json", "task.json"]) == 2
    assert cli.main(["validate", str(tmp_path / "missing.json"), str(tmp_path / "plan.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("reconfig validate: error:") for line in err)


def test_suite_mode_validates_given_motion_files(tmp_path, capsys):
    entries = [generate.scrambled_task(s, 5, 2) for s in range(2)]
    save_suite("tiny", entries, tmp_path / "suite.json")
    save_motion(handling.execute_plan(entries[0].task, entries[0].reference_plan), tmp_path / f"{entries[0].task.name}.npz")
    pattern = str(tmp_path / "{task}.npz")
    code = cli.main(["validate", "--suite", str(tmp_path / "suite.json"), "--motions", pattern])
    out = capsys.readouterr().out
    assert code == 1 and "1 skipped: no motion file" in out and f"{entries[1].task.name}: no motion file" in out
    assert "1/1 tasks pass physics validation" in out
    assert cli.main(["validate", "t.json", "m.npz", "--motions", pattern]) == 2
