"""Where the time of one training update goes: its parts jitted alone at the update's own shapes.

For a config (A2C or PPO) and a number of envs, times per update (median of ``--reps`` runs, each
part repeated ``--inner`` times inside one ``lax.scan`` so launch overhead is amortised as it is
in training): the env steps alone (``num_steps`` steps of ``AutoReset`` with uniformly random
legal actions), the policy forward alone (logits and value on one step's observations, times
``num_steps``), the whole rollout (env plus network, as ``train.rollout.collect`` runs it), the
returns (GAE), the gradient step(s) with the optimiser (``a2c.update`` / ``ppo.update`` on a
rollout-sized batch), and the whole iteration as the training chunk runs it. The parts step the
env a chunk steps (``train.trainer.train_env``: over generated walks, a bank of them, drawn once
per chunk; the whole iteration draws its own, once per ``--inner`` updates). Prints a table,
writes JSON. ``--trace DIR`` also runs the whole update once more under ``jax.profiler`` (a
perfetto trace in ``DIR/<envs>``) and lists its costliest kernels (ops on a CPU), each with the
JAX op and source line that made it, and their time by source line (XLA's command buffers off,
so a GPU's kernels are traced one by one). No XLA cost
analysis: it counts a loop's body once, so it is no total of an update, whose rollout, epochs
and minibatches are all loops.

    python experiments/profile_train.py --config experiments/a3c.toml --envs 32 8192 [--parts PART ...] [--trace DIR]
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import traces  # noqa: E402

if traces.tracing(sys.argv[1:]):  # before the imports below start JAX's backend
    traces.no_command_buffers()

from benchlib import git_commit  # noqa: E402

from reconfig.core.io import write_json_atomic  # noqa: E402
from train import a2c, hyper, ppo  # noqa: E402
from train import config as train_config  # noqa: E402
from train import gae as gae_module  # noqa: E402
from train.algorithms import make_train  # noqa: E402
from train.networks import env_spec, make_actor_critic  # noqa: E402
from train.on_policy import actor_critic_optimizer  # noqa: E402
from train.rollout import collect  # noqa: E402
from train.trainer import flat, train_env  # noqa: E402

PARTS = ("env steps", "policy forward", "rollout", "returns (GAE)", "gradient + optimiser", "whole update")


def _timed(fn, args, reps: int):
    """``(median seconds of reps runs, the compiled program)`` of ``fn(*args)``."""
    compiled = jax.jit(fn).lower(*args).compile()
    jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), compiled


def _repeat(body, inner: int):
    """``body(carry) -> carry`` ``inner`` times in one scan (the carry keeps each pass live)."""
    def run(carry):
        return jax.lax.scan(lambda c, _: (body(c), None), carry, None, length=inner)[0]
    return run


def profile(config, inner: int, reps: int, trace_dir: Path | None = None, parts=PARTS) -> dict:
    """The row of one config: ms per update of each of ``parts`` (``PARTS``), env steps per
    second of the whole update where timed, and the traced kernels with ``trace_dir``."""
    trainer = make_train(config)
    a = config.algo
    # the env a training chunk steps: over generated walks, a bank of them drawn once a chunk (stepping
    # the generator itself would draw a whole walk at every auto-reset, as training never does)
    env = train_env(trainer.env, jax.random.PRNGKey(1), config.env.bank_size)
    ac = make_actor_critic(config.network, env_spec(env))
    h = hyper.constants(config)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0), env, trainer.expert, h)
    uniform = lambda p, obs: (jnp.zeros(obs.action_mask.shape), jnp.zeros(obs.action_mask.shape[0]))  # noqa: E731
    value_fn = lambda p, obs: ac.apply(p, obs)[1]  # noqa: E731

    def rollout(policy, vf):
        def body(c):
            state, obs, stats, key = c
            return collect(env, policy, vf, runner.params, state, obs, stats, key, a.num_steps)[0]
        return body

    start = (runner.env_state, runner.obs, runner.stats, runner.key)
    _, traj = jax.jit(lambda s: collect(env, ac.apply, value_fn, runner.params, *s, a.num_steps))(start)
    done = traj["terminated"] | traj["truncated"]
    lam = 1.0 if a.name == "a2c" else a.gae_lambda
    targets, adv = gae_module.returns_and_advantages(traj["reward"], traj["value"], traj["next_value"], traj["terminated"],
                                                     done, a.gamma, lam)
    batch = flat({"obs": traj["obs"], "action": traj["action"], "logp": traj["logp"], "value": traj["value"],
                  "advantage": adv, "target": targets})
    tx = actor_critic_optimizer(h, runner.params)

    def grad_step(c):
        params, opt_state = c
        if a.name == "ppo":
            out = ppo.update(params, opt_state, tx, ac.apply, batch, runner.key, epochs=a.update_epochs,
                             minibatches=a.num_minibatches, clip_eps=a.clip_eps, ent_coef=a.ent_coef,
                             vf_coef=a.vf_coef, microbatch_size=a.microbatch_size)
        else:
            out = a2c.update(params, opt_state, tx, ac.apply, batch, ent_coef=a.ent_coef, vf_coef=a.vf_coef,
                             microbatch_size=a.microbatch_size)
        return out[0], out[1]

    def gae(c):
        t, _ = gae_module.returns_and_advantages(traj["reward"] + c[0, 0] * 0, traj["value"], traj["next_value"],
                                                 traj["terminated"], done, a.gamma, lam)
        return c + t[:1, :1] * 0

    obs0 = runner.obs

    def forward(c):  # the float carry enters the params, so the forward cannot be hoisted out of the loop
        logits, value = ac.apply(jax.tree.map(lambda p: p + c * 0, runner.params), obs0)
        return c + jnp.sum(logits[:, :1]) * 0 + jnp.sum(value) * 0

    one_update = make_train(train_config.replace(config, train={
        "total_steps": a.num_envs * a.num_steps * inner, "chunks": 1}))

    programs = {
        "env steps": lambda: (_repeat(rollout(uniform, None), inner), (start,)),
        "policy forward": lambda: (_repeat(forward, inner * a.num_steps), (jnp.float32(0),)),  # the rollout's forwards
        "rollout": lambda: (_repeat(rollout(ac.apply, value_fn), inner), (start,)),
        "returns (GAE)": lambda: (_repeat(gae, inner), (jnp.zeros((1, 1)),)),
        "gradient + optimiser": lambda: (_repeat(grad_step, inner), ((runner.params, runner.opt_state),)),
        "whole update": lambda: (lambda r: one_update.chunk(r, env, trainer.expert)[0], (runner,)),
    }
    timed = {k: _timed(*programs[k](), reps) for k in parts}
    per_update = {k: 1e3 * seconds / inner for k, (seconds, _compiled) in timed.items()}
    steps = a.num_envs * a.num_steps
    row = {"algo": a.name, "network": config.network.kind, "n_modules": env.n_modules, "num_envs": a.num_envs,
           "num_steps": a.num_steps, "inner": inner, "ms_per_update": per_update}
    if "whole update" in per_update:
        row["env_steps_per_s"] = steps / (per_update["whole update"] / 1e3)
    if trace_dir is not None:  # one more run of the whole update (inner updates) under the profiler
        fn, args = programs["whole update"]()
        whole = timed["whole update"][1] if "whole update" in timed else jax.jit(fn).lower(*args).compile()
        kernels = traces.traced(whole, args, trace_dir)
        row["kernels"], row["sources"] = kernels[:100], traces.by_source(kernels)
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="experiments/a3c.toml")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--envs", type=int, nargs="+", default=[32])
    parser.add_argument("--inner", type=int, default=20, help="updates per timed program")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--out", default="out/bench/profile_train.json")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), metavar="PART",
                        help=f"parts to time (default all: {', '.join(repr(p) for p in PARTS)})")
    parser.add_argument("--trace", default=None, metavar="DIR",
                        help="also trace one whole update (jax.profiler, perfetto) into DIR/<envs> and list its costliest ops")
    args = parser.parse_args(argv)
    device = jax.devices()[0]
    machine = f"{device.platform}: {getattr(device, 'device_kind', '')} ({platform.node()})"
    print(f"profile_train {args.config} on {machine}, jax {jax.__version__}")
    print(f"{'envs':>6} " + " ".join(f"{p:>21}" for p in args.parts) + f" {'env steps/s':>12}")
    rows = []
    for envs in args.envs:
        config = train_config.load(args.config, args.overrides + [f"algo.num_envs={envs}", "train.num_seeds=1",
                                                                  "imitation.kind=\"none\""])
        row = profile(config, args.inner, args.reps, None if args.trace is None else Path(args.trace) / str(envs),
                      args.parts)
        rows.append(row)
        ms = row["ms_per_update"]
        rate = f"{row['env_steps_per_s']:>12,.0f}" if "env_steps_per_s" in row else f"{'-':>12}"
        print(f"{envs:>6} " + " ".join(f"{ms[p]:>18.3f} ms" for p in args.parts) + f" {rate}", flush=True)
        if "kernels" in row:
            traces.print_summary(row["kernels"], row["sources"], 1.0 / args.inner, "ms/update")
    write_json_atomic(Path(args.out), {"machine": machine, "jax": jax.__version__, "commit": git_commit(),
                                       "config": args.config, "overrides": args.overrides, "rows": rows})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
