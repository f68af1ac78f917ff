"""MuJoCo offscreen rendering of a reconfiguration to MP4, GIF or PNG.

Modules are boxes coloured by type with their functional face marked by a plate; unsatisfied
goal cells are translucent ghosts in the colour of the type wanted there (with the required
facing marked); the arm is drawn from the motion's joint angles at its foothold. Each frame
gets a caption (move, module, from, to, distance to goal), a legend of types and a progress
bar of the plan, drawn with Pillow. MP4 goes through imageio-ffmpeg's packaged ffmpeg.

Headless rendering needs ``MUJOCO_GL=egl`` (or ``osmesa``) set before mujoco is imported
(``reconfig.view.gl``); ``check_gl`` finds out in a child process whether it works here.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import sys
import threading
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from reconfig.arm.motion import Motion
from reconfig.core import lattice
from reconfig.core.io import check_output, temporary_sibling
from reconfig.core.task import Plan, Task
from reconfig.view import gl
from reconfig.view.playback import Frame, Playback, type_colours

gl.set_default()
import mujoco  # noqa: E402  (MUJOCO_GL must be set first)

FORMATS = (".mp4", ".gif", ".png")
MODULE_HALF = 0.46
FACE_PLATE = (0.32, 0.05)  # half width, half thickness of the functional-face plate
FACE_COLOUR = (0.06, 0.06, 0.08)
GHOST_ALPHA = 0.22
ARM_COLOUR = (0.82, 0.84, 0.88, 1.0)
ARM_RADIUS = 0.09

_SCENE_XML = """
<mujoco>
  <visual>
    <global offwidth="{w}" offheight="{h}" fovy="40"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
    <quality offsamples="4"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.10 0.12 0.20" rgb2="0.01 0.01 0.03"
             width="256" height="256"/>
  </asset>
  <worldbody>
    <light directional="true" pos="0 0 10" dir="-0.3 -0.4 -1" diffuse="0.5 0.5 0.5"/>
  </worldbody>
</mujoco>
"""


@dataclasses.dataclass
class RenderResult:
    """What ``render`` wrote: the file, its number of frames and their size."""

    path: Path
    frames: int
    width: int
    height: int


class Camera:
    """A free camera that keeps the whole process's extent in view while orbiting slowly."""

    def __init__(self, playback: Playback, aspect: float, fovy: float = 40.0, orbit_deg: float = 60.0):
        lo, hi = playback.extent()
        self.lookat = (lo + hi) / 2.0
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1.0)
        half = np.radians(fovy) / 2.0
        half_h = np.arctan(np.tan(half) * min(aspect, 1.0))  # horizontal half angle if narrower
        self.distance = 0.85 * radius / np.sin(min(half, half_h))  # a sphere bound is loose for a box
        self.orbit = orbit_deg

    def at(self, k: int, n: int) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance = self.distance
        cam.elevation = -28.0
        cam.azimuth = 35.0 + self.orbit * (k / max(n - 1, 1))
        return cam


class SceneRenderer:
    """Draws frames of one playback with a MuJoCo offscreen renderer; close() frees the context."""

    def __init__(self, playback: Playback, width: int = 640, height: int = 480):
        self.pb = playback
        self.width, self.height = width, height
        self.model = mujoco.MjModel.from_xml_string(_SCENE_XML.format(w=width, h=height))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.renderer = mujoco.Renderer(self.model, height, width, max_geom=4096)
        self.camera = Camera(playback, width / height)
        self.colours = type_colours(playback.task)
        self.font = ImageFont.load_default(size=max(11, height // 32))
        self.small = ImageFont.load_default(size=max(9, height // 40))

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- 3-D scene ----------------------------------------------------------------------------

    def _geom(self, kind, size, pos, mat, rgba):
        """Append a geom to the scene; None when the scene is full."""
        scn = self.renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return None
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(geom, kind, np.asarray(size, float), np.asarray(pos, float),
                            np.asarray(mat, float).reshape(9), np.asarray(rgba, np.float32))
        scn.ngeom += 1
        return geom

    def _cube(self, centre, rot, colour, alpha: float, half: float, face: int | None) -> None:
        box = mujoco.mjtGeom.mjGEOM_BOX
        self._geom(box, [half] * 3, centre, rot, [*colour, alpha])
        if face is not None:
            size = np.full(3, FACE_PLATE[0])
            axis = int(np.argmax(np.abs(lattice.FACE_NORMALS[face])))
            size[axis] = FACE_PLATE[1]
            pos = centre + rot @ lattice.FACE_NORMALS[face] * (half + FACE_PLATE[1] * 0.5)
            self._geom(box, size, pos, rot, [*FACE_COLOUR, min(1.0, alpha * 1.8)])

    def _arm(self, points: np.ndarray) -> None:
        for a, b in zip(points[:-1], points[1:]):
            link = self._geom(mujoco.mjtGeom.mjGEOM_CAPSULE, [0, 0, 0], [0, 0, 0], np.eye(3), ARM_COLOUR)
            if link is not None:
                mujoco.mjv_connector(link, mujoco.mjtGeom.mjGEOM_CAPSULE, ARM_RADIUS, a, b)
        for n, p in enumerate(points):
            end = n in (0, len(points) - 1)
            colour = (0.95, 0.55, 0.10, 1.0) if end else (0.35, 0.37, 0.42, 1.0)
            self._geom(mujoco.mjtGeom.mjGEOM_SPHERE, [ARM_RADIUS * (1.9 if end else 1.5)] * 3, p, np.eye(3), colour)

    def draw(self, frame: Frame, k: int, n: int) -> np.ndarray:
        """Pixels (H, W, 3) uint8 of frame ``k`` of ``n`` (k and n set the camera's orbit)."""
        task = self.pb.task
        self.renderer.update_scene(self.data, self.camera.at(k, n))
        for m, t in enumerate(task.module_types):
            tf = frame.transforms[m]
            self._cube(tf[:3, 3], tf[:3, :3], self.colours[t], 1.0, MODULE_HALF, task.types[t])
        for g, entry in enumerate(task.goal):
            if self.pb.satisfied[frame.state][g]:
                continue
            self._cube(np.array(entry.pos, float), np.eye(3), self.colours[entry.type], GHOST_ALPHA, 0.5,
                       entry.facing)
        if frame.arm is not None:
            self._arm(frame.arm)
        return self._overlay(self.renderer.render(), frame)

    # -- 2-D overlay --------------------------------------------------------------------------

    def _overlay(self, pixels: np.ndarray, frame: Frame) -> np.ndarray:
        img = Image.fromarray(pixels).convert("RGBA")
        layer = Image.new("RGBA", img.size, (0, 0, 0, 0))
        draw = ImageDraw.Draw(layer)
        bar = self.font.size + 10
        draw.rectangle([0, 0, self.width, bar], fill=(0, 0, 0, 170))
        draw.text((8, 5), frame.caption, font=self.font, fill=(255, 255, 255, 255))
        # legend: one swatch per type, the functional face in brackets
        y = bar + 6
        for t, colour in self.colours.items():
            rgb = tuple(int(255 * c) for c in colour)
            draw.rectangle([8, y, 8 + self.small.size, y + self.small.size], fill=(*rgb, 255))
            face = self.pb.task.types[t]
            label = t if face is None else f"{t} [{lattice.FACE_NAMES[face]}]"
            draw.text((14 + self.small.size, y - 1), label, font=self.small, fill=(230, 230, 230, 255))
            y += self.small.size + 4
        # progress of the plan: moves done out of all moves
        done = frame.state / max(self.pb.n_moves, 1)
        h = max(4, self.height // 80)
        draw.rectangle([0, self.height - h, self.width, self.height], fill=(60, 60, 70, 220))
        draw.rectangle([0, self.height - h, int(self.width * done), self.height], fill=(90, 200, 120, 255))
        return np.asarray(Image.alpha_composite(img, layer).convert("RGB"))


def check_gl() -> None:
    """Raise RuntimeError (one line, why) when this process's ``MUJOCO_GL`` back end cannot
    render here; probed in a child process (``reconfig.view.gl.probe``), so a GL abort cannot kill us."""
    reason = gl.probe(os.environ["MUJOCO_GL"])
    if reason is not None:
        raise RuntimeError(gl.explain({os.environ["MUJOCO_GL"]: reason}))


class Progress:
    """A one-line text progress bar on stderr (redrawn in place on a terminal)."""

    def __init__(self, total: int, label: str, stream=None, enabled: bool = True):
        self.total, self.label, self.enabled = total, label, enabled
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.shown = -1

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        pct = 100 * done // max(self.total, 1)
        if not self.tty and pct // 10 == self.shown // 10 and done != self.total:
            return
        if self.tty and pct == self.shown:
            return
        self.shown = pct
        fill = 30 * done // max(self.total, 1)
        line = f"{self.label} [{'#' * fill}{'.' * (30 - fill)}] {done}/{self.total} frames"
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if self.tty and done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def _writer(path: Path, fps: float):
    """A frame sink for ``path`` (by suffix): ``append(pixels)`` then ``close()``."""
    if path.suffix == ".mp4":
        import imageio.v2 as imageio

        return imageio.get_writer(path, format="FFMPEG", fps=fps, codec="libx264", quality=7,
                                  pixelformat="yuv420p", macro_block_size=16, ffmpeg_log_level="error")
    return _GifWriter(path, fps)


class _GifWriter:
    def __init__(self, path: Path, fps: float):
        self.path, self.duration, self.frames = path, int(round(1000 / fps)), []

    def append_data(self, pixels: np.ndarray) -> None:
        self.frames.append(Image.fromarray(pixels).quantize(colors=255, method=Image.Quantize.MEDIANCUT))

    def close(self) -> None:
        self.frames[0].save(self.path, format="GIF", save_all=True, append_images=self.frames[1:],
                            duration=self.duration, loop=0, optimize=False)


@contextlib.contextmanager
def _terminate_as_interrupt():
    """While rendering in the main thread, SIGTERM raises KeyboardInterrupt, so that the partial
    file is removed and ffmpeg is closed as on Ctrl-C."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def render(task: Task, plan: Plan, out, motion: Motion | None = None, *, width: int = 640, height: int = 480,
           fps: float = 20.0, frames_per_move: int = 16, max_frames: int = 900, frame: int | None = None,
           progress: bool = True) -> RenderResult:
    """Render the plan (executed by ``motion`` when given) to ``out`` (.mp4, .gif or .png).

    A PNG holds one frame: ``frame`` (default the middle one). The file is written atomically
    (a uniquely named partial file next to it, renamed at the end, removed on any failure).
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{out}: unknown output format {suffix!r} (use {', '.join(FORMATS)})")
    if width % 16 or height % 16:
        raise ValueError(f"width and height must be multiples of 16, got {width}x{height}")
    pb = Playback(task, plan, motion, frames_per_move=frames_per_move, max_frames=max_frames)
    n = len(pb)
    check_output(out)
    tmp = temporary_sibling(out, f".partial{suffix}")
    try:
        with _terminate_as_interrupt(), SceneRenderer(pb, width, height) as scene:
            if suffix == ".png":
                k = n // 2 if frame is None else frame
                if not 0 <= k < n:
                    raise ValueError(f"frame {k} out of range 0..{n - 1}")
                Image.fromarray(scene.draw(pb[k], k, n)).save(tmp, format="PNG")
                count = 1
            else:
                bar = Progress(n, f"render {out.name}", enabled=progress)
                sink = _writer(tmp, fps)
                try:
                    for k in range(n):
                        sink.append_data(scene.draw(pb[k], k, n))
                        bar.update(k + 1)
                finally:
                    sink.close()
                count = n
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return RenderResult(out, count, width, height)
