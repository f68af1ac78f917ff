"""Orbax checkpoints of a training run, so that a killed run resumes exactly.

A run directory holds ``config.json`` (the validated config), ``spec.json`` (N, the roll axis
and the type vocabulary of the training env, which fixes the meaning of type ids) and ``checkpoints/<chunk>/`` with two
items: ``state``, the whole vmapped runner state (parameters, optimiser and env states, keys,
counters), restored against its abstract tree; and ``policy``, the actor parameters of seed 0 and
the env shape, readable without any template (``load_policy``), for planning and evaluation.

A checkpoint that cannot be read (a CRC error, a truncated file, a missing item, a directory that
holds no run, a state of another shape) is a ``FormatError`` of one line naming the directory.
A save is not interrupted half-way by Ctrl-C: the interrupt is raised once the step is whole.
"""

from __future__ import annotations

import io
import json
import re
import signal
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from envs import factored
from envs.state import EnvState, GoalStatus
from reconfig.core.io import FormatError, write_json_atomic
from train.config import Config, from_dict
from train.runner import Runner, from_legacy, legacy_tree


def _manager(run_dir: str | Path, max_to_keep: int = 2) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
    handlers = {name: ocp.StandardCheckpointHandler() for name in ("state", "policy")}
    return ocp.CheckpointManager(Path(run_dir).absolute() / "checkpoints", options=options, item_handlers=handlers)


def save_config(run_dir: str | Path, config: Config) -> None:
    write_json_atomic(Path(run_dir) / "config.json", config.to_dict())


def _read_json(run_dir: str | Path, name: str) -> Any:
    path = Path(run_dir) / name
    if not path.is_file():
        raise FormatError(f"{run_dir}: not a training run directory (no {name})")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise FormatError(f"{path}: not valid JSON ({err})") from None


def load_config(run_dir: str | Path) -> Config:
    """The config a run was trained with; FormatError if the directory holds no run."""
    data = _read_json(run_dir, "config.json")
    try:
        return from_dict(data if isinstance(data, dict) else {"config": data})
    except FormatError as err:
        raise FormatError(f"{Path(run_dir) / 'config.json'}: {err}") from None


def save_spec(run_dir: str | Path, n_modules: int, n_rolls: int, type_names) -> None:
    write_json_atomic(Path(run_dir) / "spec.json",
                      {"n_modules": n_modules, "n_rolls": n_rolls, "type_names": list(type_names)})


def load_spec(run_dir: str | Path) -> dict[str, Any]:
    spec = _read_json(run_dir, "spec.json")
    if not isinstance(spec, dict) or not {"n_modules", "n_rolls", "type_names"} <= set(spec):
        raise FormatError(f"{Path(run_dir) / 'spec.json'}: expected n_modules, n_rolls and type_names")
    return spec


#: What orbax and tensorstore raise for a checkpoint they cannot read: DATA_LOSS (CRC) and
#: OUT_OF_RANGE (truncated) ValueErrors, KeyError for a missing item, bad metadata JSON, OSError.
_UNREADABLE = (ValueError, KeyError, OSError)


def unreadable(where: str | Path, err: BaseException) -> FormatError:
    """One line for an orbax/tensorstore error: its status and its innermost reason."""
    text = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
    text = text.split(" [tensorstore_spec")[0].strip() or type(err).__name__
    status = re.match(r"([A-Z_]{4,}): ", text)
    reason = text.rsplit(": Error ", 1)[-1] if ": Error " in text else text.splitlines()[0]
    if status and not reason.startswith(status.group(1)):
        reason = f"{status.group(1)}: error {reason}"
    if len(reason) > 240:
        reason = reason[:237] + "..."
    return FormatError(f"{where}: unreadable checkpoint ({reason})")


@contextmanager
def _restoring(where: str | Path):
    """Turn an orbax/tensorstore read error into ``unreadable``; keep the tracebacks that the
    other reads in flight print on their way out (through ``sys.stderr`` or as unraisable
    "Event loop is closed" errors) off the terminal."""
    captured, real, hook = io.StringIO(), sys.stderr, sys.unraisablehook
    sys.stderr = captured
    sys.unraisablehook = lambda info: None if "Event loop is closed" in str(info.exc_value) else hook(info)
    try:
        yield
    except _UNREADABLE as err:
        time.sleep(0.05)  # let the failing reads' callbacks finish printing into ``captured``
        raise unreadable(where, err) from None
    else:
        real.write(captured.getvalue())
    finally:
        sys.stderr, sys.unraisablehook = real, hook


@contextmanager
def interrupts_recorded():
    """``with interrupts_recorded() as interrupted:``: Ctrl-C raises KeyboardInterrupt as usual and
    is also recorded, so that one raised where Python swallows it (jax's garbage-collection
    callback prints "Exception ignored" and goes on) still stops a loop that checks
    ``interrupted()``."""
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    hits = []

    def handler(signum, frame):
        hits.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield lambda: bool(hits)
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def _deferred_interrupt():
    """Hold back SIGINT (Ctrl-C) until the block ends, then raise KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda *_: caught.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


class Checkpointer:
    """Save after each chunk and restore the latest one; orbax writes each step atomically."""

    def __init__(self, run_dir: str | Path, max_to_keep: int = 2):
        self.run_dir = Path(run_dir)
        self.manager = _manager(run_dir, max_to_keep)

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def save(self, chunk: int, state: Any, policy: dict[str, Any]) -> None:
        """Save and wait until the step is on disk; a Ctrl-C meanwhile is raised afterwards."""
        with _deferred_interrupt():
            self.manager.save(
                chunk,
                args=ocp.args.Composite(state=ocp.args.StandardSave(state), policy=ocp.args.StandardSave(policy)),
            )
            self.manager.wait_until_finished()

    def restore(self, chunk: int, template: Any) -> Any:
        """The runner state saved at ``chunk``, with the structure and dtypes of ``template``; a
        checkpoint of the untyped runner (its extra state in a dict ``extra``) is read in that
        layout (``train.runner.legacy_tree``), and one saved before env states carried
        ``DERIVED_ENV_FIELDS`` gets them derived (``_derive_env_fields``)."""
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, template)
        with _restoring(self.run_dir / "checkpoints" / str(chunk)):
            saved = self._saved_tree(chunk)
            legacy = isinstance(abstract, Runner) and "extra" in saved
            target = legacy_tree(abstract) if legacy else abstract
            derived = _missing_env_fields(abstract, saved)
            if derived:
                target = _without_env_fields(target, derived)
            out = self.manager.restore(chunk, args=ocp.args.Composite(state=ocp.args.StandardRestore(target)))
        state = from_legacy(abstract, out.state) if legacy else out.state
        state = _derive_env_fields(state, derived)
        mismatch = _first_mismatch(abstract, state)
        if mismatch:
            raise FormatError(f"{self.run_dir / 'checkpoints' / str(chunk)}: not a checkpoint of this config ({mismatch})")
        return state

    def _saved_tree(self, chunk: int) -> dict:
        """The top level of the saved ``state`` item's tree (names of its fields)."""
        tree = getattr(self.manager.item_metadata(chunk).state, "tree", None)
        return tree if isinstance(tree, dict) else {}

    def close(self) -> None:
        self.manager.close()


#: ``EnvState`` fields that later code added and derives from the rest of a saved runner.
DERIVED_ENV_FIELDS = ("moves", "neighbourhood", "goals")


def _missing_env_fields(abstract: Any, saved: dict) -> tuple[str, ...]:
    """The ``DERIVED_ENV_FIELDS`` that ``abstract``'s env state has and the saved tree lacks."""
    env, stored = getattr(abstract, "env_state", None), saved.get("env_state")
    if not isinstance(env, EnvState) or not isinstance(stored, dict):
        return ()
    return tuple(f for f in DERIVED_ENV_FIELDS if getattr(env, f) is not None and stored.get(f) is None)


def _without_env_fields(tree: Any, fields: tuple[str, ...]) -> Any:
    """A runner (or its untyped layout) whose env state has ``fields`` set to ``None``."""
    env = tree["env_state"] if isinstance(tree, dict) else tree.env_state
    env = env.replace(**dict.fromkeys(fields))
    return {**tree, "env_state": env} if isinstance(tree, dict) else tree.replace(env_state=env)


def _derive_env_fields(runner: Any, fields: tuple[str, ...]) -> Any:
    """``runner`` with the env state's ``fields`` derived: ``moves`` from the observations
    (``FactoredObservation.moves``), ``neighbourhood`` looked up from the positions, ``goals``
    from the task and the configuration."""
    if not fields:
        return runner
    env = runner.env_state
    lead = env.rotations.shape[:-1]
    found = {}
    if "moves" in fields:
        found["moves"] = runner.obs.moves
    if "neighbourhood" in fields:
        found["neighbourhood"] = _unflat(jax.jit(jax.vmap(factored.Neighbourhood.of))(_flat(env.positions, len(lead))), lead)
    if "goals" in fields:
        flat = _flat((env.task, env.positions, env.rotations), len(lead))
        found["goals"] = _unflat(jax.jit(jax.vmap(GoalStatus.of))(*flat), lead)
    return runner.replace(env_state=env.replace(**found))


def _flat(tree: Any, batch_axes: int) -> Any:
    """``tree`` with its first ``batch_axes`` axes merged into one."""
    return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[batch_axes:]), tree)


def _unflat(tree: Any, lead: tuple[int, ...]) -> Any:
    """``tree`` with its first axis split into ``lead``."""
    return jax.tree.map(lambda x: x.reshape(lead + x.shape[1:]), tree)


def restore_numpy(manager: ocp.CheckpointManager, step: int, item: str) -> Any:
    """Item ``item`` of ``step`` as NumPy arrays, whatever devices it was saved from: restoring the
    saved sharding instead fails across machines (a CPU-saved checkpoint on a GPU host is a
    "topology mismatch" in orbax 0.12.4). ``manager`` needs a handler for ``item``."""
    saved = getattr(manager.item_metadata(step), item)
    target = jax.tree.map(lambda leaf: np.zeros(leaf.shape, leaf.dtype), getattr(saved, "tree", saved))
    return getattr(manager.restore(step, args=ocp.args.Composite(**{item: ocp.args.StandardRestore(target)})), item)


def load_policy(run_dir: str | Path) -> tuple[Config, dict[str, Any]]:
    """Config and the latest saved policy item (``params`` of seed 0) as NumPy arrays."""
    config = load_config(run_dir)
    if not (Path(run_dir) / "checkpoints").is_dir():
        raise FormatError(f"{run_dir}: no checkpoint saved yet (no checkpoints/ folder)")
    manager = _manager(run_dir)
    try:
        step = manager.latest_step()
        if step is None:
            raise FormatError(f"{run_dir}: no checkpoint saved yet")
        with _restoring(Path(run_dir) / "checkpoints" / str(step)):
            policy = restore_numpy(manager, step, "policy")
    finally:
        manager.close()
    if not isinstance(policy, dict) or "params" not in policy:
        raise FormatError(f"{Path(run_dir) / 'checkpoints' / str(step)}: the policy item holds no params")
    return config, jax.tree.map(np.asarray, policy)


def _first_mismatch(expected: Any, got: Any) -> str:
    """'' if ``got`` has the tree structure, shapes and dtypes of ``expected``, else the first difference."""
    if jax.tree.structure(expected) != jax.tree.structure(got):
        return "a different tree of arrays"
    for path, a, b in zip(jax.tree_util.tree_flatten_with_path(expected)[0], jax.tree.leaves(expected),
                          jax.tree.leaves(got)):
        if tuple(a.shape) != tuple(np.shape(b)):
            return f"{jax.tree_util.keystr(path[0])}: shape {tuple(np.shape(b))}, expected {tuple(a.shape)}"
    return ""
