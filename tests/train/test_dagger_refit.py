"""experiments/dagger_refit.py on 4-module tasks: a wider network cloned from saved labels, then
DAgger rounds that go on from it with its overrides and the same labels."""

import json
import sys
from pathlib import Path

from train_helpers import tiny_suite, tiny_toml

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))


def test_a_refit_variant_is_cloned_planned_and_continued_by_dagger(tmp_path, capsys):
    import dagger
    import dagger_refit
    import pytest

    from reconfig.commands.experts import build_experts
    from reconfig.core.experts import save_experts
    from reconfig.core.task import load_suite
    from train.policy import Policy

    suite = tiny_suite(tmp_path, count=4, depth=3)
    config = tiny_toml(tmp_path / "tiny.toml", suite, tmp_path / "unused")
    _, entries = load_suite(suite)
    labels = tmp_path / "labels"
    labels.mkdir()
    save_experts(build_experts("labels", entries, "greedy", {}), labels / "r0-c000.npz")
    wide = ["network.hidden=[32]", "imitation.steps=3"]
    args = ["--data", str(labels), "--config", str(config), "--variant", "small", f"wide:{','.join(wide)}",
            "--batch-size", "8", "--bc-steps", "2", "--suites", str(suite), "--widths", "1", "2",
            "--runs", str(tmp_path / "refit"), "--out", str(tmp_path / "refit.json")]

    assert dagger_refit.main(args) == 0
    variants = json.loads((tmp_path / "refit.json").read_text())["variants"]
    assert [v["variant"] for v in variants] == ["small", "wide"]
    assert variants[1]["overrides"] == wide and variants[1]["parameters"] > variants[0]["parameters"]
    assert variants[0]["pairs"] == variants[1]["pairs"] > 0
    assert [r["planner"] for r in variants[1]["suites"]["tiny-n4"]] == ["policy greedy", "policy beam 2"]
    assert Policy.load(tmp_path / "refit" / "wide").config.network.hidden == (32,)

    assert dagger_refit.main([*args, "--baselines", str(tmp_path / "refit" / "small")]) == 0
    assert "wide: cloned before" in capsys.readouterr().out  # planned again, not cloned
    again = json.loads((tmp_path / "refit.json").read_text())
    assert again["baselines"][0]["parameters"] == variants[0]["parameters"]
    plans = lambda suites: [(r["planner"], r["moves"]) for r in suites["tiny-n4"]]  # noqa: E731
    assert plans(again["baselines"][0]["suites"]) == plans(variants[0]["suites"])  # the same plans

    runs = tmp_path / "dagger"
    assert dagger.main(["--config", str(config), "--start", str(tmp_path / "refit" / "wide"), "--tasks", str(suite),
                        str(suite), "--set", "imitation.steps=3", "--with-data", str(labels), "--rounds", "1", "--states", "1",
                        "--bc-steps", "2", "--batch-size", "8", "--workers", "1", "--suites", str(suite),
                        "--widths", "1", "--runs", str(runs), "--out", str(tmp_path / "dagger.json")]) == 0
    round0 = json.loads((tmp_path / "dagger.json").read_text())["rounds"][0]
    assert round0["labelled"] == round0["visited_states"]  # the starts' labels came with --with-data
    assert round0["pairs"] == variants[1]["pairs"] + round0["new_pairs"]
    assert Policy.load(runs / "round0").config.network.hidden == (32,)  # the start's network, not --config's

    with pytest.raises(SystemExit, match="NAME:KEY=VALUE"):
        dagger_refit.main([*args[:4], "--variant", "bad:network.width"])
