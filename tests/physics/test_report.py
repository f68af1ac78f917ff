"""The validation report format (``reconfig.physics.report``): written and read back, and every
malformed report a clear error naming the file and field."""

import json

import pytest

from reconfig.arm import handling
from reconfig.core import generate
from reconfig.core.io import FormatError
from reconfig.physics import verdict
from reconfig.physics.report import (
    REPORT_FORMAT,
    load_report,
    save_report,
    task_moves,
    task_report,
    validation_report,
)


@pytest.fixture(scope="module")
def report():
    entry = generate.scrambled_task(0, 5, 2)
    motion = handling.execute_plan(entry.task, entry.reference_plan, dt=0.05)
    # no simulated stretches: every executable move passes, as for moves without arm motion
    return validation_report("cpu", [task_report(entry.task.name, motion, [], [])])


def test_report_round_trip(report, tmp_path):
    save_report(report, tmp_path / "r.json")
    loaded = load_report(tmp_path / "r.json")
    assert loaded == json.loads(json.dumps(report))
    assert loaded["format"] == REPORT_FORMAT and loaded["tolerances"]["penetration"] == verdict.PENETRATION_TOL
    moves = task_moves(loaded)
    assert [m["move"] for m in moves] == list(range(len(moves))) and all(m["passed"] for m in moves)
    with pytest.raises(FormatError, match="no task 1"):
        task_moves(loaded, 1)


@pytest.mark.parametrize("change,field", [
    (lambda r: r.update(format="reconfig-validation/0"), "format"),
    (lambda r: r.pop("tasks"), "tasks"),
    (lambda r: r["tasks"][0].pop("moves"), r"tasks\[0\]"),
    (lambda r: r["tasks"][0]["moves"][0].update(passed="yes"), r"tasks\[0\].moves\[0\]"),
])
def test_malformed_reports_name_the_field(report, tmp_path, change, field):
    bad = json.loads(json.dumps(report))
    change(bad)
    (tmp_path / "r.json").write_text(json.dumps(bad))
    with pytest.raises(FormatError, match=rf"r.json: {field}"):
        load_report(tmp_path / "r.json")
