"""``reconfig plan``: moves printed, plan written and checked, budgets and bad input reported."""

from __future__ import annotations

import pytest

from reconfig.cli import main
from reconfig.core import generate
from reconfig.core.task import load_plan, save_task


@pytest.fixture()
def task_file(tmp_path):
    path = tmp_path / "task.json"
    save_task(generate.scrambled_task(2, 8, 8).task, path)
    return path


@pytest.mark.parametrize("planner", ["astar", "wastar", "greedy"])
def test_plan_writes_a_plan_that_reconfig_check_accepts(planner, task_file, tmp_path, capsys):
    out = tmp_path / f"{planner}.json"
    assert main(["plan", str(task_file), "--planner", planner, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    plan = load_plan(out)
    assert plan.planner == planner and "nodes" in plan.extra and "time_s" in plan.extra
    assert f"solved in {len(plan.actions)} moves" in text and " s" in text
    assert text.count("onto face") == len(plan.actions)
    assert main(["check", str(task_file), str(out)]) == 0


def test_plan_reports_its_budget_and_writes_nothing(task_file, tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["plan", str(task_file), "--node-budget", "1", "--heuristic", "misplaced", "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "gave up after 1 nodes (node budget)" in text and "no plan written" in text
    assert not out.exists()


@pytest.mark.parametrize("args,message", [
    (["--planner", "policy", "--beam", "0"], "--beam: must be >= 1"),
    (["--planner", "policy", "--beam", "2", "--samples", "2"], "choose one"),
    (["--planner", "astar", "--beam", "4"], "does not take beam"),
    (["--planner", "policy", "--checkpoint", "/no/such/dir"], "no such directory"),
    (["--planner", "wastar", "--weight", "0.5"], "--weight: must be >= 1"),
    (["--planner", "greedy", "--weight", "2"], "does not take weight"),
    (["--time-budget", "0"], "--time-budget: must be positive"),
])
def test_bad_input_is_one_line_and_exit_2(args, message, task_file, capsys):
    assert main(["plan", str(task_file), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_policy_without_checkpoint_names_the_shipped_ones(tmp_path, capsys):
    path = tmp_path / "n6.json"
    save_task(generate.scrambled_task(2, 6, 4).task, path)
    assert main(["plan", str(path), "--planner", "policy"]) == 2
    err = capsys.readouterr().err
    assert "no shipped policy for 6 modules" in err and "n8" in err and len(err.strip().splitlines()) == 1


def test_policy_refuses_type_names_outside_its_vocabulary_in_one_line(tmp_path, capsys):
    from train.shipped import shipped_policy

    path = tmp_path / "paper.json"
    save_task(generate.paper_task(0, 4).task, path)  # 16 functions; the shipped n8 policy knows 7
    assert main(["plan", str(path), "--planner", "policy", "--checkpoint", str(shipped_policy(8))]) == 2
    err = capsys.readouterr().err
    assert "were not seen in training" in err and "'lidar'" in err and len(err.strip().splitlines()) == 1


def test_planners_do_not_import_train_until_the_policy_is_asked_for():
    import subprocess
    import sys

    code = ("import sys, reconfig.commands.planners, reconfig.core.experts, reconfig.commands.plan, reconfig.commands.experts; "
            "print(sorted(m for m in sys.modules if m == 'train' or m.startswith('train.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_policy_with_a_directory_that_is_no_run_is_reported(task_file, tmp_path, capsys):
    assert main(["plan", str(task_file), "--planner", "policy", "--checkpoint", str(tmp_path)]) == 2
    assert "not a training run directory" in capsys.readouterr().err


@pytest.mark.slow
def test_policy_planner_runs_a_trained_checkpoint_and_its_plan_is_checked(tmp_path, capsys):
    from train_helpers import tiny_config, tiny_suite

    from reconfig.commands import planners
    from reconfig.core import rules
    from reconfig.core.task import load_suite
    from train import loop

    suite = tiny_suite(tmp_path)
    loop.run(tiny_config(suite, tmp_path / "run"), out=tmp_path / "run", print_fn=lambda *_: None)
    task = load_suite(suite)[1][0].task
    result = planners.plan(task, "policy", checkpoint=tmp_path / "run")
    check = rules.check_plan(task, result.actions)
    assert check.steps == len(result.actions)  # every move legal
    assert result.status == ("solved" if check.ok else "failed") and result.planner == "policy"
    save_task(task, tmp_path / "task.json")
    out = tmp_path / "plan.json"
    code = main(["plan", str(tmp_path / "task.json"), "--planner", "policy", "--checkpoint", str(tmp_path / "run"),
                 "--out", str(out)])
    assert code == (0 if result.solved else 1)
    assert f"{task.name}: policy: " in capsys.readouterr().out
    assert out.exists() == result.solved
