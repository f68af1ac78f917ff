"""Rendering speed on the 16-module demo task: frames per second of the MuJoCo offscreen
renderer (with and without the arm, PNG-free), of a whole MP4 and GIF, and the size and build time
of the HTML viewer. Prints a table and writes JSON (default out/bench/render.json)."""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from reconfig.arm import handling
from reconfig.core import generate  # noqa: E402
from reconfig.core.io import write_json_atomic  # noqa: E402
from reconfig.core.task import Plan  # noqa: E402
from reconfig.view.playback import Playback  # noqa: E402
from reconfig.view.render import SceneRenderer, render  # noqa: E402
from reconfig.view.viewer import write_viewer  # noqa: E402


def _draw_rate(pb: Playback, frames: int, width: int, height: int) -> float:
    step = max(1, len(pb) // frames)
    picks = list(range(0, len(pb), step))[:frames]
    with SceneRenderer(pb, width, height) as scene:
        scene.draw(pb[picks[0]], 0, len(pb))  # warm-up: GL context and shaders
        start = time.perf_counter()
        for k in picks:
            scene.draw(pb[k], k, len(pb))
        return len(picks) / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench/render.json")
    parser.add_argument("--frames", type=int, default=60, help="frames per measurement (default 60)")
    args = parser.parse_args(argv)

    entry = generate.paper_task(0, 20)
    task, plan = entry.task, Plan(entry.task.name, "reference", tuple(entry.reference_plan))
    start = time.perf_counter()
    motion = handling.execute_plan(task, plan.actions)
    handle_s = time.perf_counter() - start
    rows = []
    for label, mot in (("plan only", None), ("arm motion", motion)):
        pb = Playback(task, plan, mot, frames_per_move=8, max_frames=args.frames)
        rows.append({"what": f"draw 640x480, {label}", "value": _draw_rate(pb, args.frames, 640, 480),
                     "unit": "frames/s"})
    with tempfile.TemporaryDirectory() as tmp:
        for suffix in (".mp4", ".gif"):
            start = time.perf_counter()
            res = render(task, plan, Path(tmp) / f"v{suffix}", motion, max_frames=args.frames, progress=False)
            seconds = time.perf_counter() - start
            rows.append({"what": f"whole {suffix[1:].upper()} with arm, {res.frames} frames", "value": res.frames / seconds,
                         "unit": "frames/s"})
        start = time.perf_counter()
        page = write_viewer(task, plan, Path(tmp) / "v.html", motion, max_frames=600)
        rows.append({"what": "viewer page, 600 motion frames: build", "value": time.perf_counter() - start, "unit": "s"})
        rows.append({"what": "viewer page, 600 motion frames: size", "value": page.stat().st_size / 1e6, "unit": "MB"})
    rows.append({"what": "reconfig handle of the 20-move plan (input)", "value": handle_s, "unit": "s"})

    print(f"{'measurement':<48s} {'value':>9s}  unit")
    for r in rows:
        print(f"{r['what']:<48s} {r['value']:9.2f}  {r['unit']}")
    result = {"machine": f"{platform.machine()}, {os.cpu_count()} CPUs", "mujoco_gl": os.environ["MUJOCO_GL"],
              "task": task.name, "rows": rows}
    write_json_atomic(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
