"""The host loop of a training run (Brax style): data preparation, one program, chunks.

``run(config)`` prepares the env and the expert data once (``train.data``), builds the
algorithm's program (``train.algorithms.make_train``: a ``train.trainer.Trainer``), and runs its
two halves, ``init`` and ``chunk`` (``budget / chunks`` updates in one ``lax.scan``, no host
round trip), jitted and vmapped over the run's lanes (``train.sweep`` members x
``train.num_seeds`` seeds) and laid out over the devices (``train.sharding``). After each chunk
it prints progress, writes logs and saves an orbax checkpoint (``train.checkpoint``); a
restarted run resumes from the latest one with the same result (``train.rundir``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from reconfig.core.io import write_json_atomic
from train import data, hyper, rundir, sharding
from train.algorithms import make_train
from train.checkpoint import Checkpointer, interrupts_recorded
from train.config import Config, ConfigError
from train.distributed import is_main_process
from train.logging import RunLogger
from train.trainer import Trainer


def _lane(tree, lane: int):
    return jax.tree.map(lambda x: np.asarray(x[lane]), tree)


def member_metrics(info: dict, n_members: int) -> list[dict[str, float]]:
    """Per sweep member: each metric's mean over the member's seeds (lanes ``m * S .. m * S + S - 1``)."""
    out = [{} for _ in range(n_members)]
    for k, v in info.items():
        per = np.asarray(v, dtype=np.float64).reshape(n_members, -1)
        for m in range(n_members):
            row = per[m]
            out[m][k] = float(np.nanmean(row)) if np.isfinite(row).any() else float("nan")
    return out


def best_member(members: list[dict[str, float]]) -> int:
    """The member with the highest success rate, then the highest mean return (NaN counts lowest)."""
    def score(m):
        return tuple(v if np.isfinite(v) else -np.inf for v in (m.get("success_rate", np.nan), m.get("mean_return", np.nan)))

    return max(range(len(members)), key=lambda i: score(members[i]))


def _phases(print_fn) -> Callable[[str], None]:
    """``phase(text)`` prints ``[  12.3 s] text`` (seconds since the run started) as a phase starts."""
    t0 = time.perf_counter()
    return lambda text: print_fn(f"[{time.perf_counter() - t0:7.1f} s] {text}")


def _imitation_phase(config: Config) -> str:
    i = config.imitation
    if i.kind == "bc":
        return f"behaviour cloning, {i.steps:,} gradient steps"
    if i.kind == "gail":
        return f"GAIL, {i.steps:,} env steps"
    return "no imitation"


def run(config: Config, *, out: str | Path | None = None, print_fn=print, resume: bool = True,
        stop_after: int | None = None, allow_changes: bool = False) -> dict:
    """Train ``config`` with the host loop; returns the last chunk's metrics (mean over all lanes).

    The lanes are ``train.sweep`` members x ``train.num_seeds`` seeds, one vmapped program. The
    run lives on a mesh of ``train.devices`` devices in the ``train.shard`` layout
    (``train.sharding``; one device: no layout at all); only process 0 prints and logs. Logs hold
    every lane's and every member's metrics; the checkpoint's policy is the first seed of the best
    member of the last chunk, and ``sweep.json`` ranks the members.

    ``resume`` continues from the latest checkpoint of ``out`` if its config is the same
    (``allow_changes``: or differs in ``config.RESUME_SAFE`` keys only; ``train.rundir``);
    ``resume=False`` removes the previous run in ``out`` first. ``out`` is locked meanwhile.
    Each phase is printed as it starts; both programs are compiled before they run, so the
    chunks' steps per second exclude compilation.

    ``stop_after`` ends after that many chunks of this call (used to test resuming).
    """
    out = Path(out or config.train.out)
    main = is_main_process()
    print_fn = print_fn if main else (lambda *a, **k: None)
    phase = _phases(print_fn)
    lock = rundir.RunLock(out).acquire() if main else None
    try:
        if lock is not None and lock.stale:
            print_fn(f"{out}: took over the lock of a run that is gone ({lock.stale})")
        if main and resume:
            rundir.check_resume(out, config, allow_changes=allow_changes)
        e = config.env
        phase(f"loading tasks: {e.suite}" + (f" ({e.goals:,} random goal structures)" if e.goals else ""))
        entries = data.load_entries(config)
        env = data.make_env(config, entries)
        if data.needs_expert(config):
            phase(f"building expert data: {config.imitation.expert or 'reversed random walks'}")
        expert = data.make_expert(config, env, entries)
        trainer = make_train(config, env, expert)
        return _train(config, trainer, out, main, print_fn, phase, resume, stop_after)
    finally:
        if lock is not None:
            lock.release()


def _train(config: Config, trainer: Trainer, out: Path, main: bool, print_fn, phase, resume: bool,
           stop_after: int | None) -> dict:
    t = config.train
    members = hyper.members(config)
    n_lanes = len(members) * t.num_seeds
    seeds = jax.random.split(jax.random.PRNGKey(t.seed), t.num_seeds)
    lanes = (jnp.tile(seeds, (len(members), 1)), hyper.lanes(config))  # lane m * S + s: member m, seed s
    init = jax.vmap(lambda lane, env, expert: trainer.init(lane[0], env, expert, lane[1]), in_axes=(0, None, None))
    chunk = jax.vmap(trainer.chunk, in_axes=(0, None, None))
    args = (trainer.env, trainer.expert)
    mesh = sharding.data_mesh(t.devices)
    try:
        mode = sharding.choose_mode(t.shard, n_lanes, config.algo.num_envs, mesh.devices.size)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    program = sharding.shard_program(init, chunk, lanes, args, mesh, mode, config.algo.num_envs, donate=True)
    if main:
        spec = rundir.spec_of(trainer.env.n_modules, trainer.env.n_rolls, trainer.env.type_names)
        rundir.begin(out, config, spec, resume=resume, print_fn=print_fn)
    ckpt = Checkpointer(out)
    start = (ckpt.latest() or 0) if resume else 0
    sweep = f" x {len(members)} sweep members" if t.sweep else ""
    try:
        if start:
            runner = sharding.place(ckpt.restore(start, jax.eval_shape(init, lanes, *args)), program.shardings)
            print_fn(f"resumed {out} at chunk {start}/{t.chunks}")
        else:
            phase(f"compiling the initialisation ({_imitation_phase(config)})")
            init_program = program.init.lower(lanes, *args).compile()
            phase(f"initialising {t.num_seeds} seed(s){sweep} of {config.algo.name} ({_imitation_phase(config)})")
            runner = jax.block_until_ready(init_program(lanes, *args))
        phase(f"compiling a chunk ({trainer.steps_per_chunk:,} env steps per lane)")
        chunk_program = program.chunk.lower(runner, *args).compile()
        phase(f"training: {trainer.total_steps:,} env steps per lane in {t.chunks} chunks, from chunk {start}; "
              f"{n_lanes} lane(s), {mesh.devices.size} device(s), layout {mode}")
        labels = [hyper.label(m, config) for m in members]
        logger = RunLogger(out, trainer.total_steps * n_lanes, print_fn=print_fn, start_chunk=start) if main else None
        metrics: dict = {}
        try:
            with interrupts_recorded() as interrupted:
                for c in range(start, t.chunks):
                    if stop_after is not None and c - start >= stop_after:
                        break
                    t0 = time.perf_counter()
                    runner, info = chunk_program(runner, *args)
                    info = jax.tree.map(np.asarray, jax.block_until_ready(info))
                    seconds = time.perf_counter() - t0
                    metrics = {k: float(np.nanmean(v)) if np.isfinite(v).any() else float("nan") for k, v in info.items()}
                    per_member = member_metrics(info, len(members))
                    best = best_member(per_member)
                    if logger is not None:
                        logger.log((c + 1) * trainer.steps_per_chunk * n_lanes, trainer.steps_per_chunk * n_lanes, seconds,
                                   metrics, lanes={k: v.tolist() for k, v in info.items()},
                                   members=[{"member": labels[m], **per_member[m]} for m in range(len(members))] if t.sweep else None)
                    ckpt.save(c + 1, runner, {"params": _lane(trainer.policy_params(runner), best * t.num_seeds)})
                    if main and t.sweep:
                        write_json_atomic(out / "sweep.json", {
                            "chunk": c + 1, "env_steps_per_lane": (c + 1) * trainer.steps_per_chunk, "best": best,
                            "members": [{"member": labels[m], "hyper": members[m], **per_member[m]} for m in range(len(members))],
                        })
                    if interrupted():  # a Ctrl-C that Python swallowed on its way (a gc callback)
                        raise KeyboardInterrupt
        finally:
            if logger is not None:
                logger.close()
    except KeyboardInterrupt:
        done = ckpt.latest()  # a save that Ctrl-C arrived during has completed
        where = f"the last checkpoint, chunk {done}, is whole" if done else "no checkpoint was saved"
        raise KeyboardInterrupt(f"{where}; run the same command to resume") from None
    finally:
        ckpt.close()
    if main and t.sweep and metrics:
        _print_sweep(print_fn, labels, per_member, best)
    return metrics


def _print_sweep(print_fn, labels: list[str], per_member: list[dict], best: int) -> None:
    width = max(len(x) for x in labels)
    print_fn(f"{'member':<{width}}  {'success':>8}  {'return':>8}")
    for m, label in enumerate(labels):
        row = per_member[m]
        mark = "  <- best" if m == best else ""
        success, ret = row.get("success_rate", float("nan")), row.get("mean_return", float("nan"))
        success = f"{100 * success:7.1f}%" if np.isfinite(success) else "       -"
        ret = f"{ret:8.3f}" if np.isfinite(ret) else "       -"
        print_fn(f"{label:<{width}}  {success}  {ret}{mark}")
