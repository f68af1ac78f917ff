"""A training run directory: one run at a time (a lock file), resuming only with the config the
run was started with, and ``--fresh`` that really starts over.

- ``RunLock``: ``<run>/.lock`` holds the pid and host of the run using the directory, locked with
  ``flock``; a second run refuses. The kernel drops the lock when its process dies (even by
  ``kill -9``), so a lock file left behind is stale and is taken over, saying so.
- ``check_resume``: before anything is built, a resumed run must have the same config as its
  ``config.json`` (``train.out`` aside); ``allow_changes`` admits ``config.RESUME_SAFE`` keys.
- ``begin``: after the env is built: ``--fresh`` removes the previous run's files (after saying
  which), a resume checks the env's shape against ``spec.json``; then ``config.json`` and
  ``spec.json`` are written. Nothing of the old run is touched before these checks pass.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import socket
from pathlib import Path
from typing import Any

from reconfig.core.io import FormatError
from train.checkpoint import load_config, load_spec, save_config, save_spec
from train.config import RESUME_SAFE, Config, ConfigError, changed_keys, unsafe_changes

LOCK_NAME = ".lock"
#: What a run writes into its directory (and ``--fresh`` removes): nothing else is touched.
RUN_ENTRIES = ("checkpoints", "tb", "metrics.jsonl", "config.json", "spec.json", "heldout.json", "sweep.json")


class RunLock:
    """Exclusive use of a run directory by this process (``with RunLock(dir) as lock: ...``)."""

    def __init__(self, run_dir: str | Path):
        self.path = Path(run_dir) / LOCK_NAME
        self.fd: int | None = None
        self.stale: str = ""  # "pid host" of a dead holder whose lock file was taken over

    def acquire(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _holder(fd)
                os.close(fd)
                raise FormatError(f"{self.path.parent}: in use by another training run "
                                  f"(pid {holder or '?'}, lock file {self.path})") from None
            try:  # a releasing holder unlinks the file before unlocking: lock the current file
                current = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                current = False
            if current:
                break
            os.close(fd)
        self.stale = _holder(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        self.path.unlink(missing_ok=True)
        os.close(self.fd)
        self.fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _holder(fd: int) -> str:
    return os.pread(fd, 200, 0).decode(errors="replace").strip()


def has_checkpoint(run_dir: str | Path) -> bool:
    """Whether the directory holds a finished orbax step (``checkpoints/<integer>/``)."""
    folder = Path(run_dir) / "checkpoints"
    return folder.is_dir() and any(p.name.isdigit() and p.is_dir() for p in folder.iterdir())


def _describe(keys: list[str], old: dict[str, Any], new: dict[str, Any], limit: int = 6) -> str:
    def value(doc, key):
        section, name = key.split(".")
        return doc.get(section, {}).get(name, "(unset)")

    shown = [f"{k} ({value(old, k)!r} -> {value(new, k)!r})" for k in keys[:limit]]
    return ", ".join(shown) + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def check_resume(run_dir: str | Path, config: Config, *, allow_changes: bool = False) -> list[str]:
    """ConfigError (one line naming the changed keys) if resuming ``run_dir`` with ``config``
    would change anything but ``RESUME_SAFE`` keys, or those without ``allow_changes``.
    Returns the changed keys; nothing to check (and ``[]``) where no checkpoint exists yet."""
    if not has_checkpoint(run_dir):
        return []
    old, new = load_config(run_dir).to_dict(), config.to_dict()
    changed = changed_keys(old, new)
    unsafe = unsafe_changes(changed)
    if unsafe:
        raise ConfigError(f"{run_dir}: cannot resume with a changed config: {_describe(unsafe, old, new)}; "
                          f"use another --out, or --fresh to start over")
    if changed and not allow_changes:
        safe = ", ".join(f"{s}.{n}" for s, n in RESUME_SAFE)
        raise ConfigError(f"{run_dir}: the config changed: {_describe(changed, old, new)}; "
                          f"pass --allow-changes to resume with it (allowed: {safe})")
    return changed


def clear(run_dir: str | Path, print_fn=print) -> list[str]:
    """Remove a previous run's entries (``RUN_ENTRIES``) from ``run_dir`` after saying which."""
    run_dir = Path(run_dir)
    present = [name for name in RUN_ENTRIES if (run_dir / name).exists() or (run_dir / name).is_symlink()]
    if present:
        print_fn(f"--fresh: removing the previous run's {', '.join(present)} from {run_dir}")
    for name in present:
        path = run_dir / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    return present


def spec_of(n_modules: int, n_rolls: int, type_names) -> dict[str, Any]:
    return {"n_modules": n_modules, "n_rolls": n_rolls, "type_names": list(type_names)}


def begin(run_dir: str | Path, config: Config, spec: dict[str, Any], *, resume: bool, print_fn=print) -> None:
    """Start (``resume=False``: clear the old run first) or continue the run: a resumed run's
    checkpoints must be of an env with ``spec``; then write ``config.json`` and ``spec.json``."""
    if not resume:
        clear(run_dir, print_fn)
    elif has_checkpoint(run_dir):
        old = load_spec(run_dir)
        if old != spec:
            diff = ", ".join(f"{k} {old.get(k)!r} -> {spec[k]!r}" for k in spec if old.get(k) != spec[k])
            raise ConfigError(f"{run_dir}: its checkpoints are of another env ({diff}); "
                              f"use another --out, or --fresh to start over")
    save_config(run_dir, config)
    save_spec(run_dir, spec["n_modules"], spec["n_rolls"], spec["type_names"])


__all__ = ["LOCK_NAME", "RUN_ENTRIES", "RunLock", "begin", "check_resume", "clear", "has_checkpoint", "spec_of"]
