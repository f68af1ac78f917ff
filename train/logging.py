"""Progress of a training run: one line per chunk on stdout, TensorBoard scalars, JSONL records.

Steps per second exclude compile time: the first chunk's wall time (which includes compilation)
is reported but left out of the rate and the ETA once a second chunk has run.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from tensorboardX import SummaryWriter


def _fmt_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class RunLogger:
    """Write ``metrics.jsonl`` and TensorBoard events under ``run_dir``; print progress lines."""

    def __init__(self, run_dir: str | Path, total_steps: int, *, print_fn=print, tensorboard: bool = True):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.total_steps = total_steps
        self.print = print_fn
        self.jsonl = open(self.run_dir / "metrics.jsonl", "a")
        self.tb = SummaryWriter(str(self.run_dir / "tb")) if tensorboard else None
        self.chunks: list[tuple[int, float]] = []

    def steps_per_second(self) -> float:
        """Env steps per second over all chunks but the first (which compiles), if there are others."""
        timed = self.chunks[1:] or self.chunks
        seconds = sum(s for _, s in timed)
        return sum(n for n, _ in timed) / seconds if seconds > 0 else float("nan")

    def log(self, env_steps: int, chunk_steps: int, seconds: float, metrics: dict[str, float], *,
            lanes: dict[str, list[float]] | None = None, members: list[dict] | None = None) -> dict:
        """Record one chunk of ``chunk_steps`` env steps (all lanes) that took ``seconds``.

        ``metrics`` are means over all lanes; ``lanes`` each metric per lane (seed), ``members``
        each sweep member's means (``{"member": label, metric: value}``); both go to the JSONL
        record and to TensorBoard (``lane{L}/metric``, ``member/{label}/metric``).
        """
        self.chunks.append((chunk_steps, seconds))
        rate = self.steps_per_second()
        eta = (self.total_steps - env_steps) / rate if rate > 0 else float("nan")
        record = {"env_steps": env_steps, "seconds": seconds, "steps_per_second": rate, "time": time.time(), **metrics}
        if lanes is not None:
            record["lanes"] = lanes
        if members is not None:
            record["members"] = members
        self.jsonl.write(json.dumps(record) + "\n")
        self.jsonl.flush()
        if self.tb is not None:
            for key, value in metrics.items():
                self.tb.add_scalar(key, value, env_steps)
            for key, values in (lanes or {}).items() if lanes and len(next(iter(lanes.values()))) > 1 else ():
                for lane, value in enumerate(values):
                    self.tb.add_scalar(f"lane{lane}/{key}", value, env_steps)
            for member in members or ():
                for key, value in member.items():
                    if key != "member":
                        self.tb.add_scalar(f"member/{member['member']}/{key}", value, env_steps)
            self.tb.add_scalar("steps_per_second", rate, env_steps)
            self.tb.flush()
        pct = 100.0 * env_steps / max(self.total_steps, 1)
        self.print(
            f"steps {env_steps:>10,d} ({pct:5.1f}%)  {rate:>11,.0f} steps/s  "
            f"return {metrics.get('mean_return', float('nan')):7.3f}  "
            f"success {100 * metrics.get('success_rate', float('nan')):5.1f}%  ETA {_fmt_duration(eta)}",
        )
        return record

    def close(self) -> None:
        self.jsonl.close()
        if self.tb is not None:
            self.tb.close()
