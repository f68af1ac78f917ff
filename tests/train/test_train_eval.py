"""Suite evaluation helpers against the NumPy rules."""

import jax.numpy as jnp
import numpy as np
import pytest

from reconfig.core import generate, rules
from train.evaluate import revisit_mask, reward_curve, summary


@pytest.mark.parametrize("roll", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_revisit_mask_blocks_exactly_the_moves_back_to_a_seen_configuration(roll, seed):
    """History: the present, three successors, a two-move configuration and an unseen slot; every
    legal move is blocked exactly when the NumPy rules say it lands on a seen entry."""
    task = generate.scrambled_task(6, 8, 3 + seed, roll_actions=roll).task
    state = rules.State.of(task)
    legal = np.argwhere(rules.legal_mask(task, state))
    rng = np.random.default_rng(seed)
    after = [rules.apply(task, state, legal[k]) for k in rng.choice(len(legal), 3, replace=False)]
    later = rules.apply(task, after[0], np.argwhere(rules.legal_mask(task, after[0]))[0])
    history = [state, *after, later, after[1]]
    seen = jnp.array([True, True, True, True, True, False])
    mask = np.asarray(revisit_mask(jnp.asarray(state.positions, jnp.int32), jnp.asarray(state.rotations, jnp.int32),
                                   jnp.asarray(np.stack([h.positions for h in history]), jnp.int32),
                                   jnp.asarray(np.stack([h.rotations for h in history]), jnp.int32), seen,
                                   task.n_rolls))
    seen_keys = {(h.positions.tobytes(), h.rotations.tobytes()) for h, s in zip(history, seen) if s}
    blocked = 0
    for action in legal:
        nxt = rules.apply(task, state, action)
        again = (nxt.positions.tobytes(), nxt.rotations.tobytes()) in seen_keys
        assert mask[rules.flat_index(task, action)] == (not again)
        blocked += again
    assert blocked >= 3


def test_summary_and_reward_curve():
    result = {
        "solved": np.array([True, False, True]), "moves": np.array([2, 4, 3]),
        "active": np.array([[1, 1, 0, 0], [1, 1, 1, 1], [1, 1, 1, 0]], bool),
        "rewards": np.array([[-0.5, 1.0, 0, 0], [-1, -1, -1, -1], [-0.5, -0.25, 1.0, 0]]),
    }
    s = summary(result, [2, None, 2])
    assert s["success_rate"] == pytest.approx(2 / 3)
    assert s["mean_moves"] == pytest.approx(2.5)
    assert s["gap"] == pytest.approx(2.5 / 2 - 1)
    np.testing.assert_allclose(reward_curve(result), [(-0.5 - 1 - 0.5) / 3, (1 - 1 - 0.25) / 3, 0.0, -1.0])


def test_expert_file_gives_legal_observed_pairs(tmp_path):
    from train_helpers import tiny_config, tiny_suite

    from reconfig.commands.experts import build_experts
    from reconfig.core.experts import save_experts
    from reconfig.core.task import load_suite
    from train.data import make_env, make_expert

    suite = tiny_suite(tmp_path)
    name, entries = load_suite(suite)
    data = build_experts(name, entries, "astar")
    save_experts(data, tmp_path / "experts.npz")
    config = tiny_config(suite, tmp_path / "run", imitation={"kind": "bc", "expert": str(tmp_path / "experts.npz")})
    expert = make_expert(config, make_env(config))
    actions = np.asarray(expert["action"])
    assert actions.shape == (data.n_steps,)
    mask = np.asarray(expert["obs"].action_mask)
    assert mask[np.arange(actions.size), actions].all()
