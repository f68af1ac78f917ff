"""experiments/bench_scaling_arm.py: each replan's facts in the JSON, and a task without a first
plan reported as its own row that counts toward ``--limit``."""

import json
import sys
from pathlib import Path

from test_feasibility import line_task, line_task_off_goal
from train_helpers import tiny_suite

from reconfig.arm import handling
from reconfig.commands import planners
from reconfig.core.task import load_suite
from reconfig.plan.search import PlanResult

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))

import bench_scaling_arm  # noqa: E402


def test_a_task_without_a_first_plan_is_its_own_row_and_counts_toward_the_limit(tmp_path):
    # heldout-n64 task 13 with --start 12 --limit 1: no first plan in its budget, and the next
    # task ran instead, unreported. With no time to plan, the first task of --start is the row
    suite = tiny_suite(tmp_path, count=3)
    names = [e.task.name for e in load_suite(suite)[1]]
    out = tmp_path / "arm.json"
    args = ["--suites", str(suite), "--start", "1", "--limit", "1", "--plan-seconds", "0", "--out", str(out)]
    assert bench_scaling_arm.main(args) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["tasks"] == 0 and row["no_first_plan"] == [names[1]]
    (task,) = row["per_task"]
    assert task["task"] == names[1] and task["first_plan"] == "time_budget" and task["tried"] == 0
    assert not task["goal_reached"] and task["plan_s"] >= 0


def test_replan_rows_give_each_replan_s_status_time_and_the_forbidden_set_that_planned():
    # one replan that plans with every entry forbidden
    task, move = line_task(10), (9, 0, 2, 0)
    replan = planners.arm_replanner(planners.search_of("astar"), relays=False)
    motion = handling.execute_plan(task, [move], max_relays=0, replan=replan)
    (row,) = bench_scaling_arm.replan_rows(motion)
    assert row["move"] == 0 and row["module"] == 9 and row["action"] == list(move) and row["status"] == "solved"
    assert row["set"] == "all" and row["new_moves"] == len(motion.report) > 1
    (tried,) = row["tries"]
    assert tried["status"] == "solved" and tried["forbidden"] == 2 and row["planning_s"] == tried["planning_time"]
    # the second failure: every set asked in turn, none plans, execution stops
    asked = []

    def again_then_stuck(here, forbidden):
        asked.append(len(forbidden))
        first = len(asked) == 1
        return PlanResult("again", here.name, "solved" if first else "stuck", (move,) if first else (), 0, 0.5, None, 0)

    motion = handling.execute_plan(line_task_off_goal(10), [move], max_relays=0, replan=again_then_stuck)
    first, second = bench_scaling_arm.replan_rows(motion)
    assert first["set"] == "all" and first["new_moves"] == 1
    assert [t["set"] for t in second["tries"]] == list(handling.RELAXATIONS)
    assert [t["forbidden"] for t in second["tries"]] == asked[1:] and asked[1] > asked[2] > asked[3]
    assert second["set"] is None and second["new_moves"] is None and second["status"] == "stuck"
    assert second["planning_s"] == 1.5


def test_a_task_without_an_arm_aware_first_plan_falls_back_to_another_planner_s(tmp_path):
    # heldout-n64 task 13: no arm-aware first plan in 900 s. With --fallback-seconds the
    # fallback's plan (arm-aware greedy without the handling's check, or plain greedy) is
    # executed instead, the arm's failures replanned around, and reported as such
    suite = tiny_suite(tmp_path, count=2)
    name = load_suite(suite)[1][0].task.name
    out = tmp_path / "arm.json"
    args = ["--suites", str(suite), "--limit", "1", "--plan-seconds", "0", "--arm-aware", "--replan", "greedy",
            "--out", str(out), "--fallback-seconds", "60"]
    for fallback in ("unconfirmed", "plain"):
        assert bench_scaling_arm.main(args + ["--fallback", fallback]) == 0
        (row,) = json.loads(out.read_text())["rows"]
        assert row["tasks"] == 1 and row["fallbacks"] == [name] and row["no_first_plan"] == []
        (task,) = row["per_task"]
        assert task["first_plan"] == "time_budget" and task["fallback"]["status"] == "solved"
        assert task["fallback"]["planner"] == row["fallback"] == fallback
        assert task["moves"] >= task["fallback"]["moves"] > 0 and task["plan_s"] >= task["fallback"]["time_s"]
    # without the fallback the task has no first plan
    assert bench_scaling_arm.main(args[:-2]) == 0
    assert json.loads(out.read_text())["rows"][0]["no_first_plan"] == [name]


def test_a_replan_no_forbidden_set_plans_falls_back_to_the_unconfirmed_planner(tmp_path):
    # heldout-n64 task 13's second failure (move 57): no set gave a replan in its budget and the
    # task stopped. With execute_plan's fallback (--replan-fallback-seconds), unconfirmed
    # arm-aware greedy plans the rest with every entry forbidden, and the handling judges it
    task, move = line_task(10), (9, 0, 2, 0)
    none = planners.arm_replanner(planners.search_of("greedy", node_budget=0))  # plans nothing
    kwargs = {"max_relays": 0, "replan": none}
    stopped = handling.execute_plan(task, [move], **kwargs)
    (row,) = bench_scaling_arm.replan_rows(stopped)
    assert row["new_moves"] is None and [t["set"] for t in row["tries"]] == ["all", "no_sites"]
    motion = handling.execute_plan(task, [move], fallback=bench_scaling_arm.fallback_planner("unconfirmed", 60), **kwargs)
    row = bench_scaling_arm.replan_rows(motion)[0]
    assert [t["set"] for t in row["tries"]] == ["all", "no_sites", handling.FALLBACK]
    assert row["set"] == handling.FALLBACK and row["new_moves"] and row["tries"][-1]["forbidden"] == 2
    assert motion.report[0]["executable"]  # the fallback's first move (its later ones need relays here)
    out = tmp_path / "arm.json"
    suite = tiny_suite(tmp_path, count=1)
    assert bench_scaling_arm.main(["--suites", str(suite), "--limit", "1", "--replan", "greedy",
                                   "--replan-fallback-seconds", "5", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["args"]["replan_fallback_seconds"] == 5
