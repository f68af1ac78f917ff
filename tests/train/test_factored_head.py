"""The factorised policy head (``[network] head = "factored"``) on the factorised env: an exact
distribution over the legal (module, target) pairs, trained by BC then PPO and checkpointed."""

from __future__ import annotations

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from train_helpers import tiny_config, tiny_suite

import envs
from reconfig.core import generate
from reconfig.core.task import load_suite
from train import loop
from train.config import ConfigError, NetworkConfig
from train.networks import GeometryScore, env_spec, make_actor_critic
from train.policy import Policy


def test_factored_head_is_a_distribution_over_the_legal_actions():
    """Its logits are log p(i) + log p(target | i): they sum to one over the legal actions,
    every module with a legal move keeps mass, and each conditional spans the module's mask row."""
    env = envs.from_suite(generate.make_suite("scramble", 6, 4, seed=2, depth=4, bounds=3), actions="factored")
    _, ts = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), 4))
    net = make_actor_critic(NetworkConfig(kind="attention", width=8, layers=1, heads=1, hidden=(8,), head="factored"),
                            env_spec(env))
    one = jax.tree.map(lambda x: x[0], ts.observation)
    params = jax.jit(net.init)(jax.random.key(1), one)
    logits = np.asarray(jax.jit(net.logits)(params, ts.observation), np.float64)
    mask = np.asarray(ts.observation.action_mask)
    for b in range(mask.shape[0]):
        legal = logits[b][mask[b]]
        assert abs(np.log(np.exp(legal).sum())) < 1e-5
        rows = np.where(mask[b], np.exp(logits[b]), 0.0).reshape(6, -1)
        movable = mask[b].reshape(6, -1).any(axis=1)
        assert np.all(rows.sum(axis=1)[movable] > 0) and np.all(rows.sum(axis=1)[~movable] == 0)
        assert np.all((rows > 0) == mask[b].reshape(6, -1))


def test_a_tiny_factored_ppo_run_trains_and_checkpoints(tmp_path):
    suite = tiny_suite(tmp_path)
    config = tiny_config(suite, tmp_path / "run", env={"actions": "factored"},
                         network={"kind": "attention", "head": "factored", "hidden": [8]},
                         train={"total_steps": 16, "chunks": 1})
    loop.run(config, out=tmp_path / "run", print_fn=lambda *_: None)
    policy = Policy.load(tmp_path / "run")
    assert policy.config.env.actions == "factored" and policy.config.network.head == "factored"
    assert policy.env([e.task for e in load_suite(suite)[1]]).actions == "factored"
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(policy.params))


def test_the_factored_head_needs_the_attention_network_and_a_policy_algorithm(tmp_path):
    suite = tiny_suite(tmp_path)
    for network, algo in (({"kind": "paper", "head": "factored"}, {}),
                          ({"kind": "attention", "head": "factored"}, {"name": "sac"})):
        with pytest.raises(ConfigError, match="network.head"):
            tiny_config(suite, tmp_path, network=network, algo=algo)
    with pytest.raises(ConfigError, match="env.actions: must be one of dense, factored"):
        tiny_config(suite, tmp_path, env={"actions": "sparse"})


def test_the_geometry_score_is_a_dense_layer_of_the_stacked_features():
    """``GeometryScore`` named like the ``nn.Dense(1)`` it replaced: the same parameters at init
    (so checkpoints of the factored head load) and the same outputs to float rounding."""
    class Stacked(nn.Module):
        @nn.compact
        def __call__(self, features):
            return nn.Dense(1)(jnp.stack(features, axis=-1))[..., 0]

    class Summed(nn.Module):
        @nn.compact
        def __call__(self, features):
            return GeometryScore(name="Dense_0")(features)

    features = [jax.random.normal(jax.random.key(f), (5, 5, 6, 2)) for f in range(4)]
    stacked, summed = Stacked().init(jax.random.key(0), features), Summed().init(jax.random.key(0), features)
    chex.assert_trees_all_equal(stacked, summed)
    params = jax.tree.map(lambda x: x + 0.3, stacked)
    np.testing.assert_allclose(Summed().apply(params, features), Stacked().apply(params, features), rtol=1e-6, atol=1e-6)
