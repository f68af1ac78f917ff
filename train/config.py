"""Experiment configs: TOML files (``tomllib``) validated against typed dataclasses.

A config has five tables, ``[env]``, ``[network]``, ``[algo]``, ``[imitation]`` and ``[train]``;
every key is optional (the dataclass default applies). Unknown tables or keys and values of the
wrong type are ``ConfigError`` naming the key (``algo.gamma: expected a float, got "high"``), and
so are NaN, infinite, negative or out-of-range numbers (learning rates must be > 0).
``--set key=value`` overrides use dotted keys and TOML value syntax (``algo.lr_actor=3e-4``).

Input paths (``env.suite``, ``env.heldout``, ``imitation.expert``) written in a TOML file are
relative to that file's folder; ``--set`` overrides and defaults are relative to the working
directory, as is ``train.out`` (an output, like ``--out``). ``load`` checks that they exist.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
import typing
from pathlib import Path
from typing import Any

from reconfig.core.io import FormatError
from train import hyper

ALGORITHMS = ("a2c", "ppo", "sac", "bc", "gail")
NETWORKS = ("paper", "attention")
IMITATION = ("none", "bc", "gail")


class ConfigError(FormatError):
    """A config file or override that is not valid; the message names the key."""


#: ``train.sweep``: (key, values) pairs; in TOML and JSON a table ``{"algo.lr_actor" = [..]}``.
Sweep = tuple[tuple[str, tuple[float, ...]], ...]


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Which tasks to train on and how long an episode may last."""

    suite: str = "experiments/suites/train-n8.json"
    max_steps: int = 32
    goals: int = 0  # > 0: train on fresh reversed random walks from this many random goal structures
    goal_seed: int = 1_000_000  # seeds of those goals (held-out suites use seeds below 100k)
    min_depth: int = 2  # walk length range of the generated tasks
    max_depth: int = 8
    bank_size: int = 1024  # generated tasks per chunk (the bank is refreshed every chunk)
    heldout: str = ""  # suite evaluated at the end of training ("" = none)
    distance_weight: float = 1.0  # reward terms of envs.EnvParams (train.data.env_params: by field name)
    progress_weight: float = 0.0
    success_bonus: float = 1.0
    step_cost: float = 0.01
    illegal_penalty: float = 1.0  # charged for an illegal action (a no-op)
    arm_mask: bool = False  # AND the arm-feasibility mask (reconfig.arm.feasibility) into the action mask
    actions: str = "dense"  # how the env evaluates the rules: "dense" (N <= 32) or "factored" (any N; envs.factored)


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """``paper``: configuration matrices through convolutions and dense layers to the flat action
    array. ``attention``: module and goal tokens, self-attention, a pairwise (i, j, k[, r]) head."""

    kind: str = "attention"
    channels: tuple[int, ...] = (16, 32)  # paper: conv channels
    hidden: tuple[int, ...] = (256, 256)  # paper: dense layers; critic MLP of both
    width: int = 64  # attention: token width
    layers: int = 2  # attention: transformer blocks
    heads: int = 4  # attention: heads per block
    shared: bool = False  # actor and critic share the torso
    head: str = "pairwise"  # attention: "pairwise" (an MLP per action) or "factored" (module logits, then target logits)


@dataclasses.dataclass(frozen=True)
class AlgoConfig:
    """The RL (or imitation) algorithm and its hyperparameters; Table I names in comments."""

    name: str = "ppo"
    num_envs: int = 32  # "threads"
    num_steps: int = 24  # "footsteps": rollout length per update
    gamma: float = 0.99  # discount factor
    gae_lambda: float = 0.95  # PPO only; A2C uses n-step returns (lambda = 1)
    lr_actor: float = 1e-4
    lr_critic: float = 2e-4
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    clip_eps: float = 0.2  # PPO
    update_epochs: int = 4  # PPO
    num_minibatches: int = 4  # PPO
    microbatch_size: int = 0  # A2C, PPO, GAIL's discriminator: accumulate each gradient over microbatches this big (0: none; memory)
    batch_size: int = 64  # SAC minibatch
    buffer_size: int = 480_000  # SAC replay buffer (transitions per seed)
    tau: float = 1e-3  # SAC soft update of the target critics
    learning_starts: int = 1_000  # SAC: env steps before the first update
    updates_per_rollout: int = 1  # SAC gradient steps per collected rollout
    target_entropy_scale: float = 0.3  # SAC: target entropy = scale * log(number of legal actions)
    init_alpha: float = 0.1  # SAC
    policy: str = "ppo"  # GAIL: policy update rule, "ppo" or "a2c"
    disc_lr: float = 3e-4  # GAIL discriminator
    disc_steps: int = 1  # GAIL discriminator updates per rollout


@dataclasses.dataclass(frozen=True)
class ImitationConfig:
    """Initialise the RL policy from a behaviour cloning or GAIL run (``IL+A3C`` etc.)."""

    kind: str = "none"
    steps: int = 2_000  # BC: gradient steps; GAIL: env steps
    lr: float = 1e-3  # BC learning rate
    batch_size: int = 256  # BC minibatch of expert (state, action) pairs
    expert: str = ""  # expert file (reconfig-experts/1, e.g. A* plans); "" = reversed random walks


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Budget, seeds and outputs of the host loop."""

    total_steps: int = 400_000  # env steps per seed
    seed: int = 0
    num_seeds: int = 1  # vmapped seeds in one compiled program
    chunks: int = 20  # host-loop chunks (progress line, logs, checkpoint after each)
    out: str = "runs/default"  # checkpoints, TensorBoard and JSONL logs
    devices: int = 0  # devices of the mesh (0: all that JAX sees; docs/scaling.md)
    shard: str = "auto"  # layout over the devices: auto, seeds, envs or none (train.sharding)
    unroll: int = 1  # env steps (and GAE steps) per trip of the compiled rollout loop; same results
    sweep: Sweep = ()  # hyper-parameter sweep, one program: {"algo.lr_actor" = [1e-4, 3e-4]} (train.hyper)


@dataclasses.dataclass(frozen=True)
class Config:
    env: EnvConfig = EnvConfig()
    network: NetworkConfig = NetworkConfig()
    algo: AlgoConfig = AlgoConfig()
    imitation: ImitationConfig = ImitationConfig()
    train: TrainConfig = TrainConfig()

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists), as written next to checkpoints."""
        def plain(key, value):
            if key == "sweep":
                return {k: list(v) for k, v in value}
            return list(value) if isinstance(value, tuple) else value

        return {
            f.name: {k: plain(k, v) for k, v in dataclasses.asdict(getattr(self, f.name)).items()}
            for f in dataclasses.fields(self)
        }


_CHOICES = {
    ("algo", "name"): ALGORITHMS,
    ("algo", "policy"): ("ppo", "a2c"),
    ("network", "kind"): NETWORKS,
    ("network", "head"): ("pairwise", "factored"),
    ("env", "actions"): ("dense", "factored"),
    ("imitation", "kind"): IMITATION,
    ("train", "shard"): ("auto", "seeds", "envs", "none"),
}
_POSITIVE = {
    ("env", "max_steps"), ("env", "min_depth"), ("env", "max_depth"), ("env", "bank_size"), ("algo", "num_envs"), ("algo", "num_steps"), ("algo", "update_epochs"),
    ("algo", "num_minibatches"), ("algo", "batch_size"), ("algo", "buffer_size"), ("algo", "updates_per_rollout"),
    ("algo", "disc_steps"), ("network", "width"), ("network", "layers"), ("network", "heads"),
    ("imitation", "batch_size"), ("train", "total_steps"), ("train", "num_seeds"), ("train", "chunks"), ("train", "unroll"),
    ("imitation", "steps"), ("algo", "lr_actor"), ("algo", "lr_critic"), ("algo", "disc_lr"), ("imitation", "lr"),
    ("algo", "max_grad_norm"), ("algo", "clip_eps"), ("algo", "init_alpha"), ("algo", "tau"),
}
_UNIT = {("algo", "gamma"), ("algo", "gae_lambda"), ("algo", "tau")}
#: Input files a config names (checked by ``load``; relative to the TOML file that sets them).
PATH_KEYS = (("env", "suite"), ("env", "heldout"), ("imitation", "expert"))
#: Integers end up in int32 arrays and loop bounds; anything larger is a typo.
MAX_INT = 2**31 - 1
#: A config is a few hundred bytes; refuse to read anything far larger (or a FIFO, a device).
MAX_CONFIG_BYTES = 1 << 20


def _describe(value) -> str:
    return f'"{value}"' if isinstance(value, str) else repr(value)


def _coerce(value, annotation, key: str):
    """``value`` as ``annotation`` (int, float, str, bool, tuple[int, ...]) or ConfigError."""
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {_describe(value)}")
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {_describe(value)}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a float, got {_describe(value)}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {_describe(value)}")
        return value
    if annotation == Sweep:
        if not isinstance(value, dict):
            raise ConfigError(f'{key}: expected a table of key = [values], e.g. {{"algo.lr_actor" = [1e-4, 3e-4]}}')
        try:
            hyper.check(value, key)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        for k, values in value.items():  # each value obeys its own key's rules (finite, > 0, within [0, 1])
            for n, v in enumerate(values):
                try:
                    _check_value(*k.split("."), float(v))
                except ConfigError as err:
                    raise ConfigError(f"{key}.{k}[{n}]: {str(err).split(': ', 1)[1]}") from None
        return tuple((k, tuple(float(v) for v in values)) for k, values in value.items())
    if typing.get_origin(annotation) is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list of integers, got {_describe(value)}")
        return tuple(_coerce(v, int, f"{key}[{n}]") for n, v in enumerate(value))
    raise TypeError(f"unsupported config annotation {annotation!r}")  # a bug in this module, not input


def _section_types(cls) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _check_value(section: str, name: str, value) -> None:
    key = f"{section}.{name}"
    choices = _CHOICES.get((section, name))
    if choices is not None and value not in choices:
        raise ConfigError(f"{key}: must be one of {', '.join(choices)}, got {_describe(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{key}: must be a finite number, got {value}")
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_INT:
        raise ConfigError(f"{key}: must be at most {MAX_INT:,} in size, got a {len(str(abs(value)))}-digit number")
    if (section, name) in _POSITIVE and value <= 0:
        raise ConfigError(f"{key}: must be > 0, got {value}")
    if (section, name) in _UNIT and not 0.0 <= value <= 1.0:
        raise ConfigError(f"{key}: must be within [0, 1], got {value}")
    if isinstance(value, int | float) and not isinstance(value, bool) and value < 0:
        raise ConfigError(f"{key}: must be >= 0, got {value}")
    if isinstance(value, tuple) and name != "sweep" and (not value or min(value) <= 0):
        raise ConfigError(f"{key}: must be a non-empty list of positive integers, got {list(value)}")


def from_dict(data: dict[str, Any]) -> Config:
    """Validate a decoded TOML document and build the ``Config``."""
    hints = typing.get_type_hints(Config)
    built = {}
    for section, table in data.items():
        if section not in hints:
            raise ConfigError(f"{section}: unknown table (tables: {', '.join(hints)})")
        if not isinstance(table, dict):
            raise ConfigError(f"{section}: expected a table, got {_describe(table)}")
        fields = _section_types(hints[section])
        values = {}
        for name, value in table.items():
            if name not in fields:
                raise ConfigError(f"{section}.{name}: unknown key (keys: {', '.join(fields)})")
            values[name] = _coerce(value, fields[name], f"{section}.{name}")
            _check_value(section, name, values[name])
        built[section] = hints[section](**values)
    config = Config(**built)
    _check_consistent(config)
    return config


def _check_consistent(config: Config) -> None:
    a = config.algo
    if a.name == "ppo" and (a.num_envs * a.num_steps) % a.num_minibatches:
        raise ConfigError(
            f"algo.num_minibatches: {a.num_minibatches} does not divide num_envs * num_steps = {a.num_envs * a.num_steps}"
        )
    if a.name == "sac" and config.network.shared:
        raise ConfigError("network.shared: SAC keeps its actor and twin critics separate; set it to false")
    if config.network.head == "factored" and (config.network.kind != "attention" or a.name == "sac"):
        raise ConfigError("network.head: \"factored\" is a policy head of the attention network "
                          "(not the paper network's, not SAC's per-action critics)")
    if a.name in ("bc", "gail") and config.imitation.kind != "none":
        raise ConfigError(f"imitation.kind: {a.name} is itself imitation; use imitation.kind = \"none\"")
    per_update = a.num_envs * a.num_steps
    rule = a.policy if a.name == "gail" else a.name
    gradient_batch = per_update // a.num_minibatches if rule == "ppo" else per_update
    if a.microbatch_size and a.name == "gail" and per_update % a.microbatch_size:
        raise ConfigError(f"algo.microbatch_size: {a.microbatch_size} must divide the discriminator's batch "
                          f"of {per_update} pairs (num_envs * num_steps)")
    if a.microbatch_size < 0 or (a.microbatch_size and gradient_batch % a.microbatch_size):
        raise ConfigError(f"algo.microbatch_size: {a.microbatch_size} must be 0 or divide the gradient batch "
                          f"of {gradient_batch} samples")
    if a.name != "bc" and config.train.total_steps < per_update * config.train.chunks:
        raise ConfigError(
            f"train.total_steps: {config.train.total_steps} is less than one rollout "
            f"({per_update} env steps) per chunk for {config.train.chunks} chunks"
        )


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"algo.lr_actor=3e-4"`` -> (["algo", "lr_actor"], 3e-4); bare words are strings."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text}: expected key=value")
    path = key.strip().split(".")
    if len(path) != 2:
        raise ConfigError(f"--set {text}: key must be table.key, got {key.strip()!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    except ValueError:  # an integer of thousands of digits
        raise ConfigError(f"--set {text[:60]}...: number too large") from None
    return path, value


def _read_toml(path: str | Path) -> dict[str, Any]:
    """The decoded TOML document at ``path``; ConfigError for anything that is not a small UTF-8
    TOML file (missing, a directory or FIFO, too large, not UTF-8, not TOML)."""
    try:
        if not Path(path).is_file():
            what = "no such file" if not Path(path).exists() else "not a regular file"
            raise ConfigError(f"{path}: {what}")
        with open(path, "rb") as f:
            raw = f.read(MAX_CONFIG_BYTES + 1)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES // 1024} KiB; not a config")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    except ValueError as err:  # an integer of thousands of digits
        raise ConfigError(f"{path}: not valid TOML: {str(err)[:80]}") from None


def _relative_to(data: dict[str, Any], folder: Path) -> None:
    """Make the relative input paths of a TOML document relative to ``folder`` (in place)."""
    for section, name in PATH_KEYS:
        table = data.get(section)
        value = table.get(name) if isinstance(table, dict) else None
        if isinstance(value, str) and value and not os.path.isabs(value):
            table[name] = os.path.normpath(folder / value)


def check_paths(config: Config) -> None:
    """ConfigError naming the key if an input file of ``config`` does not exist."""
    for section, name in PATH_KEYS:
        value = getattr(getattr(config, section), name)
        if value and not Path(value).is_file():
            what = "no such file" if not Path(value).exists() else "not a regular file"
            raise ConfigError(f"{section}.{name}: {value}: {what}")


def load(path: str | Path | None, overrides: list[str] = (), *, check_files: bool = True) -> Config:
    """Read a TOML config (``None``: all defaults) and apply ``--set`` overrides.

    Relative input paths in the file are taken relative to the file's folder, those of
    overrides relative to the working directory; with ``check_files`` they must exist."""
    data: dict[str, Any] = {}
    if path is not None:
        data = _read_toml(path)
        _relative_to(data, Path(path).parent)
    for text in overrides:
        (section, name), value = parse_override(text)
        data.setdefault(section, {})
        if not isinstance(data[section], dict):
            raise ConfigError(f"{section}: expected a table")
        data[section][name] = value
    try:
        config = from_dict(data)
        if check_files:
            check_paths(config)
        return config
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}" if path is not None else str(err)) from None


#: Keys a resumed run may change (``reconfig train --allow-changes``): they do not change the
#: program nor what a checkpoint's chunk index means. ``train.out`` is the run directory itself.
RESUME_SAFE = (("env", "heldout"), ("train", "devices"), ("train", "shard"))
_RESUME_IGNORED = (("train", "out"),)


def changed_keys(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """``table.key`` names whose values differ between two ``Config.to_dict()`` documents
    (``train.out`` excepted); a key present in one only counts as changed."""
    keys = []
    for section in sorted(set(old) | set(new)):
        a, b = old.get(section, {}), new.get(section, {})
        for name in sorted(set(a) | set(b)):
            if (section, name) not in _RESUME_IGNORED and a.get(name, ...) != b.get(name, ...):
                keys.append(f"{section}.{name}")
    return keys


def unsafe_changes(keys: list[str]) -> list[str]:
    """The keys of ``keys`` that ``--allow-changes`` does not cover."""
    safe = {f"{s}.{n}" for s, n in RESUME_SAFE}
    return [k for k in keys if k not in safe]


def replace(config: Config, **sections: dict[str, Any]) -> Config:
    """A copy of ``config`` with some keys of some tables changed, validated again."""
    data = config.to_dict()
    for section, values in sections.items():
        data[section].update(values)
    return from_dict(data)


__all__ = [
    "ALGORITHMS", "AlgoConfig", "Config", "ConfigError", "EnvConfig", "ImitationConfig", "NetworkConfig",
    "PATH_KEYS", "RESUME_SAFE", "TrainConfig", "changed_keys", "check_paths", "from_dict", "load", "parse_override",
    "replace", "unsafe_changes",
]
