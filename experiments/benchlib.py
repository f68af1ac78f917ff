"""Shared by the benchmark scripts: what a benchmark record says about where it ran."""

from __future__ import annotations

import os
import platform
import subprocess
import sys


def git_commit() -> str:
    """Short hash of the checked-out commit, or "unknown" outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_record(path, **fields) -> None:
    """Write a benchmark record: where it ran (machine, device, commit, command) plus ``fields``,
    as JSON, atomically; print where."""
    import jax

    from reconfig.core.io import write_json_atomic

    record = {"machine": f"{platform.node()} {os.cpu_count()} cores, jax {jax.__version__} {jax.default_backend()}",
              "device": str(jax.devices()[0]), "commit": git_commit(), "command": " ".join(sys.argv), **fields}
    write_json_atomic(path, record)
    print(f"\nwrote {path}")
