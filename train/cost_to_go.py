"""A learned cost-to-go: a critic network (the policy's attention encoder of ``train.networks``
with a few move-count features, ``CostCritic``) trained to predict a state's optimal number of remaining moves from exact A* labels (``train.cost_data``).

The network predicts the gap above the misplaced count (unsatisfied goal entries, which every
plan needs at least): ``estimate = misplaced + max(0, network)``, and 0 for a solved state. Most states of a scramble have
no gap, so the network learns only the detours. The loss is an expectile loss on the gap:
``expectile`` 0.5 is the squared error; below 0.5 over-estimates cost more than under-estimates,
which trades accuracy for admissibility (estimate <= true remaining moves).

A run folder holds ``cost.json`` (format ``reconfig-cost/1``: the config, the env spec of the type
vocabulary, data and training figures) and ``checkpoints/<step>/cost/`` (orbax, the parameters).
``python -m train.cost_to_go --out DIR [--n-modules N] [--steps S] ...`` trains one (on the CPU:
A* labelling, then a jitted optax loop); ``load_cost_model(DIR)`` reads it back.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp

from envs import state as st
from envs.observation import observe
from reconfig.core.io import FormatError, write_json_atomic
from reconfig.core.task import Task
from train.checkpoint import restore_numpy, unreadable
from train.config import NetworkConfig
from train.cost_data import VOCABULARIES, LabelledStates, label_states, training_tasks
from train.networks import AttentionCritic, EnvSpec

COST_FORMAT = "reconfig-cost/1"
_NETWORK = NetworkConfig(kind="attention", width=32, layers=2, heads=2, hidden=(64,))


@dataclasses.dataclass(frozen=True)
class CostConfig:
    """What a cost-to-go run trains on and how (defaults: the N = 8 run of BENCHMARKS)."""

    n_modules: int = 8
    vocabulary: str = "catalogue"  # type vocabulary (train.cost_data.VOCABULARIES): its order fixes type ids
    scrambles: int = 600  # scrambled tasks labelled, depths in [min_depth, max_depth]
    independent: int = 150  # independent start/goal pairs labelled
    paper: int = 0  # paper-style 16-function tasks (N = 16 only)
    min_depth: int = 2
    max_depth: int = 16
    neighbours: int = 1  # off-plan one-move neighbours labelled per plan state
    seed: int = 200_000  # task seeds (held-out suites use seeds below 100 000)
    node_budget: int = 20_000  # A* expansions per label; tasks beyond it are left out
    network: NetworkConfig = _NETWORK
    steps: int = 3000
    batch_size: int = 128
    lr: float = 1e-3
    expectile: float = 0.5
    validation: float = 0.1  # fraction of the tasks held out for the validation figures
    train_seed: int = 0

    def __post_init__(self):
        if self.vocabulary not in VOCABULARIES:
            raise FormatError(f"vocabulary: {self.vocabulary!r} (choose from {', '.join(VOCABULARIES)})")
        if not 0 < self.expectile < 1:
            raise FormatError(f"expectile: must be in (0, 1), got {self.expectile}")
        if not 0 <= self.validation < 1:
            raise FormatError(f"validation: must be in [0, 1), got {self.validation}")
        for name in ("n_modules", "steps", "batch_size", "node_budget"):
            if getattr(self, name) < 1:
                raise FormatError(f"{name}: must be >= 1, got {getattr(self, name)}")
        if self.lr <= 0:
            raise FormatError(f"lr: must be > 0, got {self.lr}")
        if self.network.kind != "attention":
            raise FormatError(f"network.kind: the cost-to-go takes the attention encoder, not {self.network.kind!r}")

    @property
    def type_names(self) -> tuple[str, ...]:
        return tuple(VOCABULARIES[self.vocabulary])

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["network"] = {k: list(v) if isinstance(v, tuple) else v for k, v in out["network"].items()}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "config") -> CostConfig:
        """The config of a ``to_dict`` mapping; FormatError naming an unknown or mistyped key."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        values = {}
        for key, value in data.items():
            if key not in fields:
                raise FormatError(f"{where}: unknown key {key!r}")
            default = getattr(cls, key) if key != "network" else _NETWORK
            if key == "network":
                if not isinstance(value, dict):
                    raise FormatError(f"{where}: network: expected a table")
                net = {f.name for f in dataclasses.fields(NetworkConfig)}
                unknown = sorted(set(value) - net)
                if unknown:
                    raise FormatError(f"{where}: network: unknown keys {unknown}")
                value = NetworkConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})
            elif isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            elif type(value) is not type(default):
                raise FormatError(f"{where}: {key}: expected {type(default).__name__}, got {value!r}")
            values[key] = value
        return cls(**values)


def reach_features(obs, geometry) -> jax.Array:
    """(4,) counts (scaled by 1/4) that bear on detours: misplaced modules (module 0 aside), those
    with no legal move onto a goal entry they would satisfy, those with no legal move at all, and
    modules blocking a goal cell of an entry they do not satisfy."""
    n = obs.positions.shape[0]
    mask = obs.action_mask.reshape(geometry["goal"].shape)
    misplaced = (geometry["satisfied"][:, 0, 0, 0] == 0) & (jnp.arange(n) > 0)
    direct = jnp.any(mask & (geometry["goal"] > 0), axis=(1, 2, 3))
    movable = jnp.any(mask, axis=(1, 2, 3))
    blocking = geometry["blocking"][:, 0, 0, 0] > 0
    counts = [misplaced, misplaced & ~direct, misplaced & ~movable, blocking]
    return jnp.stack([jnp.sum(c) for c in counts]).astype(jnp.float32) / 4.0


class CostCritic(AttentionCritic):
    """The attention critic (``train.networks.AttentionCritic``) with ``reach_features`` beside
    its pooled token: one scalar, the predicted gap."""

    def features(self, obs, geometry, pooled):
        return jnp.concatenate([pooled, reach_features(obs, geometry)])


@dataclasses.dataclass(frozen=True)
class CostNet:
    """The network of one (config, N, vocabulary): hashable, so jitted functions take it static."""

    network: NetworkConfig
    spec: EnvSpec

    def observe(self, tasks: st.TaskArrays, positions: jax.Array, rotations: jax.Array):
        """Observations of a batch of (task, configuration) rows."""
        one = functools.partial(observe, n_types=self.spec.n_types, n_rolls=self.spec.n_rolls)
        return jax.vmap(one)(tasks, positions, rotations)

    def _module(self) -> CostCritic:
        cfg = self.network
        return CostCritic(self.spec, cfg.width, cfg.layers, cfg.heads, cfg.hidden)

    def init(self, key: jax.Array, obs_one) -> dict:
        return self._module().init(key, obs_one)

    def gap(self, params, obs) -> jax.Array:
        """(B,) the network's raw output: the predicted gap above the misplaced count."""
        return jax.vmap(self._module().apply, in_axes=(None, 0))(params, obs)

    def estimate(self, params, obs) -> jax.Array:
        """(B,) estimated remaining moves: misplaced entries + max(0, predicted gap), 0 when solved."""
        misplaced = jnp.sum(~obs.satisfied, axis=-1).astype(jnp.float32)
        return jnp.where(misplaced > 0, misplaced + jnp.maximum(self.gap(params, obs), 0.0), 0.0)


@functools.partial(jax.jit, static_argnums=0)
def _estimate_rows(net: CostNet, params, tasks, positions, rotations):
    return net.estimate(params, net.observe(tasks, positions, rotations))


@functools.partial(jax.jit, static_argnums=0)
def _estimate_configs(net: CostNet, params, task, positions, rotations):
    tasks = jax.tree.map(lambda x: jnp.broadcast_to(x, (positions.shape[0],) + x.shape), task)
    return net.estimate(params, net.observe(tasks, positions, rotations))


@dataclasses.dataclass(frozen=True, eq=False)
class CostModel:
    """A trained cost-to-go: its run folder, config, type vocabulary, roll axis and parameters."""

    run_dir: str
    config: CostConfig
    type_names: tuple[str, ...]
    n_rolls: int
    params: Any

    def net(self, n_modules: int) -> CostNet:
        """The network for N modules (the attention encoder takes any N)."""
        return CostNet(self.config.network, EnvSpec(n_modules, self.n_rolls, len(self.type_names)))

    def task_arrays(self, task: Task) -> st.TaskArrays:
        """``task`` in the model's vocabulary; FormatError if it has types or rolls the model never saw."""
        unknown = sorted(set(task.types) - set(self.type_names))
        if unknown:
            raise FormatError(f"{task.name}: types {unknown} are not in the cost model's vocabulary "
                              f"({', '.join(self.type_names)}; {self.run_dir})")
        if task.n_rolls != self.n_rolls:
            raise FormatError(f"{task.name}: roll_actions={task.roll_actions}, but the cost model {self.run_dir} "
                              f"was trained {'with' if self.n_rolls == 4 else 'without'} roll actions")
        return st.task_arrays(task, self.type_names)

    def estimate_configs(self, task: Task | st.TaskArrays, positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """Estimated remaining moves of B configurations (B, N, 3), (B, N) of one task."""
        arrays = self.task_arrays(task) if isinstance(task, Task) else task
        net = self.net(positions.shape[1])
        out = _estimate_configs(net, self.params, arrays, jnp.asarray(positions, jnp.int32),
                                jnp.asarray(rotations, jnp.int32))
        return np.asarray(out, dtype=np.float64)

    def estimate_states(self, data: LabelledStates, chunk: int = 1024) -> np.ndarray:
        """Estimated remaining moves of every labelled state (in chunks of ``chunk`` rows)."""
        bank = st.stack([self.task_arrays(t) for t in data.tasks])
        net = self.net(data.positions.shape[1])
        out = []
        for lo in range(0, len(data), chunk):
            rows = slice(lo, lo + chunk)
            index = data.task_index[rows]
            tasks = jax.tree.map(lambda x, index=index: x[index], bank)
            out.append(np.asarray(_estimate_rows(net, self.params, tasks, jnp.asarray(data.positions[rows], jnp.int32),
                                                 jnp.asarray(data.rotations[rows], jnp.int32))))
        return np.concatenate(out).astype(np.float64)


def admissibility(estimate, truth, lower=None) -> dict[str, float]:
    """How an estimate of remaining moves compares with the true ones: ``admissible`` (fraction
    with estimate <= truth), ``admissible_rounded`` (rounded estimate <= truth), ``exact_rounded``,
    mean absolute error, mean over-estimate among those over, mean estimate and truth; with
    ``lower`` (a proven lower bound such as the assignment bound) also the figures of
    ``max(lower, rounded estimate)``, the learned A* heuristic (``train.cost_heuristic``): the
    fraction where it is strictly tighter than ``lower`` yet still admissible (``tighter``), where
    it is admissible, its mean absolute error, and the lower bound's own."""
    estimate, truth = np.asarray(estimate, np.float64), np.asarray(truth, np.float64)
    if estimate.shape != truth.shape or estimate.ndim != 1 or estimate.size == 0:
        raise ValueError(f"estimate and truth must be equal-length non-empty vectors, got {estimate.shape}, "
                         f"{truth.shape}")
    over = estimate - truth
    out = {
        "states": int(estimate.size),
        "admissible": float(np.mean(over <= 1e-6)),
        "admissible_rounded": float(np.mean(np.round(estimate) <= truth)),
        "exact_rounded": float(np.mean(np.round(estimate) == truth)),
        "mae": float(np.mean(np.abs(over))),
        "mean_overestimate": float(np.mean(over[over > 1e-6])) if np.any(over > 1e-6) else 0.0,
        "mean_estimate": float(np.mean(estimate)),
        "mean_truth": float(np.mean(truth)),
    }
    if lower is not None:
        lower = np.asarray(lower, np.float64)
        combined = np.maximum(lower, np.round(estimate))
        out["tighter"] = float(np.mean((combined > lower + 1e-6) & (combined <= truth + 1e-6)))
        out["combined_admissible"] = float(np.mean(combined <= truth + 1e-6))
        out["combined_mae"] = float(np.mean(np.abs(combined - truth)))
        out["lower_mae"] = float(np.mean(np.abs(lower - truth)))
    return out


def _split(data: LabelledStates, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices of the training and validation states, split by task."""
    n_tasks = len(data.tasks)
    held = np.random.default_rng(seed).permutation(n_tasks)[:int(round(fraction * n_tasks))]
    val = np.isin(data.task_index, held)
    return np.flatnonzero(~val), np.flatnonzero(val)


def fit(config: CostConfig, data: LabelledStates, rows: np.ndarray, print_fn=print, log_every: int = 250):
    """Parameters trained on the ``rows`` of ``data`` (Adam, jitted steps of ``log_every`` in one
    ``lax.scan``) and the loss curve ``[(step, mean loss)]``."""
    names = config.type_names
    bank = st.bank_arrays(data.tasks, names)
    n_rolls = data.tasks[0].n_rolls
    net = CostNet(config.network, EnvSpec(data.positions.shape[1], n_rolls, len(names)))
    index = jnp.asarray(data.task_index[rows], jnp.int32)
    positions = jnp.asarray(data.positions[rows], jnp.int32)
    rotations = jnp.asarray(data.rotations[rows], jnp.int32)
    cost = jnp.asarray(data.cost[rows], jnp.float32)
    key = jax.random.PRNGKey(config.train_seed)
    key, init_key = jax.random.split(key)
    first = jax.tree.map(lambda x: x[0], net.observe(jax.tree.map(lambda x: x[index[:1]], bank), positions[:1],
                                                     rotations[:1]))
    params = net.init(init_key, first)
    tx = optax.adam(config.lr)
    tau = config.expectile

    def loss(params, batch):
        obs = net.observe(jax.tree.map(lambda x: x[index[batch]], bank), positions[batch], rotations[batch])
        gap = cost[batch] - jnp.sum(~obs.satisfied, axis=-1)
        err = net.gap(params, obs) - gap
        weight = jnp.where(err > 0, 1.0 - tau, tau)
        return 2.0 * jnp.mean(weight * err**2)

    @functools.partial(jax.jit, static_argnums=3)
    def chunk(params, opt_state, key, length):
        def step(carry, k):
            params, opt_state = carry
            batch = jax.random.randint(k, (config.batch_size,), 0, index.shape[0])
            value, grads = jax.value_and_grad(loss)(params, batch)
            updates, opt_state = tx.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), value

        (params, opt_state), values = jax.lax.scan(step, (params, opt_state), jax.random.split(key, length))
        return params, opt_state, jnp.mean(values)

    opt_state = tx.init(params)
    curve = []
    done = 0
    while done < config.steps:
        key, k = jax.random.split(key)
        length = min(log_every, config.steps - done)
        params, opt_state, value = chunk(params, opt_state, k, length)
        done += length
        curve.append((done, float(value)))
        print_fn(f"step {done}: loss {float(value):.4f}")
    return params, curve


def _manager(run_dir: Path) -> ocp.CheckpointManager:
    return ocp.CheckpointManager(run_dir.absolute() / "checkpoints",
                                 options=ocp.CheckpointManagerOptions(max_to_keep=1, create=True),
                                 item_handlers={"cost": ocp.StandardCheckpointHandler()})


def save_cost_model(run_dir: str | Path, config: CostConfig, n_rolls: int, params, step: int,
                    report: dict | None = None) -> None:
    """Write the run folder: orbax parameters at ``step``, then ``cost.json`` (written last, atomically)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    manager = _manager(run_dir)
    try:
        manager.save(step, args=ocp.args.Composite(cost=ocp.args.StandardSave(params)), force=True)
        manager.wait_until_finished()
    finally:
        manager.close()
    spec = {"n_modules": config.n_modules, "n_rolls": n_rolls, "type_names": list(config.type_names)}
    write_json_atomic(run_dir / "cost.json", {"format": COST_FORMAT, "config": config.to_dict(), "spec": spec,
                                              **(report or {})})


@functools.lru_cache(maxsize=8)
def load_cost_model(run_dir: str | Path) -> CostModel:
    """The cost model of a run folder; FormatError naming the folder or file that is wrong."""
    run = Path(run_dir)
    if not run.is_dir():
        raise FormatError(f"{run_dir}: no such cost-to-go run directory")
    meta_path = run / "cost.json"
    if not meta_path.is_file():
        raise FormatError(f"{run_dir}: not a cost-to-go run (no cost.json)")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise FormatError(f"{meta_path}: not valid JSON ({err})") from None
    if not isinstance(meta, dict) or meta.get("format") != COST_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else None
        raise FormatError(f"{meta_path}: format: expected {COST_FORMAT!r}, got {got!r}")
    for key in ("config", "spec"):
        if not isinstance(meta.get(key), dict):
            raise FormatError(f"{meta_path}: {key}: missing")
    config = CostConfig.from_dict(meta["config"], str(meta_path))
    spec = meta["spec"]
    if list(spec.get("type_names", ())) != list(config.type_names) or spec.get("n_rolls") not in (1, 4):
        raise FormatError(f"{meta_path}: spec: type_names and n_rolls do not match the config")
    if not (run / "checkpoints").is_dir():
        raise FormatError(f"{run_dir}: no checkpoints/ folder")
    manager = _manager(run)
    try:
        step = manager.latest_step()
        if step is None:
            raise FormatError(f"{run_dir}: no checkpoint saved")
        where = run / "checkpoints" / str(step)
        try:
            params = restore_numpy(manager, step, "cost")
        except (ValueError, KeyError, OSError) as err:
            raise unreadable(where, err) from None
    finally:
        manager.close()
    return CostModel(str(run_dir), config, config.type_names, int(spec["n_rolls"]), jax.tree.map(jnp.asarray, params))


def train_cost(config: CostConfig, out: str | Path, print_fn=print) -> dict:
    """Label fresh tasks with A*, train, measure the validation split and write the run folder.
    Returns the report written into ``cost.json``."""
    start = time.perf_counter()
    entries = training_tasks(config.n_modules, scrambles=config.scrambles, independent=config.independent,
                             paper=config.paper, min_depth=config.min_depth, max_depth=config.max_depth,
                             seed=config.seed)
    data = label_states(entries, neighbours=config.neighbours, seed=config.seed, node_budget=config.node_budget)
    label_s = time.perf_counter() - start
    print_fn(f"labelled {len(data)} states of {len(data.tasks)} tasks ({int(data.on_plan.sum())} on plans) "
             f"in {label_s:.1f} s")
    train_rows, val_rows = _split(data, config.validation, config.train_seed)
    fit_start = time.perf_counter()
    params, curve = fit(config, data, train_rows, print_fn)
    fit_s = time.perf_counter() - fit_start
    report = {"states": len(data), "tasks": len(data.tasks), "train_states": int(train_rows.size),
              "label_s": round(label_s, 1), "fit_s": round(fit_s, 1), "loss": curve}
    n_rolls = data.tasks[0].n_rolls
    if val_rows.size:
        model = CostModel(str(out), config, config.type_names, n_rolls, params)
        estimate = model.estimate_states(data)[val_rows]
        report["validation"] = admissibility(estimate, data.cost[val_rows], data.lower[val_rows])
        v = report["validation"]
        print_fn(f"validation ({v['states']} states): admissible {v['admissible']:.1%}, MAE {v['mae']:.3f} "
                 f"(assignment bound {v['lower_mae']:.3f})")
    save_cost_model(out, config, n_rolls, params, config.steps, report)
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.cost_to_go", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="run folder to write")
    for field in dataclasses.fields(CostConfig):
        if field.name == "network":
            continue
        parser.add_argument(f"--{field.name.replace('_', '-')}", type=type(getattr(CostConfig, field.name)),
                            default=None)
    for name in ("width", "layers", "heads"):
        parser.add_argument(f"--{name}", type=int, default=None, help=f"network {name}")
    args = parser.parse_args(argv)
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(CostConfig) if f.name != "network"}
    net = {k: getattr(args, k) for k in ("width", "layers", "heads") if getattr(args, k) is not None}
    try:
        config = CostConfig(**{k: v for k, v in given.items() if v is not None},
                            network=dataclasses.replace(_NETWORK, **net))
        train_cost(config, args.out)
    except (FormatError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
