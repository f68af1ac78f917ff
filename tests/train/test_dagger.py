"""experiments/dagger.py on 4-module tasks: a round from a checkpoint, then a second call that
goes on from the saved round and its labels."""

import json
import sys
from pathlib import Path

from train_helpers import tiny_suite, tiny_toml

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))


def test_a_dagger_round_is_saved_and_a_second_call_goes_on_from_it(tmp_path, capsys):
    import dagger
    from bench_data import bc_config, clone

    from reconfig.commands.experts import build_experts
    from reconfig.core.task import load_suite

    suite = tiny_suite(tmp_path, count=4, depth=3)
    config = tiny_toml(tmp_path / "tiny.toml", suite, tmp_path / "unused")
    start = tmp_path / "start"
    _, entries = load_suite(suite)
    clone(bc_config(config, start, 2, 8, 3e-4), [build_experts("start", entries[:1], "greedy", {})], start, 0)
    runs = tmp_path / "runs"
    args = ["--config", str(config), "--start", str(start), "--tasks", str(suite), "--rounds", "1", "--states", "2",
            "--bc-steps", "2", "--batch-size", "8", "--workers", "1", "--suites", str(suite), "--widths", "1",
            "--runs", str(runs), "--out", str(tmp_path / "dagger.json")]

    assert dagger.main(args) == 0
    first = json.loads((tmp_path / "dagger.json").read_text())["rounds"]
    assert [r["round"] for r in first] == [0]
    assert first[0]["labelled"] >= len(entries)  # round 0 labels every start, then visited states
    assert first[0]["pairs"] == first[0]["new_pairs"] > 0
    assert (runs / "data" / "r0.done").exists() and sorted(runs.glob("round*")) == [runs / "round0"]

    assert dagger.main(args) == 0
    assert f"going on from {runs / 'round0'}" in capsys.readouterr().out
    second = json.loads((tmp_path / "dagger.json").read_text())["rounds"]
    assert [r["round"] for r in second] == [1]
    assert second[0]["pairs"] == first[0]["pairs"] + second[0]["new_pairs"]  # round 0's labels cloned again
    row = second[0]["suites"]["tiny-n4"][0]
    assert row["planner"] == "policy greedy" and row["tasks"] == len(entries)
