"""Progress of a training run: one line per chunk on stdout, TensorBoard scalars, JSONL records.

The host loop compiles its chunk program before the first chunk, so every chunk's wall time is
compute alone and steps per second (and the ETA) exclude compilation. A chunk in which no episode
finished has no return or success rate: the line shows ``-``, ``metrics.jsonl`` holds ``null``
and TensorBoard gets no point (no NaN is ever written). A resumed run keeps the records of the
chunks it resumes from and drops any later ones (``start_chunk``), in the JSONL file and, through
tensorboardX's ``purge_step``, in TensorBoard.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from tensorboardX import SummaryWriter

from reconfig.core.io import write_bytes_atomic


def _fmt_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def _finite(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def _clean(value):
    """``value`` (a number, or lists and dicts of them) with NaN and infinities as ``None`` (JSON null)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


def _fmt(value, spec: str, width: int, scale: float = 1.0, unit: str = "") -> str:
    return format(value * scale, spec) + unit if _finite(value) else "-".rjust(width) + " " * len(unit)


def _keep_records(path: Path, chunks: int) -> list[dict]:
    """The records of the first ``chunks`` chunks of a ``metrics.jsonl``, rewriting the file
    without later ones (left by a run that stopped between its log line and its checkpoint)."""
    if not path.is_file():
        return []
    kept, lines = [], []
    for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines()):
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            break  # a line cut short by a kill: nothing after it is trusted
        chunk = record.get("chunk", n + 1) if isinstance(record, dict) else None
        if not isinstance(chunk, int) or chunk > chunks:
            break
        kept.append(record)
        lines.append(line + "\n")
    write_bytes_atomic(path, "".join(lines).encode())
    return kept


class RunLogger:
    """Write ``metrics.jsonl`` and TensorBoard events under ``run_dir``; print progress lines.

    ``start_chunk``: the chunks already done (a resumed run); records of later chunks are dropped.
    """

    def __init__(self, run_dir: str | Path, total_steps: int, *, print_fn=print, tensorboard: bool = True,
                 start_chunk: int = 0):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.total_steps = total_steps
        self.print = print_fn
        kept = _keep_records(self.run_dir / "metrics.jsonl", start_chunk)
        self.chunk = len(kept)
        self.jsonl = open(self.run_dir / "metrics.jsonl", "a")
        purge = (kept[-1]["env_steps"] + 1 if kept else 0) if (self.run_dir / "tb").is_dir() else None
        self.tb = SummaryWriter(str(self.run_dir / "tb"), purge_step=purge) if tensorboard else None
        self.chunks: list[tuple[int, float]] = []

    def steps_per_second(self) -> float:
        """Env steps per second over the chunks of this call (compilation is not in them)."""
        seconds = sum(s for _, s in self.chunks)
        return sum(n for n, _ in self.chunks) / seconds if seconds > 0 else float("nan")

    def log(self, env_steps: int, chunk_steps: int, seconds: float, metrics: dict[str, float], *,
            lanes: dict[str, list[float]] | None = None, members: list[dict] | None = None) -> dict:
        """Record one chunk of ``chunk_steps`` env steps (all lanes) that took ``seconds``.

        ``metrics`` are means over all lanes; ``lanes`` each metric per lane (seed), ``members``
        each sweep member's means (``{"member": label, metric: value}``); both go to the JSONL
        record and to TensorBoard (``lane{L}/metric``, ``member/{label}/metric``).
        """
        self.chunks.append((chunk_steps, seconds))
        self.chunk += 1
        rate = self.steps_per_second()
        eta = (self.total_steps - env_steps) / rate if rate > 0 else float("nan")
        record = {"chunk": self.chunk, "env_steps": env_steps, "seconds": seconds, "steps_per_second": rate,
                  "time": time.time(), **metrics}
        if lanes is not None:
            record["lanes"] = lanes
        if members is not None:
            record["members"] = members
        self.jsonl.write(json.dumps(_clean(record)) + "\n")
        self.jsonl.flush()
        if self.tb is not None:
            scalars = dict(metrics)
            if lanes and len(next(iter(lanes.values()))) > 1:
                scalars.update({f"lane{lane}/{key}": value for key, values in lanes.items()
                                for lane, value in enumerate(values)})
            for member in members or ():
                scalars.update({f"member/{member['member']}/{key}": value for key, value in member.items()
                                if key != "member"})
            scalars["steps_per_second"] = rate
            for key, value in scalars.items():
                if _finite(value):
                    self.tb.add_scalar(key, value, env_steps)
            self.tb.flush()
        pct = 100.0 * env_steps / max(self.total_steps, 1)
        ret, success = metrics.get("mean_return"), metrics.get("success_rate")
        none = "  (no episode finished)" if not _finite(ret) else ""
        self.print(
            f"steps {env_steps:>10,d} ({pct:5.1f}%)  {rate:>11,.0f} steps/s  "
            f"return {_fmt(ret, '7.3f', 7)}  success {_fmt(success, '5.1f', 5, 100, '%')}  "
            f"ETA {_fmt_duration(eta)}{none}",
        )
        return record

    def close(self) -> None:
        self.jsonl.close()
        if self.tb is not None:
            self.tb.close()
