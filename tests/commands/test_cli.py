"""The foundation CLI: task random/show, suite make, check; errors are one line, never a traceback."""

import json
import subprocess
import sys

import pytest

from reconfig import cli
from reconfig.core import generate
from reconfig.core.task import Plan, load_suite, save_plan, save_task


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "reconfig", *args], capture_output=True, text=True, timeout=120)


def test_help_on_every_command(capsys):
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        with pytest.raises(SystemExit) as ex:
            cli.main([name, "--help"])
        assert ex.value.code == 0, name
        nested = [a for a in p._actions if getattr(a, "choices", None) and a.dest.endswith("_command")]
        for action in nested:
            for child in action.choices:
                with pytest.raises(SystemExit) as ex:
                    cli.main([name, child, "--help"])
                assert ex.value.code == 0, (name, child)
    assert "usage" in capsys.readouterr().out


def test_random_show_check(tmp_path, capsys):
    task_path = tmp_path / "t.json"
    assert cli.main(["task", "random", "-n", "6", "--seed", "2", "--depth", "4", "-o", str(task_path)]) == 0
    assert cli.main(["task", "show", str(task_path)]) == 0
    out = capsys.readouterr().out
    assert "distance to goal" in out and "z = 0" in out and "legal moves now" in out
    entry = generate.scrambled_task(2, 6, 4)
    plan_path = tmp_path / "p.json"
    save_plan(Plan(entry.task.name, "reversed_walk", entry.reference_plan), plan_path)
    assert cli.main(["check", str(task_path), str(plan_path)]) == 0
    assert f"legal, {len(entry.reference_plan)} steps, solved" in capsys.readouterr().out
    save_plan(Plan(entry.task.name, "bad", ((0, 1, 0, 0),)), plan_path)
    assert cli.main(["check", str(task_path), str(plan_path)]) == 1
    assert "step 0: action [0, 1, 0, 0] breaks R1" in capsys.readouterr().out


def test_bad_task_exits_nonzero_with_one_line(tmp_path):
    task = generate.scrambled_task(0, 5, 3).task
    data = task.to_dict()
    data["goal"][1]["facing"] = 1 if task.types[data["goal"][1]["type"]] is None else data["goal"][1].get("facing", 0)
    data["modules"][1]["pos"] = [9, 9, 9]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    result = run_cli("task", "show", str(path))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip() == f"reconfig task: error: {path}: modules[1].pos: [9, 9, 9] is outside bounds 8"
    missing = run_cli("check", str(tmp_path / "nope.json"), str(path))
    assert missing.returncode == 2 and "nope.json: cannot read" in missing.stderr


def test_suite_make(tmp_path):
    out = tmp_path / "s.json"
    assert cli.main(["suite", "make", "-n", "5", "--count", "3", "--depth", "3", "-o", str(out)]) == 0
    name, entries = load_suite(out)
    assert name == "s" and len(entries) == 3 and all(e.reference_plan for e in entries)
    save_task(entries[0].task, tmp_path / "first.json")
