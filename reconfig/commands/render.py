"""``reconfig render TASK PLAN --out FILE.mp4|.gif|.png`` and ``reconfig view TASK PLAN --out FILE.html``."""

from __future__ import annotations

import os
import subprocess
import sys

from reconfig.commands.errors import InputError
from reconfig.core.task import load_plan, load_task


def _common(parser) -> None:
    parser.add_argument("task", help="task file (reconfig-task/1)")
    parser.add_argument("plan", help="plan file (reconfig-plan/1)")
    parser.add_argument("--motion", help="arm motion (reconfig-motion/1 NPZ from `reconfig handle`); "
                                         "without it the moves are animated without the arm")
    parser.add_argument("--frames-per-move", type=int, default=16,
                        help="frames per move without a motion (default 16)")
    parser.add_argument("--max-frames", type=int, default=900,
                        help="with a motion, at most about this many frames (default 900)")
    parser.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")


def register(sub) -> None:
    render = sub.add_parser("render", help="render a plan (and its arm motion) to MP4, GIF or PNG")
    _common(render)
    render.add_argument("--out", "-o", required=True, help="FILE.mp4, FILE.gif or FILE.png (one frame)")
    render.add_argument("--size", default="640x480", help="WIDTHxHEIGHT, multiples of 16 (default 640x480)")
    render.add_argument("--frame", type=int, default=None, help="frame of a PNG (default the middle one)")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    render.set_defaults(run=run_render)

    view = sub.add_parser("view", help="write a self-contained HTML page to orbit and scrub through a plan")
    _common(view)
    view.add_argument("--out", "-o", required=True, help="FILE.html")
    view.set_defaults(run=run_view)


def _inputs(args):
    from reconfig.arm.motion import load_motion
    if args.frames_per_move < 1 or args.max_frames < 1 or args.fps <= 0:
        raise InputError("--frames-per-move, --max-frames and --fps must be positive")
    task, plan = load_task(args.task), load_plan(args.plan)
    motion = load_motion(args.motion) if args.motion else None
    return task, plan, motion


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size: expected WIDTHxHEIGHT, got {text!r}") from None
    if w < 16 or h < 16 or w % 16 or h % 16:
        raise InputError(f"--size: width and height must be multiples of 16, got {text}")
    return w, h


def _gl_fallback(args) -> int | None:
    """None when this process's ``MUJOCO_GL`` back end renders here (probed in a child process,
    ``reconfig.view.gl``); otherwise this command rerun in a child with the first back end that does
    (EGL, then OSMesa), or InputError saying what is missing when none does."""
    from reconfig.view import gl

    current = os.environ["MUJOCO_GL"]
    if os.environ.get(gl.PROBED_ENV) == current:
        return None
    backend, failures = gl.choose(current)
    if backend == current:
        return None
    if backend is None:
        raise InputError(gl.explain(failures))
    print(f"reconfig render: MUJOCO_GL={current} cannot render ({failures[current]}); "
          f"retrying with MUJOCO_GL={backend}", file=sys.stderr)
    argv = [sys.executable, "-m", "reconfig", "render", args.task, args.plan, "--out", args.out,
            "--size", args.size, "--frames-per-move", str(args.frames_per_move),
            "--max-frames", str(args.max_frames), "--fps", str(args.fps)]
    argv += ["--motion", args.motion] if args.motion else []
    argv += ["--frame", str(args.frame)] if args.frame is not None else []
    argv += ["--quiet"] if args.quiet else []
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend, gl.PROBED_ENV: backend}
    return subprocess.call(argv, env=env)


def run_render(args) -> int:
    width, height = _size(args.size)
    task, plan, motion = _inputs(args)
    if not args.out.lower().endswith((".mp4", ".gif", ".png")):
        raise InputError(f"--out: {args.out}: use .mp4, .gif or .png (for HTML: `reconfig view`)")
    fallback = _gl_fallback(args)
    if fallback is not None:
        return fallback
    from reconfig.view.render import render

    try:
        result = render(task, plan, args.out, motion, width=width, height=height, fps=args.fps,
                        frames_per_move=args.frames_per_move, max_frames=args.max_frames,
                        frame=args.frame, progress=not args.quiet)
    except ValueError as err:
        raise InputError(str(err)) from None
    print(f"wrote {result.path}: {result.frames} frames, {result.width}x{result.height}")
    return 0


def run_view(args) -> int:
    from reconfig.view.viewer import write_viewer

    if not args.out.lower().endswith((".html", ".htm")):
        raise InputError(f"--out: {args.out}: the viewer is an .html file")
    task, plan, motion = _inputs(args)
    try:
        out = write_viewer(task, plan, args.out, motion, fps=args.fps,
                           frames_per_move=args.frames_per_move, max_frames=args.max_frames)
    except ValueError as err:
        raise InputError(str(err)) from None
    print(f"wrote {out}: open it in a browser (works offline)")
    return 0
