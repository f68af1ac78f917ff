"""The random legal-action draws (envs.wrappers): rank semantics, uniformity (chi-square), the
in-program consistency check of random_rollout, and the batch shape of the reported GPU fault."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import envs
from envs import wrappers
from reconfig.core import generate


def _want(mask: np.ndarray, rank_of) -> int:
    legal = np.flatnonzero(mask)
    return int(legal[rank_of(len(legal))]) if len(legal) else 0


@pytest.mark.parametrize("size", [5, 150, 1536, 6144])
def test_pick_legal_takes_the_legal_action_of_the_drawn_rank(size):
    rng = np.random.default_rng(size)
    masks = rng.random((64, size)) < rng.choice([0.0, 0.02, 0.5, 1.0], size=(64, 1))
    masks[0, -1] = True  # the last bit of a padded last word
    pick = jax.jit(jax.vmap(wrappers.pick_legal))
    u = rng.random(64).astype(np.float32)
    got = np.asarray(pick(jnp.asarray(u), jnp.asarray(masks)))
    assert [int(g) for g in got] == [_want(m, lambda c, x=x: min(int(x * c), c - 1)) for m, x in zip(masks, u)]
    bits = rng.integers(0, 2**32, 64, dtype=np.uint32)
    bits[:2] = [0, 2**32 - 1]
    got = np.asarray(pick(jnp.asarray(bits), jnp.asarray(masks)))
    assert [int(g) for g in got] == [_want(m, lambda c, b=int(b): (b * c) >> 32) for m, b in zip(masks, bits)]


@pytest.mark.parametrize("draw", wrappers.DRAWS)
def test_draws_are_uniform_over_the_legal_actions(draw):
    """20000 draws from each of three small masks: never illegal, chi-square against uniform."""
    draws = 20000
    for size, legal in ((5, [0, 4]), (40, [1, 2, 3, 17, 38, 39]), (100, list(range(3, 100, 9)))):
        mask = np.zeros(size, bool)
        mask[legal] = True
        masks = jnp.broadcast_to(jnp.asarray(mask), (draws, size))
        actions = np.asarray(jax.jit(wrappers.draw_actions, static_argnums=2)(jax.random.key(size), masks, draw))
        assert set(actions.tolist()) <= set(legal)
        counts = np.array([np.sum(actions == a) for a in legal])
        assert stats.chisquare(counts).pvalue > 1e-3, (size, counts)


def test_draws_of_an_empty_mask_are_index_0():
    masks = jnp.zeros((3, 1536), bool)
    draw = jax.jit(wrappers.draw_actions, static_argnums=2)
    for name in wrappers.DRAWS:
        assert np.all(np.asarray(draw(jax.random.key(0), masks, name)) == 0)
    assert int(jax.jit(envs.random_legal_action)(jax.random.key(0), masks[0])) == 0


def test_pick_legal_at_the_batch_of_the_gpu_fault():
    """65536 masks of N = 16 size (A = 1536), the batch where the old draw failed on the GPU:
    the program that now runs everywhere equals the rank definition on every row."""
    rng = np.random.default_rng(7)
    batch, size = 65536, 1536
    masks = rng.random((batch, size)) < rng.choice([0.005, 0.03, 0.3], size=(batch, 1))
    bits = rng.integers(0, 2**32, batch, dtype=np.uint32)
    got = np.asarray(jax.jit(jax.vmap(wrappers.pick_legal))(jnp.asarray(bits), jnp.asarray(masks)))
    counts = masks.sum(axis=1)
    ranks = (bits.astype(np.uint64) * counts.astype(np.uint64)) >> np.uint64(32)
    prefix = np.cumsum(masks, axis=1)
    want = np.where(counts > 0, np.argmax(prefix > ranks[:, None].astype(np.int64), axis=1), 0)
    np.testing.assert_array_equal(got, want)


@pytest.fixture(scope="module")
def env():
    return envs.from_suite(generate.make_suite("scramble", 6, 4, seed=5, depth=4, bounds=3),
                           params=envs.EnvParams(max_steps=6))


@pytest.mark.parametrize("draw", wrappers.DRAWS)
def test_random_rollout_checks_its_draws(env, draw):
    rollout = jax.jit(envs.random_rollout, static_argnums=(2, 3), static_argnames=("draw", "check_draws"))
    _, illegal, finished, checks = rollout(env, jax.random.key(3), 8, 12, draw=draw, check_draws=True)
    checks = {k: np.asarray(v) for k, v in checks.items()}
    assert all(checks[k].shape == (12,) for k in checks)
    for name in ("drawn_not_in_mask", "mask_not_fresh", "env_illegal_in_mask"):
        assert checks[name].sum() == 0, name
    np.testing.assert_array_equal(np.asarray(illegal), checks["no_legal_action"])
    assert np.asarray(finished).sum() >= 8


def test_draw_checks_count_a_wrong_draw(env):
    """The check is not blind: actions moved off the legal ones are counted."""
    auto = wrappers.AutoReset(env)

    @jax.jit
    def checks(key):
        states, ts = wrappers.batch_reset(auto, key, 8)
        masks = ts.observation.action_mask
        wrong = jnp.argmin(masks, axis=-1).astype(jnp.int32)  # an illegal action of each row
        illegal = wrappers.step_many(auto, states, wrong)[1].extras["illegal"]
        stale = jnp.roll(masks, 1, axis=0)
        return (wrappers.draw_checks(auto, states, masks, wrong, illegal),
                wrappers.draw_checks(auto, states, stale, wrong, illegal))

    wrong, stale = checks(jax.random.key(0))
    assert int(wrong["drawn_not_in_mask"]) == 8 and int(wrong["env_illegal_in_mask"]) == 0
    assert int(wrong["mask_not_fresh"]) == 0 and int(stale["mask_not_fresh"]) > 0
