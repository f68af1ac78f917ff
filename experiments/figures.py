"""``make figures``: every figure of the project into one folder (default docs/figures/).

Runs each figure script ``experiments/figN.py`` of the other issues as
``python experiments/figN.py --out DIR/figN.png`` plus its arguments in ``SCRIPT_ARGS`` (a
script not listed there gets ``--out`` only), then makes this issue's own figures:
``reconfiguration.png``, a frame of the demo's video (16-module task, A* plan, executed by the arm),
and ``viewer.png``, the HTML viewer of that task in headless Chromium. ``--quick`` uses each
script's quick arguments and skips the scripts that have none (they train for long). A figure
that fails says why; the others are still made. Exit status 1 when any failed.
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
#: Per script: (arguments, quick arguments or None to skip it with --quick). ``{checkpoint}``
#: is the training run of ``--checkpoint``.
SCRIPT_ARGS: dict[str, tuple[list[str], list[str] | None]] = {
    "fig8": (["--scale", "cpu", "--seeds", "2"], None),
    "fig9": (["--checkpoint", "{checkpoint}"], ["--checkpoint", "{checkpoint}"]),
    "fig10": ([], []),
}


def figure_scripts() -> list[Path]:
    """The figure scripts of the other issues, in number order."""
    return sorted((p for p in HERE.glob("fig*.py") if p.stem[3:].isdigit()), key=lambda p: int(p.stem[3:]))


def script_command(script: Path, out: Path, quick: bool, checkpoint: str) -> list[str] | None:
    """The command line of one figure script, or None when ``quick`` skips it."""
    full, fast = SCRIPT_ARGS.get(script.stem, ([], []))
    extra = fast if quick else full
    if extra is None:
        return None
    extra = [a.format(checkpoint=checkpoint) for a in extra]
    return [sys.executable, str(script), "--out", str(out / f"{script.stem}.png"), *extra]


def run_script(cmd: list[str], timeout: float) -> str:
    """Run one figure command; its last output line, or RuntimeError with the reason."""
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
    from reconfig.arm import handling
    from reconfig.commands import planners
    from reconfig.core import generate
    from reconfig.core.task import Plan
    from reconfig.view.playback import Playback
    from reconfig.view.render import render
    from reconfig.view.viewer import write_viewer

    entry = generate.paper_task(0, 20)
    result = planners.plan(entry.task, "astar", time_budget=60)  # what the demo executes
    plan = result.plan or Plan(entry.task.name, "reference", tuple(entry.reference_plan))
    motion = handling.execute_plan(entry.task, plan.actions)
    pb = Playback(entry.task, plan, motion, max_frames=300)  # the demo video's frames
    carry = [k for k, f in enumerate(pb) if f.phase == "carry"]
    frame = carry[len(carry) // 3] if carry else len(pb) // 2
    render(entry.task, plan, out / "reconfiguration.png", motion, max_frames=300, frame=frame)
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(chromium).exists():
        raise RuntimeError("reconfiguration.png made; viewer.png needs Debian's chromium package")
    with tempfile.TemporaryDirectory() as tmp:
        page = write_viewer(entry.task, plan, Path(tmp) / "viewer.html", motion, max_frames=300)
        shot = Path(tmp) / "viewer.png"
        subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp}/profile", "--window-size=960,640",
                        "--virtual-time-budget=3000", f"--screenshot={shot}", f"{page.as_uri()}#frame={frame}"],
                       capture_output=True, timeout=120, check=True)
        shutil.move(shot, out / "viewer.png")
    return f"reconfiguration.png ({plan.planner} plan, frame {frame} of {len(pb)}), viewer.png"


def _missing_run(checkpoint: str) -> str:
    raise RuntimeError(f"needs a training run at {checkpoint}: `reconfig train --config experiments/demo.toml` "
                       "writes runs/demo, or pass --checkpoint DIR")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.figures", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/figures", help="output folder (default docs/figures)")
    parser.add_argument("--quick", action="store_true", help="quick arguments; skip the scripts that train for long")
    parser.add_argument("--checkpoint", default="runs/demo",
                        help="training run for fig9 (default runs/demo: `reconfig train --config experiments/demo.toml`)")
    parser.add_argument("--scripts-only", action="store_true",
                        help="only the fig*.py scripts, not reconfiguration.png and viewer.png")
    parser.add_argument("--timeout", type=float, default=3600, help="seconds per figure script (default 3600)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = []
    for script in figure_scripts():
        cmd = script_command(script, out, args.quick, args.checkpoint)
        if cmd is None:
            print(f"{script.stem:<28s} {'skipped':<7s} {0:6.1f}s  not with --quick (it trains for long)", flush=True)
        elif args.checkpoint in cmd and not Path(args.checkpoint).is_dir():
            jobs.append((script.stem, lambda: _missing_run(args.checkpoint)))
        else:
            jobs.append((script.stem, lambda cmd=cmd: run_script(cmd, args.timeout)))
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
    return 1 if failed or not jobs else 0


if __name__ == "__main__":
    sys.exit(main())
