"""Every malformed input gets one line on stderr and exit status 2 at the CLI, never a traceback:
one table of cases over task, plan, suite and motion files, limits, non-regular files and
outputs that would destroy an input. Each case runs ``reconfig.cli.main`` in-process."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from reconfig import cli
from reconfig.arm import handling
from reconfig.arm.motion import save_motion
from reconfig.core import generate
from reconfig.core.task import Plan, save_plan, save_suite, save_task


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Valid inputs (task, plan, suite, motion) and malformed variants, by name."""
    d = tmp_path_factory.mktemp("bad-input")
    entry = generate.scrambled_task(3, 5, 2)
    other = generate.scrambled_task(4, 5, 2)
    save_task(entry.task, d / "t.json")
    save_plan(Plan(entry.task.name, "reference", entry.reference_plan), d / "p.json")
    save_suite("s", [entry], d / "s.json")
    save_task(other.task, d / "other.json")
    save_motion(handling.execute_plan(entry.task, entry.reference_plan), d / "m.npz")
    task = json.loads((d / "t.json").read_text())

    def task_text(edit=None) -> str:
        data = json.loads(json.dumps(task))
        if edit:
            edit(data)
        return json.dumps(data, ensure_ascii=False)

    def renamed_types(t) -> None:
        """Type names whose initials collide or are no single printable character."""
        names = dict(zip(t["types"], ["\u00df", "ss", "e\u0301", "\u00e9", "\u200b", "SS", "x", "y", "z"]))
        t["types"] = {names[k]: v for k, v in t["types"].items()}
        for item in t["modules"] + t["goal"]:
            item["type"] = names[item["type"]]

    (d / "random.json").write_bytes(np.random.default_rng(0).bytes(300))
    (d / "latin1.json").write_bytes(task_text(lambda t: t.update(name="caf\u00e9")).encode("latin-1"))
    (d / "utf16.json").write_bytes(task_text().encode("utf-16"))
    (d / "huge-bound.json").write_text(task_text().replace('"bounds": 8', '"bounds": ' + "9" * 5000))
    (d / "big-bound.json").write_text(task_text().replace('"bounds": 8', '"bounds": 10000000'))
    (d / "nan.json").write_text(task_text().replace('"bounds": 8', '"bounds": NaN'))
    (d / "inf.json").write_text(task_text().replace('"bounds": 8', '"bounds": 1e999'))
    (d / "dup.json").write_text(task_text().replace('"bounds": 8', '"bounds": 8, "bounds": 9'))
    (d / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    (d / "bad.json").write_text('{"format": "reconfig-task/1",\n "name": }')
    (d / "folder.json").mkdir()
    os.mkfifo(d / "fifo.json")
    (d / "unicode.json").write_text(task_text(renamed_types))
    plan = json.loads((d / "p.json").read_text())
    (d / "huge-index.json").write_text(json.dumps({**plan, "actions": [[1, 0, 0, 0]]}).replace("[1, 0, 0, 0]", "[" + "7" * 5000 + ", 0, 0, 0]"))
    (d / "big-index.json").write_text(json.dumps({**plan, "actions": [[10**18, 0, 0, 0]]}))
    (d / "latin1-plan.json").write_bytes(json.dumps({**plan, "planner": "x"}).replace('"x"', '"\u00e9"').encode("latin-1"))
    raw = (d / "m.npz").read_bytes()
    (d / "truncated.npz").write_bytes(raw[: len(raw) // 2])
    (d / "corrupt.npz").write_bytes(raw[:200] + bytes(b ^ 0xFF for b in raw[200:400]) + raw[400:])
    with np.load(d / "m.npz") as z:
        arrays = {k: z[k] for k in z.files}
    for name, change in {"dt0": {"dt": np.array(0.0)}, "dtneg": {"dt": np.array(-0.05)},
                         "nanq": {"q": np.where(np.arange(len(arrays["q"]))[:, None] == 3, np.nan, arrays["q"])},
                         "strq": {"q": arrays["q"].astype(str)},
                         "moved": {"positions": arrays["positions"] + np.array([0, 0, 1]) * (np.arange(5) > 0)[:, None]},
                         "renamed": {"task": np.array("another-task")}}.items():
        np.savez_compressed(d / f"{name}.npz", **{**arrays, **change})
    os.symlink(d / "p.json", d / "link.json")
    os.symlink(d / "nowhere.html", d / "link.html")
    return d


# name: (argv with {d} for the folder, environment, expected exit status, text the error must hold)
CASES = {
    "missing task": (["task", "show", "{d}/nope.json"], {}, 2, "nope.json: cannot read: No such file"),
    "bad JSON": (["task", "show", "{d}/bad.json"], {}, 2, "not valid JSON: Expecting value at line 2"),
    "random bytes": (["task", "show", "{d}/random.json"], {}, 2, "random.json: not UTF-8 text"),
    "latin-1 name": (["task", "show", "{d}/latin1.json"], {}, 2, "not UTF-8 text: byte 0xe9"),
    "UTF-16": (["check", "{d}/utf16.json", "{d}/p.json"], {}, 2, "looks like UTF-16"),
    "latin-1 plan": (["check", "{d}/t.json", "{d}/latin1-plan.json"], {}, 2, "latin1-plan.json: not UTF-8 text"),
    "5000-digit bound": (["task", "show", "{d}/huge-bound.json"], {}, 2, "an integer of 5000 digits"),
    "bound over the limit": (["plan", "{d}/big-bound.json"], {}, 2, "bounds: must be <= 100000"),
    "5000-digit index": (["check", "{d}/t.json", "{d}/huge-index.json"], {}, 2, "an integer of 5000 digits"),
    "int64 index": (["handle", "{d}/t.json", "{d}/big-index.json", "--out", "{d}/o.npz"], {}, 2,
                    "actions[0][0]: must be <= 2147483647"),
    "NaN": (["task", "show", "{d}/nan.json"], {}, 2, "NaN is not a JSON number"),
    "infinity": (["task", "show", "{d}/inf.json"], {}, 2, "the number 1e999 is out of range"),
    "duplicate key": (["task", "show", "{d}/dup.json"], {}, 2, 'duplicate key "bounds"'),
    "deep nesting": (["task", "show", "{d}/deep.json"], {}, 2, "nested too deeply"),
    "unicode type names": (["task", "show", "{d}/unicode.json"], {}, 0, ""),
    "file over the limit": (["task", "show", "{d}/t.json"], {"RECONFIG_MAX_FILE_BYTES": "100"}, 2,
                            "more than the input limit of 100 (set RECONFIG_MAX_FILE_BYTES"),
    "modules over the limit": (["task", "show", "{d}/t.json"], {"RECONFIG_MAX_MODULES": "3"}, 2,
                               "modules: 5 entries, more than the limit of 3 modules (set RECONFIG_MAX_MODULES"),
    "bad limit": (["task", "show", "{d}/t.json"], {"RECONFIG_MAX_MODULES": "lots"}, 2,
                  "environment variable RECONFIG_MAX_MODULES: expected a positive integer"),
    "suite over the limit": (["validate", "--suite", "{d}/s.json"], {"RECONFIG_MAX_MODULES": "4"}, 2,
                             "tasks[0].task.modules: 5 entries"),
    "FIFO": (["task", "show", "{d}/fifo.json"], {}, 2, "fifo.json: not a regular file"),
    "device": (["check", "/dev/zero", "{d}/p.json"], {}, 2, "/dev/zero: not a regular file"),
    "folder": (["task", "show", "{d}/folder.json"], {}, 2, "folder.json: is a folder"),
    "FIFO motion": (["validate", "{d}/t.json", "{d}/fifo.json"], {}, 2, "fifo.json: not a regular file"),
    "truncated motion": (["render", "{d}/t.json", "{d}/p.json", "--motion", "{d}/truncated.npz", "--out", "{d}/r.png"],
                         {}, 2, "truncated.npz: cannot read motion file"),
    "corrupt motion": (["validate", "{d}/t.json", "{d}/corrupt.npz"], {}, 2, "corrupt.npz: cannot read motion file"),
    "motion dt 0": (["validate", "{d}/t.json", "{d}/dt0.npz"], {}, 2, "dt0.npz: dt: must be a positive finite"),
    "motion dt < 0": (["view", "{d}/t.json", "{d}/p.json", "--motion", "{d}/dtneg.npz", "--out", "{d}/v.html"], {}, 2,
                      "dt: must be a positive finite time step in seconds, got -0.05"),
    "motion NaN angle": (["validate", "{d}/t.json", "{d}/nanq.npz"], {}, 2, "nanq.npz: q: not finite at index [3, 0]"),
    "motion text angles": (["validate", "{d}/t.json", "{d}/strq.npz"], {}, 2, "q: expected numbers, got dtype <U"),
    "motion of another task": (["validate", "{d}/t.json", "{d}/renamed.npz"], {}, 2,
                               "the motion is of task 'another-task'"),
    "motion of another structure": (["validate", "{d}/t.json", "{d}/moved.npz"], {}, 2,
                                    "does not start from the task's configuration"),
    "motion for another task file": (["validate", "{d}/other.json", "{d}/m.npz"], {}, 2, "the motion is of task"),
    "plan onto its task": (["plan", "{d}/t.json", "--out", "{d}/t.json"], {}, 2,
                           "--out {d}/t.json: is the input {d}/t.json; refusing to overwrite it"),
    "handle onto its plan": (["handle", "{d}/t.json", "{d}/p.json", "--out", "{d}/p.json"], {}, 2, "is the input"),
    "validate report onto its task": (["validate", "{d}/t.json", "{d}/p.json", "--json", "{d}/t.json"], {}, 2,
                                      "--json {d}/t.json: is the input"),
    "eval onto its suite": (["eval", "--checkpoint", "{d}", "--suite", "{d}/s.json", "--out", "{d}/s.json"], {}, 2,
                            "is the input"),
    "render onto its motion": (["render", "{d}/t.json", "{d}/p.json", "--motion", "{d}/m.npz", "--out", "{d}/m.npz"],
                               {}, 2, "is the input"),
    "view onto its plan by a link": (["view", "{d}/t.json", "{d}/p.json", "--out", "{d}/link.json"], {}, 2, "is the input"),
    "plan onto a symlink": (["plan", "{d}/t.json", "--out", "{d}/link.html"], {}, 2,
                            "link.html: is a symbolic link; refusing to replace it"),
    "view onto a symlink": (["view", "{d}/t.json", "{d}/p.json", "--out", "{d}/link.html"], {}, 2, "is a symbolic link"),
    "plan onto a folder": (["plan", "{d}/t.json", "--out", "{d}/folder.json"], {}, 2,
                           "folder.json: exists and is not a regular file"),
    "plan onto a device": (["plan", "{d}/t.json", "--out", "/dev/null"], {}, 2, "/dev/null: exists and is not a regular file"),
    "out of bounds": (["task", "show", "{d}/oob.json"], {}, 2, "modules[1].pos: [9, 9, 9] is outside bounds 8"),
    "policy without checkpoint": (["plan", "{d}/t.json", "--planner", "policy"], {}, 2, "name one with --checkpoint DIR"),
    "suite and task": (["validate", "--suite", "{d}/s.json", "{d}/t.json"], {}, 2, "not both"),
    "handle dt": (["handle", "{d}/t.json", "{d}/p.json", "--out", "{d}/o.npz", "--dt", "nan"], {}, 2,
                  "--dt: must be positive"),
    "validate dt": (["validate", "{d}/t.json", "{d}/p.json", "--dt", "0"], {}, 2, "--dt: must be positive"),
    "experts onto its suite": (["experts", "{d}/s.json", "--out", "{d}/s.json"], {}, 2, "is the input"),
    "random task over the module limit": (["task", "random", "-n", "20", "-o", "{d}/r.json"],
                                          {"RECONFIG_MAX_MODULES": "10"}, 2, "--modules: must be 1..10"),
    "random task bounds": (["task", "random", "--bounds", "1000000", "-o", "{d}/r.json"], {}, 2, "--bounds 0..100000"),
    "render size": (["render", "{d}/t.json", "{d}/p.json", "--out", "{d}/r.png", "--size", "100x100"], {}, 2, "--size"),
}


@pytest.fixture(scope="module")
def oob(files):
    data = json.loads((files / "t.json").read_text())
    data["modules"][1]["pos"] = [9, 9, 9]
    (files / "oob.json").write_text(json.dumps(data))


@pytest.mark.parametrize("case", list(CASES))
def test_malformed_input_is_one_line(case, files, oob, capsys, monkeypatch):
    argv, env, status, expected = CASES[case]
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    before = {p.name: p.stat().st_mtime_ns for p in files.iterdir() if not p.is_symlink()}
    code = cli.main([a.format(d=files) for a in argv])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    if status == 0:
        assert code == 0 and not lines, err
        return
    assert code == status, (out, err)
    assert len(lines) == 1 and lines[0].startswith(f"reconfig {argv[0]}: error: "), err
    assert expected.format(d=files) in lines[0], lines[0]
    after = {p.name: p.stat().st_mtime_ns for p in files.iterdir() if not p.is_symlink()}
    assert after == before, "an input or an unrelated file was changed"  # nothing written, nothing left behind


def test_closed_output_pipe_ends_quietly(files):
    """``reconfig task show TASK | head -1``: no BrokenPipeError traceback."""
    from tests.core.test_task_show import block_task

    save_task(block_task(16, 20), files / "block.json")  # ~300 KB of output: more than a pipe holds (64 KB)
    proc = subprocess.Popen([sys.executable, "-m", "reconfig", "task", "show", str(files / "block.json")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.readline().startswith(b"task block-16")
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == cli.BROKEN_PIPE_STATUS and err == "", err


def test_atomic_writes_use_unique_temporary_names(tmp_path):
    from reconfig.core.io import temporary_sibling, write_bytes_atomic

    out = tmp_path / "r.mp4"
    a, b = temporary_sibling(out, ".partial.mp4"), temporary_sibling(out, ".partial.mp4")
    assert a != b and a.parent == b.parent == tmp_path and a.name.startswith(".r.mp4.")
    a.unlink()
    b.unlink()
    write_bytes_atomic(out, b"x")
    write_bytes_atomic(out, b"yz")
    assert out.read_bytes() == b"yz" and sorted(p.name for p in tmp_path.iterdir()) == ["r.mp4"]
