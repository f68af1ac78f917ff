"""Run directories: resume only with the same config, --fresh starts over, one run at a time,
no chunk logged twice, corrupted checkpoints and NaN metrics in one line."""

import gc
import json
import math
import signal
import struct
from pathlib import Path

import pytest
from train_helpers import tiny_config, tiny_suite

from reconfig.cli import main
from reconfig.core.io import FormatError
from reconfig.core.task import load_suite, save_task
from train import loop
from train.checkpoint import Checkpointer, interrupts_recorded
from train.config import ConfigError
from train.logging import RunLogger
from train.rundir import RunLock


def _quiet(*_):
    pass


def _chunks(run_dir: Path) -> list[int]:
    return [json.loads(line)["chunk"] for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _flip_bytes(folder: Path) -> None:
    """Flip a byte in the middle of every data file (b-tree nodes among them, which carry CRCs)."""
    for path in (p for p in folder.rglob("d/*") if p.is_file()):
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))


def test_resume_refuses_changes_fresh_starts_over_and_no_chunk_is_logged_twice(tmp_path, capsys):
    suite = tiny_suite(tmp_path)
    out = tmp_path / "run"
    config = tiny_config(suite, out, train={"chunks": 3, "total_steps": 48})
    loop.run(config, out=out, print_fn=_quiet, stop_after=1)
    assert Checkpointer(out).latest() == 1 and _chunks(out) == [1]
    # a run killed between its log line and its checkpoint leaves a record of chunk 2
    with open(out / "metrics.jsonl", "a") as f:
        f.write(json.dumps({"chunk": 2, "env_steps": 32}) + "\n")
    saved = (out / "config.json").read_bytes()

    changed = tiny_config(suite, out, train={"chunks": 3, "total_steps": 48}, algo={"lr_actor": 5e-4})
    with pytest.raises(ConfigError, match=r"cannot resume with a changed config: algo.lr_actor \(0.0001 -> 0.0005\)"):
        loop.run(changed, out=out, print_fn=_quiet)
    layout = tiny_config(suite, out, train={"chunks": 3, "total_steps": 48, "shard": "none"})
    with pytest.raises(ConfigError, match=r"train.shard \('auto' -> 'none'\); pass --allow-changes"):
        loop.run(layout, out=out, print_fn=_quiet)
    assert (out / "config.json").read_bytes() == saved  # nothing overwritten before the check
    with RunLock(out), pytest.raises(FormatError, match=r"in use by another training run \(pid \d+"):
        loop.run(config, out=out, print_fn=_quiet)

    lines = []
    loop.run(layout, out=out, print_fn=lines.append, allow_changes=True)
    assert any(line.startswith("resumed") for line in lines)
    assert _chunks(out) == [1, 2, 3]
    assert not (out / ".lock").exists()

    lines = []
    loop.run(config, out=out, print_fn=lines.append, resume=False, stop_after=1)
    assert any(line.startswith("--fresh: removing the previous run's checkpoints") for line in lines)
    assert Checkpointer(out).latest() == 1 and _chunks(out) == [1]

    # a checkpoint of another env (the suite file now holds 5-module tasks) is refused
    other = tiny_suite(tmp_path, n_modules=5)
    suite.write_bytes(other.read_bytes())
    with pytest.raises(ConfigError, match=r"checkpoints are of another env \(n_modules 4 -> 5"):
        loop.run(config, out=out, print_fn=_quiet)


def test_a_corrupted_checkpoint_is_one_line_exit_2(tmp_path, capsys):
    suite = tiny_suite(tmp_path)
    out = tmp_path / "run"
    config = tiny_config(suite, out)
    loop.run(config, out=out, print_fn=_quiet)
    _flip_bytes(out / "checkpoints" / "2" / "state")
    with pytest.raises(FormatError, match=r"checkpoints/2: unreadable checkpoint \(DATA_LOSS: .*CRC"):
        loop.run(config, out=out, print_fn=_quiet)
    capsys.readouterr()
    cases = {
        "crc": lambda d: _flip_bytes(d / "checkpoints" / "2" / "policy"),
        "truncated": lambda d: [p.write_bytes(p.read_bytes()[:7]) for p in (d / "checkpoints" / "2" / "policy").rglob("d/*")],
        "no policy item": lambda d: [p.unlink() for p in (d / "checkpoints" / "2" / "policy").rglob("*") if p.is_file()],
        "not a run": lambda d: (d / "config.json").unlink(),
    }
    task = tmp_path / "task.json"
    save_task(load_suite(suite)[1][0].task, task)
    for name, damage in cases.items():
        damage(out)
        for argv in (["eval", "--checkpoint", str(out), "--suite", str(suite)],
                     ["plan", "--planner", "policy", "--checkpoint", str(out), str(task)]):
            code = main(argv)
            err = capsys.readouterr().err
            assert code == 2, (name, argv[0])
            assert err.count("\n") == 1 and str(out) in err, (name, argv[0], err)


def test_a_lock_left_by_a_dead_run_is_taken_over(tmp_path):
    (tmp_path / ".lock").write_text("999999999 elsewhere\n")
    with RunLock(tmp_path) as lock:
        assert lock.stale == "999999999 elsewhere"
        assert (tmp_path / ".lock").read_text().split()[0].isdigit()
        with pytest.raises(FormatError, match="in use by another training run"):
            RunLock(tmp_path).acquire()
    assert not (tmp_path / ".lock").exists()


def _scalars(tb_dir: Path) -> list[tuple[str, float]]:
    """(tag, value) of every scalar in the TensorBoard event files (TFRecord framing)."""
    from tensorboardX.proto import event_pb2

    out = []
    for path in sorted(tb_dir.glob("events.*")):
        data = path.read_bytes()
        pos = 0
        while pos + 12 <= len(data):
            (length,) = struct.unpack("<Q", data[pos:pos + 8])
            event = event_pb2.Event.FromString(data[pos + 12:pos + 12 + length])
            pos += 12 + length + 4
            out += [(v.tag, v.simple_value) for v in event.summary.value]
    return out


def test_a_chunk_without_finished_episodes_prints_a_dash_and_writes_no_nan(tmp_path):
    lines = []
    logger = RunLogger(tmp_path, 64, print_fn=lines.append)
    logger.log(32, 32, 0.5, {"mean_return": math.nan, "success_rate": math.nan, "loss": 0.25})
    logger.log(64, 32, 0.5, {"mean_return": -1.5, "success_rate": 0.5, "loss": 0.125})
    logger.close()
    assert "return       -  success     -   ETA" in lines[0] and "(no episode finished)" in lines[0]
    assert "nan" not in lines[0].lower()
    assert "return  -1.500  success  50.0%" in lines[1]
    records = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert records[0]["mean_return"] is None and records[1]["mean_return"] == -1.5
    scalars = _scalars(tmp_path / "tb")
    assert ("loss", 0.25) in scalars and ("mean_return", -1.5) in scalars
    assert all(math.isfinite(v) for _, v in scalars)
    assert sum(tag == "mean_return" for tag, _ in scalars) == 1


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_ctrl_c_swallowed_in_a_gc_callback_still_stops_the_loop():
    """jax registers a gc callback; a KeyboardInterrupt raised inside one is only printed by
    Python ("Exception ignored"), so the loop also checks the recorded interrupt."""
    def callback(phase, info):
        if phase == "start":
            signal.raise_signal(signal.SIGINT)

    with interrupts_recorded() as interrupted:
        gc.callbacks.append(callback)
        try:
            gc.collect()  # the KeyboardInterrupt raised in the callback does not reach us
        finally:
            gc.callbacks.remove(callback)
        assert interrupted()


def test_a_policy_saved_on_a_gpu_loads_as_numpy_on_this_host():
    """The shipped n64 was saved on a GPU (its shardings name cuda:0); restoring them on a CPU
    host is orbax's "Topology mismatch", so ``load_policy`` reads NumPy arrays instead."""
    import jax
    import numpy as np

    from train.checkpoint import load_policy

    shipped = Path(__file__).resolve().parents[2] / "experiments" / "checkpoints" / "n64"
    assert "cuda:0" in (shipped / "checkpoints" / "1" / "policy" / "_sharding").read_text()
    config, item = load_policy(shipped)
    leaves = jax.tree.leaves(item["params"])
    assert leaves and all(isinstance(leaf, np.ndarray) for leaf in leaves)
    assert config.network.kind == "attention"
