"""What a ``jax.profiler`` trace says: the costliest kernels of a compiled program, each named by
the JAX op and the source line that made it, and their time by source line (or module scope).

    kernels = traces.traced(compiled, args, "/tmp/trace")   # a compiled (``.lower().compile()``) program
    for row in traces.by_source(kernels)[:10]: ...

On a GPU, call ``no_command_buffers()`` before JAX's backend starts (``tracing(sys.argv)`` in a
script, ahead of its imports): XLA's command buffers (CUDA graphs) otherwise show as one
``command_buffer_*`` span for hundreds of kernels.
"""

from __future__ import annotations

import collections
import gzip
import json
import os
import re
from pathlib import Path

import jax


def tracing(argv: list[str]) -> bool:
    """Whether a script's command line asks for ``--trace`` (read before its imports start JAX)."""
    return any(a == "--trace" or a.startswith("--trace=") for a in argv)


def no_command_buffers() -> None:
    """Turn XLA's GPU command buffers off for this process, so a trace shows each kernel. Only
    before JAX's backend starts (the first array made, also at an import), or it does nothing."""
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_gpu_enable_command_buffer=".strip()


def traced(compiled, args: tuple, trace_dir: str | Path) -> list[dict]:
    """Run ``compiled(*args)`` once more under ``jax.profiler`` (a perfetto trace in
    ``trace_dir``) and return its ``kernel_times`` with the program's ``hlo_sources``."""
    jax.block_until_ready(compiled(*args))
    with jax.profiler.trace(str(trace_dir), create_perfetto_trace=True):
        jax.block_until_ready(compiled(*args))
    return kernel_times(Path(trace_dir), hlo_sources(compiled.as_text()))


_INSTRUCTION = re.compile(r"^\s*(?:ROOT\s+)?%?(?P<name>[^\s=]+) = .*?metadata=\{(?P<meta>[^}]*)\}", re.M)
_FIELD = re.compile(r'(\w+)=(?:"([^"]*)"|(\d+))')
_TABLE_ROW = re.compile(r"^(\d+) (.*)$")


def _tables(hlo_text: str) -> dict[str, dict[int, str]]:
    """The module header's tables (``FileNames``, ``FunctionNames``, ``FileLocations``,
    ``StackFrames``): ``{table: {id: row}}``, rows as printed."""
    tables, current = {}, None
    for line in hlo_text.splitlines():
        if line in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
            current = tables.setdefault(line, {})
        elif current is not None and (row := _TABLE_ROW.match(line)):
            current[int(row.group(1))] = row.group(2).strip('"')
        elif current is not None and not line.strip():
            current = None
    return tables


def _user_line(frame: int, tables: dict[str, dict[int, str]]) -> str:
    """``file:line`` of the innermost frame of stack frame ``frame`` outside installed packages."""
    frames, locations = tables.get("StackFrames", {}), tables.get("FileLocations", {})
    seen = set()
    while frame in frames and frame not in seen:
        seen.add(frame)
        fields = {k: v or n for k, v, n in _FIELD.findall(frames[frame])}
        where = {k: v or n for k, v, n in _FIELD.findall(locations.get(int(fields["file_location_id"]), ""))}
        path = tables.get("FileNames", {}).get(int(where.get("file_name_id", -1)), "")
        if path and "site-packages" not in path:
            return f"{Path(path).name}:{where.get('line', '?')}"
        if fields.get("parent_frame_id") in (None, str(frame)):
            break
        frame = int(fields["parent_frame_id"])
    return ""


def hlo_sources(hlo_text: str) -> dict[str, dict]:
    """``{instruction: {"op", "source"}}`` of a compiled program's HLO text: the JAX op name
    (its scope path) and the ``file:line`` outside installed packages that traced it, from each
    instruction's metadata (a stack frame of the module's tables, or an inline source)."""
    tables, out = _tables(hlo_text), {}
    for m in _INSTRUCTION.finditer(hlo_text):
        meta = {k: v or n for k, v, n in _FIELD.findall(m.group("meta"))}
        if "stack_frame_id" in meta:
            source = _user_line(int(meta["stack_frame_id"]), tables)
        elif "source_file" in meta:
            source = f"{Path(meta['source_file']).name}:{meta.get('source_line', '?')}"
        else:
            source = ""
        out[m.group("name")] = {"op": meta.get("op_name", ""), "source": source}
    return out


def kernel_times(trace_dir: Path, sources: dict[str, dict] | None = None) -> list[dict]:
    """The ops of the newest perfetto trace under ``trace_dir`` by total time: a GPU's kernels
    (processes ``/device:*``), else the XLA ops of the CPU client's threads (``tf_XLA*``; a
    loop's op there includes the ops inside it). Each: name (its HLO instruction where the
    trace says), ms, count, share of the sum, and the JAX ``op`` and ``source`` line from
    ``sources`` (``hlo_sources``; empty where unknown)."""
    path = max(trace_dir.rglob("perfetto_trace.json.gz"), key=lambda q: q.stat().st_mtime)
    data = json.loads(gzip.open(path).read())
    events = data["traceEvents"] if isinstance(data, dict) else data
    process, thread = {}, {}
    for e in events:
        if e.get("ph") == "M" and e.get("name") == "process_name":
            process[e["pid"]] = e["args"]["name"]
        elif e.get("ph") == "M" and e.get("name") == "thread_name":
            thread[(e["pid"], e["tid"])] = e["args"]["name"]
    spans = [e for e in events if e.get("ph") == "X"]
    on_device = [e for e in spans if process.get(e["pid"], "").startswith("/device:")]
    chosen = on_device or [e for e in spans if thread.get((e["pid"], e.get("tid")), "").startswith("tf_XLA")
                           and not e["name"].startswith("ThunkExecutor")]
    if not chosen:
        raise RuntimeError(f"{path}: no device kernels or XLA ops in the trace (processes: {sorted(set(process.values()))})")
    total, count = collections.Counter(), collections.Counter()
    for e in chosen:
        name = e.get("args", {}).get("hlo_op") or e["name"]
        total[name] += e.get("dur", 0.0) / 1e3
        count[name] += 1
    whole = sum(total.values()) or 1.0
    known = sources or {}
    return [{"name": name, "ms": ms, "count": count[name], "share": ms / whole,
             **known.get(name, {"op": "", "source": ""})} for name, ms in total.most_common()]


_PLUMBING = re.compile(r"^(jit\(.*\)|while|body|cond|closed_call|eval_jaxpr|checkpoint|branch_\d+_fun)$")


def op_scope(op: str) -> str:
    """The module scope of a JAX op name, without its primitive and the jit/loop plumbing
    (``transpose(jvp(...))`` marks a backward pass): what ``by_source`` groups ops by where
    no source line is known."""
    return "/".join(part for part in op.split("/")[:-1] if not _PLUMBING.match(part))


def by_source(kernels: list[dict]) -> list[dict]:
    """The kernels' time summed by the source line that traced them, else by their op's scope
    (``op_scope``), else ``"(unknown)"``."""
    total, count = collections.Counter(), collections.Counter()
    for k in kernels:
        where = k["source"] or op_scope(k["op"]) or "(unknown)"
        total[where] += k["ms"]
        count[where] += k["count"]
    whole = sum(total.values()) or 1.0
    return [{"source": s, "ms": ms, "count": count[s], "share": ms / whole} for s, ms in total.most_common()]


def print_summary(kernels: list[dict], sources: list[dict], per: float, unit: str, top: int = 12) -> None:
    """The ``top`` costliest source lines (``by_source``), then kernels, their ms scaled by
    ``per`` (e.g. one over the traced updates) and labelled ``unit``."""
    for k in sources[:top]:
        print(f"    {k['ms'] * per:10.3f} {unit} {100 * k['share']:5.1f} % {k['count']:>7}x  {k['source'][-100:]}")
    for k in kernels[:top]:
        print(f"    {k['ms'] * per:10.3f} {unit} {100 * k['share']:5.1f} % {k['count']:>7}x  "
              f"{k['name'][:36]:36} {k['source']:24} {k['op'][-70:]}")
