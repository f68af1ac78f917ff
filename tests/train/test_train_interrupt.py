"""Interrupting ``reconfig train`` for real (subprocesses, signals): Ctrl-C keeps the last
checkpoint whole and exits non-zero with one line; ``kill -9`` in the middle of a checkpoint
write, then the same command again, ends bit-identical to an uninterrupted run."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import chex
import pytest
from train_helpers import tiny_config, tiny_suite, tiny_toml

from train import loop
from train.checkpoint import Checkpointer, load_policy
from train.heldout import load_heldout

ROOT = Path(__file__).resolve().parents[2]


def _train(toml: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "reconfig", "train", "--config", str(toml), "--out", str(out)],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _tmp_entries(out: Path) -> list[str]:
    try:
        return [e.name for e in os.scandir(out / "checkpoints") if "tmp" in e.name]
    except FileNotFoundError:
        return []


@pytest.mark.slow
def test_ctrl_c_keeps_the_last_checkpoint_and_exits_with_one_line(tmp_path):
    suite = tiny_suite(tmp_path)
    out = tmp_path / "run"
    toml = tiny_toml(tmp_path / "tiny.toml", suite, out, train={"chunks": 40, "total_steps": 640})
    proc = _train(toml, out)
    progress = 0
    for line in proc.stdout:
        progress += line.startswith("steps")
        if progress == 2:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    said = [line for line in err.splitlines() if "reconfig train" in line]
    assert len(said) == 1 and said[0].startswith("reconfig train: interrupted; the last checkpoint, chunk "), err
    chunk = int(said[0].split("chunk ")[1].split(",")[0])
    assert 1 <= chunk < 40
    assert Checkpointer(out).latest() == chunk and not _tmp_entries(out)
    load_policy(out)  # readable
    assert not (out / ".lock").exists()


@pytest.mark.slow
def test_kill_9_during_a_checkpoint_write_then_the_same_command_resumes_bit_exactly(tmp_path):
    suite = tiny_suite(tmp_path)
    sections = {"train": {"chunks": 6, "total_steps": 96}}
    whole = tmp_path / "whole"
    loop.run(tiny_config(suite, whole, **sections), out=whole, print_fn=lambda *_: None)

    out = tmp_path / "killed"
    # env.heldout: the finished command also writes heldout.json (resume-safe, not in the whole run)
    toml = tiny_toml(tmp_path / "tiny.toml", suite, out, **sections, env={"heldout": str(suite.absolute())})
    proc = _train(toml, out)
    seen: list[str] = []
    deadline = time.monotonic() + 600
    while proc.poll() is None and time.monotonic() < deadline:
        seen = _tmp_entries(out)
        if any(not name.startswith(("0.", "1.")) for name in seen):  # writing chunk 2 or later
            proc.kill()
            break
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, "the run ended before a checkpoint write could be interrupted"
    assert seen, "killed outside a checkpoint write"
    interrupted_at = Checkpointer(out).latest()
    assert interrupted_at is not None and interrupted_at < 6

    again = _train(toml, out)
    stdout, err = again.communicate(timeout=600)
    assert again.returncode == 0, err
    assert f"resumed {out} at chunk {interrupted_at}/6" in stdout
    chex.assert_trees_all_equal(load_policy(whole)[1]["params"], load_policy(out)[1]["params"])
    lines = (out / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 6
    heldout = load_heldout(out)
    assert heldout["tasks"] == 8 and heldout["suite"] == str(suite.absolute())
