"""The learned cost-to-go (train.cost_to_go): A* labels, its run folder, the learned A* heuristic."""

from __future__ import annotations

import numpy as np
import pytest

from reconfig.commands import planners
from reconfig.core import generate, rules
from reconfig.core.io import FormatError
from reconfig.core.task import save_task
from reconfig.plan.search import astar
from train.cost_data import label_states
from train.cost_to_go import admissibility, load_cost_model


@pytest.fixture(scope="module")
def cost_dir(tmp_path_factory):
    from train_helpers import tiny_cost_model

    return tiny_cost_model(tmp_path_factory.mktemp("cost") / "run")


def test_labels_are_the_optimal_remaining_moves():
    tasks = [generate.scrambled_task(s, 4, 4).task for s in range(3)]
    data = label_states(tasks, neighbours=1)
    assert data.on_plan.any() and (~data.on_plan).any()
    for m in range(len(data)):
        here = data.tasks[data.task_index[m]].with_state(data.positions[m], data.rotations[m])
        assert len(astar(here).actions) == data.cost[m]
        assert data.lower[m] <= data.cost[m]


def test_admissibility_stats_on_a_tiny_case():
    stats = admissibility([1.0, 2.4, 3.6, 3.0], [1, 2, 3, 3], lower=[1, 2, 2, 2])
    assert stats["states"] == 4
    assert stats["admissible"] == 0.5  # 2.4 > 2 and 3.6 > 3
    assert stats["admissible_rounded"] == 0.75  # round(3.6) = 4 > 3
    assert stats["mae"] == pytest.approx(0.25)
    assert stats["mean_overestimate"] == pytest.approx(0.5)
    assert stats["tighter"] == 0.25  # max(bound, rounded): only the last, 3 > 2 and still <= 3
    assert stats["combined_admissible"] == 0.75
    assert stats["lower_mae"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="equal-length"):
        admissibility([1.0], [1, 2])


def test_learned_astar_plans_pass_check_plan(cost_dir):
    for n, seed in ((4, 30), (4, 31), (5, 32)):  # the attention network takes any N
        task = generate.scrambled_task(seed, n, 5).task
        result = planners.plan(task, "astar", heuristic="learned", checkpoint=str(cost_dir))
        check = rules.check_plan(task, result.actions)
        assert result.solved and check.ok and check.solved
        assert result.bound is None  # not admissible: no optimality claim
        assert result.lower_bound == astar(task, node_budget=0).lower_bound <= len(result.actions)
        assert result.plan.extra["heuristic"] == "learned"


def test_the_estimates_are_read_back_from_the_run_folder(cost_dir):
    model = load_cost_model(str(cost_dir))
    data = label_states([generate.scrambled_task(7, 4, 3).task])
    estimate = model.estimate_states(data)
    assert estimate.shape == (len(data),) and np.all(np.isfinite(estimate))
    solved = data.cost == 0
    assert np.all(estimate[solved] == 0) and np.all(estimate[~solved] >= 1)


def test_bad_checkpoint_paths_are_clear_errors(tmp_path, capsys):
    from reconfig.cli import main

    task = generate.scrambled_task(0, 4, 3).task
    missing = tmp_path / "nope"
    with pytest.raises(ValueError, match=f"checkpoint {missing}: no such directory"):
        planners.plan(task, "astar", heuristic="learned", checkpoint=str(missing))
    with pytest.raises(ValueError, match="needs checkpoint"):
        planners.plan(task, "astar", heuristic="learned")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FormatError, match=f"{empty}: not a cost-to-go run"):
        planners.plan(task, "astar", heuristic="learned", checkpoint=str(empty))
    path = tmp_path / "task.json"
    save_task(task, path)
    assert main(["plan", str(path), "--heuristic", "learned", "--checkpoint", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err


@pytest.mark.parametrize("n", [8, 16])
def test_the_committed_models_load_and_plan(n):
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "experiments" / "cost_to_go" / f"n{n}"
    model = load_cost_model(str(folder))
    assert model.config.n_modules == n
    task = generate.scrambled_task(5, n, 3).task
    result = planners.plan(task, "astar", heuristic="learned", checkpoint=str(folder))
    assert result.solved and rules.check_plan(task, result.actions).solved
