"""A self-contained, offline HTML page of a reconfiguration that a person can orbit and scrub.

The page inlines three.js (vendored from the npm registry into ``viewer_assets/`` by
``viewer_assets/build-three.sh``), the viewer script, and the frames of ``playback.Playback``
as JSON: nothing is fetched at view time.
"""

from __future__ import annotations

import html
import json
import re
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from reconfig.arm.motion import Motion
from reconfig.core.io import write_bytes_atomic
from reconfig.core.task import Plan, Task
from reconfig.view.playback import Playback, type_colours

ASSETS = "viewer_assets"


def _asset(name: str) -> str:
    return resources.files("reconfig.view").joinpath(ASSETS, name).read_text(encoding="utf-8")


def _hex(rgb) -> str:
    return "#" + "".join(f"{int(round(255 * c)):02x}" for c in rgb)


def scene_data(playback: Playback, fps: float = 20.0) -> dict:
    """The JSON the page plays: types, modules, goal, per-state satisfied goals, frames."""
    task = playback.task
    names = list(task.types)
    colours = type_colours(task)
    frames, moves, seen = [], [], set()
    for k, f in enumerate(playback):
        quats = Rotation.from_matrix(f.transforms[:, :3, :3]).as_quat()
        frames.append({
            "s": f.state,
            "m": f.move,
            "c": f.caption,
            "p": np.round(f.transforms[:, :3, 3], 4).reshape(-1).tolist(),
            "q": np.round(quats, 5).reshape(-1).tolist(),
            "a": None if f.arm is None else np.round(f.arm, 4).reshape(-1).tolist(),
        })
        if f.move >= 0 and f.move not in seen:
            seen.add(f.move)
            moves.append(k)
    return {
        "task": task.name,
        "planner": playback.plan.planner,
        "fps": fps,
        "types": [{"name": t, "colour": _hex(colours[t]), "face": task.types[t]} for t in names],
        "modules": [names.index(t) for t in task.module_types],
        "goal": [{"type": names.index(e.type), "pos": list(e.pos), "facing": e.facing} for e in task.goal],
        "satisfied": [[int(x) for x in sat] for sat in playback.satisfied],
        "extent": [x.tolist() for x in playback.extent()],
        "arm_points": 0 if not frames or frames[0]["a"] is None else len(frames[0]["a"]) // 3,
        "moves": moves,
        "frames": frames,
    }


def html_page(data: dict) -> str:
    """The whole page as one string (data, three.js and viewer script inlined)."""
    # no "<", ">" or "&" inside the script element: "</script" or "<!--<script" in a name
    # cannot end it early or keep it open (HTML "script data" states); JSON reads them back
    payload = json.dumps(data, separators=(",", ":"))
    payload = payload.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    title = html.escape(f"{data['task']} ({data['planner']})")
    values = {"TITLE": title, "THREE": _asset("three.bundle.min.js"), "APP": _asset("viewer.js"), "DATA": payload}
    # one pass over the template: inserted text is never searched for placeholders
    return re.sub(r"__(TITLE|THREE|APP|DATA)__", lambda m: values[m.group(1)], _asset("viewer.html"))


def write_viewer(task: Task, plan: Plan, out, motion: Motion | None = None, *, fps: float = 20.0,
                 frames_per_move: int = 16, max_frames: int = 900) -> Path:
    """Write the viewer page for a plan (executed by ``motion`` when given) to ``out`` atomically."""
    pb = Playback(task, plan, motion, frames_per_move=frames_per_move, max_frames=max_frames)
    page = html_page(scene_data(pb, fps))
    out = Path(out)
    write_bytes_atomic(out, page.encode("utf-8"))
    return out
