"""``make figures``: every figure of the project into one folder (default docs/figures/).

Runs each figure script ``experiments/fig*.py`` of the other issues as
``python experiments/figN.py --out DIR/figN.png`` (adding ``--quick`` with ``--quick`` when the
script offers it), then makes this issue's own figures: ``reconfiguration.png``, a frame of the
video of the 16-module demo task executed by the arm, and ``viewer.png``, the HTML viewer of
that task in headless Chromium. A figure that fails says why; the others are still made.
Exit status 1 when any failed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync")


def figure_scripts() -> list[Path]:
    """The figure scripts of the other issues, in name order."""
    return sorted(p for p in HERE.glob("fig*.py") if p.stem[3:].isdigit())


def _offers_quick(script: Path) -> bool:
    text = script.read_text()
    return '"--quick"' in text or "'--quick'" in text


def run_script(script: Path, out: Path, quick: bool, timeout: float) -> str:
    """Run one figure script; its last output line, or RuntimeError with the reason."""
    cmd = [sys.executable, str(script), "--out", str(out / f"{script.stem}.png")]
    if quick and _offers_quick(script):
        cmd.append("--quick")
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=HERE.parent)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"stopped after {timeout:.0f} s") from None
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    if proc.returncode != 0:
        raise RuntimeError(f"exit {proc.returncode}: {lines[-1] if lines else 'no output'}")
    return lines[-1] if lines else "done"


def demo_figures(out: Path) -> str:
    """``reconfiguration.png`` (a video frame with the arm carrying) and ``viewer.png``."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from reconfig import generate, handling
    from reconfig.playback import Playback
    from reconfig.render import render
    from reconfig.task import Plan
    from reconfig.viewer import write_viewer

    entry = generate.paper_task(0, 20)
    plan = Plan(entry.task.name, "reference", tuple(entry.reference_plan))
    motion = handling.execute_plan(entry.task, plan.actions)
    pb = Playback(entry.task, plan, motion, max_frames=400)
    carry = [k for k, f in enumerate(pb) if f.phase == "carry"]
    frame = carry[len(carry) // 3] if carry else len(pb) // 2
    render(entry.task, plan, out / "reconfiguration.png", motion, max_frames=400, frame=frame)
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(chromium).exists():
        raise RuntimeError("reconfiguration.png made; viewer.png needs Debian's chromium package")
    with tempfile.TemporaryDirectory() as tmp:
        page = write_viewer(entry.task, plan, Path(tmp) / "viewer.html", motion, max_frames=400)
        shot = Path(tmp) / "viewer.png"
        subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp}/profile", "--window-size=960,640",
                        "--virtual-time-budget=3000", f"--screenshot={shot}", f"{page.as_uri()}#frame={frame}"],
                       capture_output=True, timeout=120, check=True)
        shutil.move(shot, out / "viewer.png")
    return f"reconfiguration.png (frame {frame} of {len(pb)}), viewer.png"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.figures", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/figures", help="output folder (default docs/figures)")
    parser.add_argument("--quick", action="store_true", help="pass --quick to the scripts that offer it")
    parser.add_argument("--scripts-only", action="store_true",
                        help="only the fig*.py scripts, not reconfiguration.png and viewer.png")
    parser.add_argument("--timeout", type=float, default=600, help="seconds per figure script (default 600)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(s.stem, lambda s=s: run_script(s, out, args.quick, args.timeout)) for s in figure_scripts()]
    if not args.scripts_only:
        jobs.append(("reconfiguration and viewer", lambda: demo_figures(out)))
    failed = 0
    for name, job in jobs:
        start = time.perf_counter()
        try:
            detail, ok = job(), True
        except Exception as err:  # one figure failing must not stop the others
            detail, ok = f"{type(err).__name__}: {err}".splitlines()[0], False
            failed += 1
        print(f"{name:<28s} {'ok' if ok else 'FAILED':<7s} {time.perf_counter() - start:6.1f}s  {detail}", flush=True)
    print(f"{len(jobs) - failed} of {len(jobs)} figure jobs made into {out}/")
    if not jobs:
        print("no figure scripts found")
        return 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
