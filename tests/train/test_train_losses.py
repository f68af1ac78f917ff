"""Masked distribution edge cases; every loss is finite and decreases on a fixed batch."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from train_helpers import tiny_config, tiny_suite

from train import a2c, bc, gail, ppo, sac
from train.data import make_env
from train.distributions import MaskedCategorical
from train.gae import returns_and_advantages
from train.networks import EnvSpec, make_actor_critic, make_discriminator, make_q_network


def test_single_legal_action_is_nan_free():
    mask = jnp.array([False, True, False, False])

    def objective(logits):
        d = MaskedCategorical.create(logits, mask)
        return d.entropy() + d.log_prob(jnp.int32(1))

    logits = jnp.array([3.0, -1.0, 0.5, 2.0])
    d = MaskedCategorical.create(logits, mask)
    assert float(d.entropy()) == 0.0
    assert float(d.log_prob(jnp.int32(1))) == 0.0
    assert int(d.mode()) == 1 and int(d.sample(jax.random.PRNGKey(0))) == 1
    grads = jax.grad(objective)(logits)
    assert np.all(np.isfinite(grads))


def test_illegal_actions_are_never_sampled():
    mask = jnp.array([True, False, True, False, False, True])
    d = MaskedCategorical.create(jnp.zeros(6), mask)
    samples = jax.vmap(d.sample)(jax.random.split(jax.random.PRNGKey(1), 2000))
    assert set(np.unique(samples)) == {0, 2, 5}
    np.testing.assert_allclose(d.probs(), [1 / 3, 0, 1 / 3, 0, 0, 1 / 3], rtol=1e-6)
    assert float(d.entropy()) == pytest.approx(np.log(3), rel=1e-6)


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """32 observations of 4-module tasks (random legal play), their legal actions and fake returns."""
    tmp = tmp_path_factory.mktemp("losses")
    env = make_env(tiny_config(tiny_suite(tmp), tmp / "run"))
    keys = jax.random.split(jax.random.PRNGKey(0), 32)
    _, ts = jax.vmap(env.reset)(keys)
    obs = ts.observation
    actions = jax.vmap(lambda k, m: jax.random.categorical(k, jnp.where(m, 0.0, -1e9)))(keys, obs.action_mask)
    rng = np.random.default_rng(0)
    return env, {
        "obs": obs, "action": actions.astype(jnp.int32), "logp": jnp.full(32, -3.0),
        "value": jnp.zeros(32), "advantage": jnp.asarray(rng.normal(size=32), jnp.float32),
        "target": jnp.asarray(rng.normal(size=32), jnp.float32), "reward": jnp.asarray(rng.normal(size=32), jnp.float32),
        "next_obs": obs, "terminated": jnp.zeros(32),
    }


def _spec(env):
    return EnvSpec(env.n_modules, env.n_rolls, env.n_types)


def _descend(loss_fn, params, steps=30, lr=3e-3):
    """Loss values along ``steps`` Adam steps (one jitted scan)."""
    tx = optax.adam(lr)

    def step(carry, _):
        params, state = carry
        value, grads = jax.value_and_grad(loss_fn)(params)
        updates, state = tx.update(grads, state, params)
        return (optax.apply_updates(params, updates), state), value

    _, values = jax.jit(lambda p: jax.lax.scan(step, (p, tx.init(p)), None, length=steps))(params)
    values = np.asarray(values)
    assert np.all(np.isfinite(values))
    return values


@pytest.mark.parametrize("kind, losses", [("paper", ("bc", "a2c", "ppo")), ("attention", ("bc",))])
def test_bc_a2c_ppo_losses_decrease(batch, kind, losses):
    from train.config import NetworkConfig

    env, b = batch
    ac = make_actor_critic(NetworkConfig(kind=kind, width=16, layers=1, heads=1, hidden=(32,), channels=(4,)), _spec(env))
    params = ac.init(jax.random.PRNGKey(0), jax.tree.map(lambda x: x[0], b["obs"]))
    fns = {
        "bc": lambda p: bc.loss(p, ac.logits, b)[0],
        "a2c": lambda p: a2c.loss(p, ac.apply, b, ent_coef=0.01, vf_coef=0.5)[0],
        "ppo": lambda p: ppo.loss(p, ac.apply, b, clip_eps=0.2, ent_coef=0.01, vf_coef=0.5)[0],
    }
    for loss_fn in (fns[name] for name in losses):
        values = _descend(loss_fn, params)
        assert values[-1] < values[0] - 1e-3


def test_sac_and_gail_losses_decrease(batch):
    from train.config import NetworkConfig

    env, b = batch
    cfg = NetworkConfig(kind="paper", channels=(4,), hidden=(32,))
    example = jax.tree.map(lambda x: x[0], b["obs"])
    ac = make_actor_critic(cfg, _spec(env))
    q_init, q_apply = make_q_network(cfg, _spec(env))
    pi = ac.init(jax.random.PRNGKey(0), example)["actor"]
    q = (q_init(jax.random.PRNGKey(1), example), q_init(jax.random.PRNGKey(2), example))
    target = jax.tree.map(jnp.copy, q)
    log_alpha = jnp.log(0.1)

    def pi_apply(p, obs):
        return ac.logits({"actor": p}, obs)

    critic = _descend((lambda q: sac.critic_loss(q, target, pi, log_alpha, pi_apply, q_apply, b, 0.99)[0]), q)
    assert critic[-1] < critic[0]
    actor = _descend((lambda p: sac.actor_loss(p, q, log_alpha, pi_apply, q_apply, b)[0]), pi)
    assert actor[-1] < actor[0]

    d_init, d_apply = make_discriminator(cfg, _spec(env))
    d = d_init(jax.random.PRNGKey(3), example, jnp.int32(0))
    expert = {"obs": b["obs"], "action": b["action"]}
    policy = {"obs": b["obs"], "action": (b["action"] + 7) % env.num_actions}
    disc = _descend((lambda d: gail.discriminator_loss(d, d_apply, expert, policy)[0]), d)
    assert disc[-1] < disc[0] - 1e-2
    rewards = gail.reward(d, d_apply, b["obs"], b["action"])
    assert np.all(np.isfinite(rewards)) and np.all(rewards >= 0)


def test_running_stats_match_numpy():
    stats = gail.RunningStats.create()
    data = np.random.default_rng(0).normal(3.0, 2.0, size=(5, 64))
    for row in data:
        stats = stats.update(jnp.asarray(row))
    assert float(stats.mean) == pytest.approx(data.mean(), rel=1e-3)
    assert float(stats.var) == pytest.approx(data.var(), rel=1e-2)


def test_nstep_returns_respect_termination_and_truncation():
    # One env, three steps, reward 1 each: step 1 terminates (its next value 7 is ignored), step 2
    # starts a new episode and is truncated (bootstraps from 10); gamma 0.5, lambda 1.
    rewards = jnp.array([[1.0], [1.0], [1.0]])
    values = jnp.array([[0.0], [2.0], [3.0]])
    next_values = jnp.array([[2.0], [7.0], [10.0]])
    terminated = jnp.array([[False], [True], [False]])
    truncated = jnp.array([[False], [False], [True]])
    targets, _ = returns_and_advantages(rewards, values, next_values, terminated, terminated | truncated, 0.5, 1.0)
    np.testing.assert_allclose(targets[:, 0], [1.0 + 0.5 * 1.0, 1.0, 1.0 + 0.5 * 10.0])
