"""The training loop, PureJaxRL style, driven by a Brax-style host loop.

``make_train(config)`` returns a ``Trainer``: ``trainer(key, hyper)`` is ONE jittable function
that runs the whole budget (imitation initialisation, then every update in ``lax.scan``) and can
be ``vmap``-ped over seeds and over the float hyper-parameters ``hyper`` (``train.hyper``: a
sweep is one program). The host loop ``run`` uses its two halves, ``init(key, env, expert,
hyper)`` and ``chunk(runner, env, expert)`` (``budget / chunks`` updates), jitted and vmapped
over the run's lanes (``train.sweep`` members x ``train.num_seeds`` seeds); after each chunk it
prints progress, writes logs and saves an orbax checkpoint, and a restarted run resumes from the
latest one with the same result. The runner carries its lane's hyper-parameters, so a chunk
needs nothing else; all of a chunk's updates run inside one ``lax.scan`` with no host round trip.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from envs.env import Env, EnvParams, from_suite
from envs.generator import WalkGenerator, from_generator, make_bank
from reconfig.arm.feasibility import with_arm_mask
from reconfig.core import generate
from reconfig.core.io import write_json_atomic
from reconfig.core.task import load_suite
from train import a2c, bc, gail, hyper, ppo, rundir, sac, sharding
from train import expert as expert_data
from train.checkpoint import Checkpointer, interrupts_recorded
from train.config import Config, ConfigError, replace
from train.distributed import is_main_process
from train.logging import RunLogger
from train.networks import EnvSpec, make_actor_critic, make_discriminator, make_q_network
from train.rollout import RunningEpisodes, collect, reset_batch


@struct.dataclass
class Runner:
    """Everything a run carries from update to update (one seed)."""

    params: Any  # actor-critic params, or sac.SACState
    opt_state: Any
    env_state: Any
    obs: Any
    stats: RunningEpisodes
    key: jax.Array
    updates: jax.Array
    extra: dict  # GAIL: discriminator, its optimiser, reward statistics; SAC: replay buffer
    hyper: dict  # this lane's float hyper-parameters (train.hyper), () -> float32


def make_env(config: Config) -> Env:
    """The training env of ``[env]``: tasks drawn uniformly from the suite at every reset or, with
    ``env.goals > 0``, from reversed random walks (``envs.generator``) of random goal structures
    with the suite's module count and type catalogue; ``train_env`` turns those into a bank."""
    e = config.env
    params = EnvParams(
        max_steps=e.max_steps, distance_weight=e.distance_weight, progress_weight=e.progress_weight,
        success_bonus=e.success_bonus, step_cost=e.step_cost,
    )
    try:
        if not e.goals:
            return from_suite(e.suite, params=params)
        _name, entries = load_suite(e.suite)
        first = entries[0].task
        goals = [generate.random_goal_task(e.goal_seed + g, first.n_modules, bounds=first.bounds,
                                           roll_actions=first.roll_actions, types=first.types) for g in range(e.goals)]
        return from_generator(goals, e.min_depth, e.max_depth, params=params)
    except ValueError as err:
        raise ConfigError(f"env.suite: {e.suite}: {err}") from None


def train_env(env: Env, key: jax.Array, bank_size: int) -> Env:
    """The env a chunk steps: itself over a suite; a fresh bank of generated walks otherwise."""
    if isinstance(env.source, WalkGenerator):
        return env.replace(source=make_bank(env.source, key, bank_size)[0])
    return env


def env_spec(env: Env) -> EnvSpec:
    return EnvSpec(env.n_modules, env.n_rolls, env.n_types)


def make_expert(config: Config, env: Env) -> dict | None:
    """Expert pairs when BC or GAIL needs them: ``imitation.expert`` (a ``reconfig-experts/1``
    file), else generated walks or the suite's reversed random walks."""
    if config.algo.name not in ("bc", "gail") and config.imitation.kind == "none":
        return None
    if config.imitation.expert:
        try:
            return expert_data.from_file(env, config.imitation.expert)
        except ValueError as err:
            raise ConfigError(f"imitation.expert: {err}") from None
    if isinstance(env.source, WalkGenerator):
        return expert_data.from_walks(env, jax.random.PRNGKey(config.env.goal_seed), config.env.bank_size * 4)
    _name, entries = load_suite(config.env.suite)
    try:
        return expert_data.dataset(env, entries)
    except ValueError as err:
        raise ConfigError(f"env.suite: {config.env.suite}: {err}") from None


def actor_critic_optimizer(h: dict, params: dict) -> optax.GradientTransformation:
    """Adam with the actor's and the critic's learning rates (Table I), after global-norm clipping;
    ``h`` holds the lane's hyper-parameters (``train.hyper``)."""
    labels = {k: ("critic" if k == "critic" else "actor") for k in params}
    return optax.chain(
        optax.clip_by_global_norm(h["max_grad_norm"]),
        optax.multi_transform({"actor": optax.adam(h["lr_actor"]), "critic": optax.adam(h["lr_critic"])}, labels),
    )


def _flat(tree):
    return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), tree)


@dataclasses.dataclass(frozen=True)
class Trainer:
    """A compiled-once training program; see the module docstring."""

    config: Config
    env: Env
    expert: dict | None
    init: Callable  # (key, env, expert, hyper=None) -> Runner (hyper None: the config's values)
    chunk: Callable  # (runner, env, expert) -> (runner, metrics)
    policy_params: Callable  # runner -> params of the acting network (for planning, eval)
    logits: Callable  # (policy params, obs batch) -> logits
    updates_per_chunk: int
    steps_per_update: int

    @property
    def steps_per_chunk(self) -> int:
        return self.updates_per_chunk * self.steps_per_update

    @property
    def total_steps(self) -> int:
        return self.steps_per_chunk * self.config.train.chunks

    def __call__(self, key: jax.Array, h: dict | None = None):
        """The whole run for one seed: (final runner, per-chunk metrics); ``h`` the float
        hyper-parameters (default: the config's, ``train.hyper.constants``)."""
        runner = self.init(key, self.env, self.expert, hyper.constants(self.config) if h is None else h)
        return jax.lax.scan(lambda r, _: self.chunk(r, self.env, self.expert), runner, None,
                            length=self.config.train.chunks)


def make_train(config: Config, env: Env | None = None, expert: dict | None = None) -> Trainer:
    """Build the training program of ``config`` (the env and expert data are made if not given)."""
    env = with_arm_mask(make_env(config), config.env.arm_mask) if env is None else env
    expert = make_expert(config, env) if expert is None else expert
    if config.algo.name == "sac":
        return _make_sac(config, env, expert)
    if config.algo.name == "bc":
        return _make_bc(config, env, expert)
    return _make_on_policy(config, env, expert)


def _chunk_layout(config: Config) -> tuple[int, int]:
    per_update = config.algo.num_envs * config.algo.num_steps
    updates = max(1, math.ceil(config.train.total_steps / (per_update * config.train.chunks)))
    return updates, per_update


def _example_obs(env):
    _, ts = env.reset(jax.random.PRNGKey(0))
    return ts.observation


def _imitation_init(config: Config, env, expert, ac, params, key, h: dict):
    """Actor (and shared-torso) parameters from a BC or GAIL run, critic as initialised."""
    kind = config.imitation.kind
    if kind == "none":
        return params
    if kind == "bc":
        i = config.imitation
        trained, _ = bc.train(params, ac.logits, expert, key, steps=i.steps, batch_size=i.batch_size, lr=h["lr"])
    else:
        sub = replace(config, algo={"name": "gail"}, imitation={"kind": "none"},
                      train={"total_steps": config.imitation.steps, "chunks": 1, "sweep": {}})
        gail_trainer = _make_on_policy(sub, env, expert)
        runner, _ = gail_trainer(key, h)
        trained = runner.params
    return {k: (params[k] if k == "critic" else trained[k]) for k in params}


def _make_on_policy(config: Config, env, expert) -> Trainer:
    """A2C, PPO and GAIL (whose policy step is PPO or A2C on the discriminator's reward)."""
    a = config.algo
    spec = env_spec(env)
    ac = make_actor_critic(config.network, spec)
    is_gail = a.name == "gail"
    rule = a.policy if is_gail else a.name
    updates_per_chunk, per_update = _chunk_layout(config)
    example = _example_obs(env)
    disc_init, disc_apply = make_discriminator(config.network, spec)

    def value_fn(params, obs):
        return ac.apply(params, obs)[1]

    def init(key, env, expert, h=None):
        h = hyper.constants(config) if h is None else h
        k_net, k_il, k_env, k_disc, key = jax.random.split(key, 5)
        params = ac.init(k_net, example)
        params = _imitation_init(config, env, expert, ac, params, k_il, h)
        tx = actor_critic_optimizer(h, params)
        env_state, obs = reset_batch(env, k_env, a.num_envs)
        extra = {}
        if is_gail:
            d = disc_init(k_disc, example, jnp.int32(0))
            extra = {"disc": d, "disc_opt": optax.adam(h["disc_lr"]).init(d), "reward_stats": gail.RunningStats.create()}
        return Runner(params, tx.init(params), env_state, obs, RunningEpisodes.create(a.num_envs), key,
                      jnp.int32(0), extra, h)

    def iteration(runner: Runner, env, expert):
        h = runner.hyper
        tx = actor_critic_optimizer(h, runner.params)
        disc_tx = optax.adam(h["disc_lr"])
        key, k_roll, k_upd, k_exp = jax.random.split(runner.key, 4)
        (env_state, obs, stats, _), traj = collect(
            env, ac.apply, value_fn, runner.params, runner.env_state, runner.obs, runner.stats, k_roll, a.num_steps,
            unroll=config.train.unroll,
        )
        reward, extra, info = traj["reward"], runner.extra, {}
        if is_gail:
            flat = _flat({"obs": traj["obs"], "action": traj["action"]})
            raw = gail.reward(extra["disc"], disc_apply, flat["obs"], flat["action"]).reshape(reward.shape)
            reward_stats = extra["reward_stats"].update(raw)
            reward = reward_stats.normalise(raw)
            d, d_opt = extra["disc"], extra["disc_opt"]
            for k in jax.random.split(k_exp, a.disc_steps):
                d, d_opt, d_info = gail.update_discriminator(
                    d, d_opt, disc_tx, disc_apply, bc.sample(expert, k, per_update), flat, a.microbatch_size
                )
            extra = {"disc": d, "disc_opt": d_opt, "reward_stats": reward_stats}
            info = {**d_info, "gail_reward": jnp.mean(raw)}
        done = traj["terminated"] | traj["truncated"]
        targets, adv = a2c.returns_and_advantages(
            reward, traj["value"], traj["next_value"], traj["terminated"], done, h["gamma"],
            1.0 if rule == "a2c" else h["gae_lambda"], unroll=config.train.unroll,
        )
        batch = _flat({"obs": traj["obs"], "action": traj["action"], "logp": traj["logp"],
                       "value": traj["value"], "advantage": adv, "target": targets})
        if rule == "ppo":
            params, opt_state, upd = ppo.update(
                runner.params, runner.opt_state, tx, ac.apply, batch, k_upd, epochs=a.update_epochs,
                minibatches=a.num_minibatches, clip_eps=h["clip_eps"], ent_coef=h["ent_coef"], vf_coef=h["vf_coef"],
                microbatch_size=a.microbatch_size,
            )
        else:
            params, opt_state, upd = a2c.update(
                runner.params, runner.opt_state, tx, ac.apply, batch, ent_coef=h["ent_coef"], vf_coef=h["vf_coef"],
                microbatch_size=a.microbatch_size,
            )
        runner = Runner(params, opt_state, env_state, obs, stats, key, runner.updates + 1, extra, h)
        return runner, {**upd, **info}

    return Trainer(
        config, env, expert, init, _chunked(iteration, updates_per_chunk, config.env.bank_size), lambda r: r.params, ac.logits,
        updates_per_chunk, per_update,
    )


def _make_sac(config: Config, env, expert) -> Trainer:
    a = config.algo
    spec = env_spec(env)
    ac = make_actor_critic(config.network, spec)  # the actor (and an imitation critic, unused)
    q_init, q_apply = make_q_network(config.network, spec)
    updates_per_chunk, per_update = _chunk_layout(config)
    example = _example_obs(env)

    def optimizers(h):
        """(policy, twin critics, temperature) optimisers of a lane."""
        clip = optax.clip_by_global_norm(h["max_grad_norm"])
        return (optax.chain(clip, optax.adam(h["lr_actor"])), optax.chain(clip, optax.adam(h["lr_critic"])),
                optax.adam(h["lr_actor"]))

    def pi_apply(pi, obs):
        return ac.logits({"actor": pi}, obs)

    def policy(pi, obs):
        logits = pi_apply(pi, obs)
        return logits, jnp.zeros(logits.shape[:-1])

    def init(key, env, expert, h=None):
        h = hyper.constants(config) if h is None else h
        k_net, k_q1, k_q2, k_il, k_env, key = jax.random.split(key, 6)
        params = _imitation_init(config, env, expert, ac, ac.init(k_net, example), k_il, h)
        state = sac.init_state(params["actor"], (q_init(k_q1, example), q_init(k_q2, example)), h["init_alpha"],
                               *optimizers(h))
        env_state, obs = reset_batch(env, k_env, a.num_envs)
        zero = {"obs": example, "action": jnp.int32(0), "reward": jnp.float32(0), "next_obs": example,
                "terminated": jnp.float32(0)}
        extra = {"buffer": sac.buffer_init(zero, a.buffer_size)}
        return Runner(state, (), env_state, obs, RunningEpisodes.create(a.num_envs), key, jnp.int32(0), extra, h)

    def sgd(s, key, buffer, h):
        batch = sac.buffer_sample(buffer, key, a.batch_size)
        return sac.update(s, batch, pi_apply, q_apply, *optimizers(h), gamma=h["gamma"], tau=h["tau"],
                          target_entropy_scale=h["target_entropy_scale"])

    def iteration(runner: Runner, env, expert):
        key, k_roll, k_upd = jax.random.split(runner.key, 3)
        s = runner.params
        (env_state, obs, stats, _), traj = collect(
            env, policy, None, s.pi, runner.env_state, runner.obs, runner.stats, k_roll, a.num_steps,
            with_next_obs=True, unroll=config.train.unroll,
        )
        buffer = sac.buffer_add(runner.extra["buffer"], _flat({
            "obs": traj["obs"], "action": traj["action"], "reward": traj["reward"], "next_obs": traj["next_obs"],
            "terminated": traj["terminated"].astype(jnp.float32),
        }))

        def learn(s):
            s, info = jax.lax.scan(lambda s, k: sgd(s, k, buffer, runner.hyper), s,
                                   jax.random.split(k_upd, a.updates_per_rollout))
            return s, jax.tree.map(jnp.mean, info)

        info_shape = jax.eval_shape(learn, s)[1]
        s, info = jax.lax.cond(
            buffer.size >= a.learning_starts, learn,
            lambda s: (s, jax.tree.map(lambda x: jnp.full(x.shape, jnp.nan, x.dtype), info_shape)), s,
        )
        return Runner(s, (), env_state, obs, stats, key, runner.updates + 1, {"buffer": buffer}, runner.hyper), info

    return Trainer(
        config, env, expert, init, _chunked(iteration, updates_per_chunk, config.env.bank_size), lambda r: {"actor": r.params.pi},
        ac.logits, updates_per_chunk, per_update,
    )


def _make_bc(config: Config, env, expert) -> Trainer:
    """Behaviour cloning alone: each chunk is ``steps / chunks`` gradient steps; the progress line
    reports greedy episodes of the current policy (``num_envs`` envs, ``num_steps`` steps)."""
    a, i = config.algo, config.imitation
    ac = make_actor_critic(config.network, env_spec(env))
    example = _example_obs(env)
    steps_per_chunk = max(1, math.ceil(i.steps / config.train.chunks))

    def init(key, env, expert, h=None):
        h = hyper.constants(config) if h is None else h
        k_net, k_env, key = jax.random.split(key, 3)
        params = ac.init(k_net, example)
        env_state, obs = reset_batch(env, k_env, a.num_envs)
        return Runner(params, optax.adam(h["lr"]).init(params), env_state, obs, RunningEpisodes.create(a.num_envs),
                      key, jnp.int32(0), {}, h)

    def chunk(runner: Runner, env, expert):
        tx = optax.adam(runner.hyper["lr"])
        env = train_env(env, jax.random.fold_in(runner.key, 1), config.env.bank_size)
        key, k_fit, k_roll = jax.random.split(runner.key, 3)

        def step(carry, k):
            params, opt_state = carry
            grads, info = jax.grad(bc.loss, has_aux=True)(params, ac.logits, bc.sample(expert, k, i.batch_size))
            updates, opt_state = tx.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), info

        (params, opt_state), info = jax.lax.scan(step, (runner.params, runner.opt_state),
                                                 jax.random.split(k_fit, steps_per_chunk))
        (env_state, obs, stats, _), _ = collect(
            env, ac.apply, None, params, runner.env_state, runner.obs, runner.stats.cleared(), k_roll, a.num_steps,
            greedy=True,
        )
        runner = Runner(params, opt_state, env_state, obs, stats, key, runner.updates + steps_per_chunk, {},
                        runner.hyper)
        return runner, {**jax.tree.map(jnp.mean, info), **stats.summary()}

    return Trainer(config, env, expert, init, chunk, lambda r: r.params, ac.logits, 1, a.num_envs * a.num_steps)


def _chunked(iteration: Callable, updates: int, bank_size: int) -> Callable:
    """``updates`` iterations in one ``lax.scan``; metrics averaged, episode sums over the chunk."""

    def chunk(runner: Runner, env, expert):
        env = train_env(env, jax.random.fold_in(runner.key, 1), bank_size)
        runner = runner.replace(stats=runner.stats.cleared())
        runner, info = jax.lax.scan(lambda r, _: iteration(r, env, expert), runner, None, length=updates)
        return runner, {**jax.tree.map(jnp.nanmean, info), **runner.stats.summary()}

    return chunk


# ---------------------------------------------------------------------------------------------
# Host loop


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
        env = make_env(config)
        if config.algo.name in ("bc", "gail") or config.imitation.kind != "none":
            phase(f"building expert data: {config.imitation.expert or 'reversed random walks'}")
        expert = make_expert(config, env)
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
