"""experiments/scaling_plots.py through bench_scaling_n.py's --plot-train and --plot-arm: each
layer's figure drawn from its benchmark's JSON rows, and bad JSON named."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))

import bench_scaling_n  # noqa: E402
import scaling_plots  # noqa: E402


def _training_row(n: int, head: str, status: str = "ok") -> dict:
    return {"status": status, "n_modules": n, "num_envs": 8, "updates": 2, "run_s": 0.5 * n, "temp_mb": n * 1.5,
            "max_rss_mb": 1000 + n, "overrides": ['env.actions="factored"', f'network.head="{head}"']}


def _arm_row(n: int) -> dict:
    return {"n": n, "moves": n // 2, "arm_s_per_attempted_move": 0.1 * n, "planning_s_per_executed_move": 0.05 * n,
            "validation_steps_per_s": 5e4 / n, "mj_geoms": n + 13}


def _png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_training_and_arm_figures_are_drawn_from_the_benchmarks_json(tmp_path):
    train = tmp_path / "train.json"
    rows = [_training_row(n, head) for n in (8, 16, 32) for head in ("pairwise", "factored")]
    train.write_text(json.dumps({"rows": rows + [_training_row(64, "pairwise", "did not finish in 900 s")]}))
    arm = [tmp_path / "arm_small.json", tmp_path / "arm_n64.json"]
    arm[0].write_text(json.dumps({"rows": [_arm_row(16), _arm_row(8)]}))
    arm[1].write_text(json.dumps({"rows": [_arm_row(64)]}))
    assert bench_scaling_n.main(["--plot-train", str(train), "--plot", str(tmp_path / "train.png")]) == 0
    assert bench_scaling_n.main(["--plot-arm", *map(str, arm), "--plot", str(tmp_path / "arm.png")]) == 0
    assert _png(tmp_path / "train.png") and _png(tmp_path / "arm.png")


def test_training_head_is_read_from_the_rows_overrides():
    assert scaling_plots.training_head(_training_row(8, "factored")) == "factored"
    assert scaling_plots.training_head({"overrides": ["env.max_steps=64"]}) == "default"


def test_a_json_without_rows_that_ran_or_a_missing_file_is_named(tmp_path):
    train = tmp_path / "train.json"
    train.write_text(json.dumps({"rows": [_training_row(8, "factored", "failed (exit 1): boom")]}))
    with pytest.raises(ValueError, match="train.json: no training row ran"):
        scaling_plots.plot_training([train], tmp_path / "x.png")
    with pytest.raises(FileNotFoundError, match="nothing.json"):
        scaling_plots.plot_arm([tmp_path / "nothing.json"], tmp_path / "x.png")
