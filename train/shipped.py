"""Where the released policy checkpoints live: one folder ``n<N>`` per module count under
``experiments/checkpoints/`` (its README.md); pure paths, importable without JAX."""

from __future__ import annotations

from pathlib import Path

#: Released policy checkpoints, one folder ``n<N>`` per module count (experiments/checkpoints/README.md).
SHIPPED_POLICIES = Path(__file__).resolve().parents[1] / "experiments" / "checkpoints"


def shipped_policy(n_modules: int) -> Path | None:
    """The shipped policy checkpoint for ``n_modules`` modules, or None."""
    folder = SHIPPED_POLICIES / f"n{n_modules}"
    return folder if (folder / "config.json").is_file() else None
