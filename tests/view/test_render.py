"""Rendering: playback frames of plans and arm motions, MuJoCo offscreen pictures, MP4/GIF/PNG files.
The GL back end is chosen by tests/conftest.py; tests that draw skip where none renders here."""

import os
import signal
import subprocess
import sys
import time

import imageio.v3 as iio
import numpy as np
import pytest
from PIL import Image

from reconfig.arm import handling, kinematics
from reconfig.cli import main
from reconfig.core import generate, lattice, rules
from reconfig.core.task import Plan, save_plan, save_task
from reconfig.view import gl
from reconfig.view.playback import Playback, joint_frames
from reconfig.view.render import SceneRenderer, render


def cli_env(**changes) -> dict:
    """This environment for a child ``reconfig`` with the session's GL choice forgotten."""
    env = {k: v for k, v in os.environ.items() if k not in (gl.PROBED_ENV, "MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env.update(changes)
    return env


@pytest.fixture(scope="module")
def tiny():
    entry = generate.scrambled_task(3, 5, 3)
    return entry.task, Plan(entry.task.name, "reference", entry.reference_plan)


@pytest.fixture(scope="module")
def motion(tiny):
    task, plan = tiny
    return handling.execute_plan(task, plan.actions)


def test_plan_playback_starts_and_ends_on_the_plan_states(tiny):
    task, plan = tiny
    pb = Playback(task, plan, frames_per_move=4, hold=2)
    assert len(pb) == 2 + 4 * len(plan.actions) + 2
    end = rules.State.of(task)
    for a in plan.actions:
        end = rules.apply(task, end, a)
    np.testing.assert_allclose(pb[0].transforms[:, :3, 3], task.positions)
    np.testing.assert_allclose(pb[len(pb) - 1].transforms[:, :3, 3], end.positions)
    assert pb.distances[-1] == 0 and pb[len(pb) - 1].caption.endswith("distance to goal 0")
    mid = pb[2 + 4 * 1 + 2]  # half-way through move 1
    i = plan.actions[1][0]
    assert mid.move == 1 and mid.carried == i and f"move 2/{len(plan.actions)}  module {i}" in mid.caption
    assert not np.allclose(mid.transforms[i, :3, 3], pb.states[1].positions[i])


def test_rendered_frames_are_not_empty_and_differ_between_moves(tiny, gl_backend):
    task, plan = tiny
    pb = Playback(task, plan, frames_per_move=4, hold=1)
    with SceneRenderer(pb, 160, 128) as scene:
        a = scene.draw(pb[1 + 2], 3, len(pb)).astype(np.int16)      # during move 0
        b = scene.draw(pb[1 + 4 + 2], 3, len(pb)).astype(np.int16)  # during move 1, same camera
    assert a.shape == (128, 160, 3)
    assert a.std() > 10 and len(np.unique(a.reshape(-1, 3), axis=0)) > 50
    assert np.abs(a - b).sum(axis=2).astype(bool).mean() > 0.005


def test_mp4_gif_and_png_files(tiny, tmp_path, gl_backend):
    task, plan = tiny
    mp4 = render(task, plan, tmp_path / "a.mp4", width=160, height=128, frames_per_move=2, progress=False)
    frames = list(iio.imiter(mp4.path))
    assert len(frames) == mp4.frames and frames[0].shape == (128, 160, 3)
    gif = render(task, plan, tmp_path / "a.gif", width=160, height=128, frames_per_move=2, progress=False)
    with Image.open(gif.path) as im:
        assert im.n_frames == gif.frames
    png = render(task, plan, tmp_path / "a.png", width=160, height=128, frames_per_move=2, frame=0)
    assert iio.imread(png.path).shape == (128, 160, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.mp4", "a.png"]  # no partial files
    with pytest.raises(ValueError, match="frame 999"):
        render(task, plan, tmp_path / "b.png", width=160, height=128, frame=999)


def test_joint_frames_end_at_the_tool():
    q = np.array([0.3, -0.7, 1.1, 0.4, -0.2])
    frames = joint_frames(q)
    np.testing.assert_allclose(frames[-1], kinematics.forward_kinematics(q), atol=1e-12)
    lengths = np.linalg.norm(np.diff(frames[:, :3, 3], axis=0), axis=1)
    np.testing.assert_allclose(lengths, kinematics.LINKS)


def test_motion_playback_carries_the_module_on_the_tool(tiny, motion):
    task, plan = tiny
    pb = Playback(task, plan, motion, max_frames=10_000, hold=0)
    assert len(pb) == motion.n_samples  # every sample when the budget allows
    grasp = next(e for e in motion.events if e["kind"] == "grasp")
    release = next(e for e in motion.events if e["kind"] == "release")
    i = grasp["module"]
    before, during, after = pb[grasp["sample"] - 1], pb[(grasp["sample"] + release["sample"]) // 2], pb[release["sample"]]
    np.testing.assert_allclose(before.transforms[i, :3, 3], pb.states[0].positions[i])
    assert during.carried == i and during.state == 0
    # the carried module keeps its pose relative to the tool from grasp to release
    tool = pb._motion_track.tool
    rel0 = np.linalg.inv(tool[grasp["sample"]]) @ pb[grasp["sample"]].transforms[i]
    rel1 = np.linalg.inv(tool[release["sample"] - 1]) @ pb[release["sample"] - 1].transforms[i]
    np.testing.assert_allclose(rel0, rel1, atol=1e-9)
    # released in its target cell with its new pose, and the state advances
    assert after.state == 1
    np.testing.assert_allclose(after.transforms[i, :3, 3], pb.states[1].positions[i], atol=1e-6)
    np.testing.assert_allclose(after.transforms[i, :3, :3], lattice.ROTATIONS[pb.states[1].rotations[i]], atol=1e-6)
    # the arm's base end sits on its foothold, its tool end at the forward kinematics
    s = grasp["sample"]
    np.testing.assert_allclose(during.arm[0], motion.foothold_frames[motion.foothold[(s + release["sample"]) // 2]][:3, 3])
    np.testing.assert_allclose(pb[s].arm[-1], tool[s][:3, 3], atol=1e-9)
    last = pb[len(pb) - 1]
    assert last.state == len(plan.actions) and pb.distances[last.state] == 0


def test_motion_render_has_the_arm(tiny, motion, tmp_path, gl_backend):
    task, plan = tiny
    pb = Playback(task, plan, motion, max_frames=40, hold=0)
    assert len(pb) <= 41 and all(f.arm is not None for f in pb)
    out = render(task, plan, tmp_path / "m.png", motion, width=160, height=128, max_frames=40)
    assert iio.imread(out.path).std() > 10


def test_cli_render_and_errors(tiny, tmp_path, capsys, gl_backend):
    task, plan = tiny
    save_task(task, tmp_path / "t.json")
    save_plan(plan, tmp_path / "p.json")
    args = [str(tmp_path / "t.json"), str(tmp_path / "p.json")]
    assert main(["render", *args, "--out", str(tmp_path / "f.png"), "--size", "160x128"]) == 0
    assert (tmp_path / "f.png").exists()
    assert main(["render", *args, "--out", str(tmp_path / "f.avi")]) == 2
    assert main(["render", *args, "--out", str(tmp_path / "f.png"), "--size", "100x100"]) == 2
    assert main(["render", *args, "--out", str(tmp_path / "f.png"), "--motion", str(tmp_path / "none.npz")]) == 2
    assert main(["view", *args, "--out", str(tmp_path / "v.html"), "--frames-per-move", "2"]) == 0
    assert (tmp_path / "v.html").stat().st_size > 100_000
    err = capsys.readouterr().err
    assert "--size" in err and "use .mp4, .gif or .png" in err and "none.npz" in err


def test_cli_render_falls_back_to_osmesa_when_egl_fails(tiny, tmp_path, osmesa):
    task, plan = tiny
    save_task(task, tmp_path / "t.json")
    save_plan(plan, tmp_path / "p.json")
    # no EGL vendor library: EGL cannot create a display, OSMesa still renders
    env = cli_env(MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl", __EGL_VENDOR_LIBRARY_FILENAMES=str(tmp_path / "none.json"))
    proc = subprocess.run([sys.executable, "-m", "reconfig", "render", str(tmp_path / "t.json"), str(tmp_path / "p.json"),
                           "--out", str(tmp_path / "f.png"), "--size", "160x128"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "retrying with MUJOCO_GL=osmesa" in proc.stderr
    assert iio.imread(tmp_path / "f.png").std() > 10


def test_cli_render_in_a_plain_shell_picks_a_headless_back_end(tiny, tmp_path, gl_backend):
    task, plan = tiny
    save_task(task, tmp_path / "t.json")
    save_plan(plan, tmp_path / "p.json")
    proc = subprocess.run([sys.executable, "-m", "reconfig", "render", str(tmp_path / "t.json"), str(tmp_path / "p.json"),
                           "--out", str(tmp_path / "f.png"), "--size", "160x128"],
                          capture_output=True, text=True, env=cli_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "GLFW" not in proc.stderr and iio.imread(tmp_path / "f.png").std() > 10


def test_cli_render_without_gl_is_one_line(tiny, tmp_path):
    task, plan = tiny
    save_task(task, tmp_path / "t.json")
    save_plan(plan, tmp_path / "p.json")
    env = cli_env(MUJOCO_GL="glfw")
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    proc = subprocess.run([sys.executable, "-m", "reconfig", "render", str(tmp_path / "t.json"), str(tmp_path / "p.json"),
                           "--out", str(tmp_path / "f.png"), "--size", "160x128"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("reconfig render: error: offscreen rendering is not available: "
                                                    "MUJOCO_GL=glfw"), proc.stderr
    assert not (tmp_path / "f.png").exists() and sorted(os.listdir(tmp_path)) == ["p.json", "t.json"]


def test_gl_probe_survives_an_abort_in_the_child(monkeypatch):
    monkeypatch.setattr(gl, "_PROBE", "import os; os.abort()")
    assert gl.probe("egl") == "the GL library killed the process (SIGABRT)"
    monkeypatch.setattr(gl, "_PROBE", "raise SystemExit(3)")
    assert gl.probe("egl") == "exit status 3"


def test_killed_render_leaves_no_partial_file_and_no_ffmpeg(tiny, tmp_path, gl_backend):
    task, plan = tiny
    save_task(task, tmp_path / "t.json")
    save_plan(plan, tmp_path / "p.json")
    out = tmp_path / "v.mp4"
    proc = subprocess.Popen([sys.executable, "-m", "reconfig", "render", str(tmp_path / "t.json"), str(tmp_path / "p.json"),
                             "--out", str(out), "--size", "160x128", "--frames-per-move", "400"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ)
    deadline = time.monotonic() + 60
    while not (children := _children(proc.pid)):  # the GL probe, then ffmpeg
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(1.0)  # frames are being written
    children = _children(proc.pid)
    assert any(p.name.endswith(".partial.mp4") for p in tmp_path.iterdir())
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err, err
    assert sorted(os.listdir(tmp_path)) == ["p.json", "t.json"]
    for pid in children:
        assert not os.path.exists(f"/proc/{pid}") or _state(pid) == "Z", f"child {pid} still runs"


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(x) for x in f.read().split()]


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return "gone"


def test_motion_of_another_plan_is_refused(tiny, motion):
    task, plan = tiny
    with pytest.raises(ValueError, match="moves, plan has"):
        Playback(task, Plan(task.name, "x", plan.actions[:-1]), motion)
    other = generate.scrambled_task(4, 5, 3).task
    with pytest.raises(ValueError, match="not 'scramble-n5-f3-s4'"):
        Playback(other, Plan(other.name, "x", ()), motion)
