"""The ecosystem adapters, each run by its library's own code: Brax's training wrappers,
Jumanji's env checks and wrappers, gymnax's auto-resetting step under vmap over parameters,
Gymnasium's env checker and a vector env driven like any Gymnasium one."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from train_helpers import tiny_suite

import envs
from envs.wrappers import pick_legal


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    suite = tiny_suite(tmp_path_factory.mktemp("suite"))
    return envs.from_suite(suite, params=envs.EnvParams(max_steps=6))


def _legal(key, mask):
    return pick_legal(jax.random.uniform(key), mask)


def test_brax_training_wrappers_run_the_env(env):
    pytest.importorskip("brax")
    from brax.envs.wrappers.training import AutoResetWrapper, EpisodeWrapper, VmapWrapper

    from envs.adapters.brax import BraxEnv

    base = BraxEnv(env)
    assert base.action_size == env.num_actions and base.observation_size["action_mask"] == (env.num_actions,)
    wrapped = AutoResetWrapper(EpisodeWrapper(VmapWrapper(base), episode_length=4, action_repeat=1))
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 3))
    first_obs = state.obs
    step = jax.jit(wrapped.step)

    def act(key, state):
        return jax.vmap(_legal)(jax.random.split(key, 3), state.obs["action_mask"])

    dones = []
    for k in jax.random.split(jax.random.PRNGKey(1), 8):
        state = step(state, act(k, state))
        dones.append(np.asarray(state.done))
        assert np.all(np.asarray(state.metrics["illegal"]) == 0)  # legal moves from the mask in obs
    dones = np.stack(dones)
    assert dones[3].all()  # EpisodeWrapper's limit of 4 steps
    assert np.all(np.asarray(state.info["steps"]) <= 4)
    # Brax's AutoResetWrapper restores each lane's first observation after an episode ends
    state = step(state, act(jax.random.PRNGKey(2), state))
    ended = np.asarray(state.done).astype(bool)
    for lane in np.flatnonzero(ended):
        np.testing.assert_array_equal(np.asarray(state.obs["positions"][lane]), np.asarray(first_obs["positions"][lane]))


def test_jumanji_env_checks_and_wrappers(env):
    pytest.importorskip("jumanji")
    from jumanji.testing.env_not_smoke import check_env_does_not_smoke, check_env_specs_does_not_smoke
    from jumanji.wrappers import VmapAutoResetWrapper

    from envs.adapters.jumanji import JumanjiEnv

    jenv = JumanjiEnv(env)
    check_env_specs_does_not_smoke(jenv)
    check_env_does_not_smoke(jenv)  # random actions, every observation validated against the spec
    check_env_does_not_smoke(jenv, select_action=lambda key, obs: _legal(key, obs.action_mask))
    state, ts = jenv.reset(jax.random.PRNGKey(0))
    jenv.observation_spec.validate(ts.observation)
    batched = VmapAutoResetWrapper(jenv)
    state, ts = jax.jit(batched.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    step = jax.jit(batched.step)
    for k in jax.random.split(jax.random.PRNGKey(1), 7):
        state, ts = step(state, jax.vmap(_legal)(jax.random.split(k, 4), ts.observation.action_mask))
    assert ts.observation.action_mask.shape == (4, env.num_actions)


def test_gymnax_step_auto_resets_and_vmaps_over_params(env):
    pytest.importorskip("gymnax")
    from envs.adapters.gymnax import GymnaxEnv

    genv = GymnaxEnv(env)
    params = genv.default_params
    obs, state = genv.reset(jax.random.PRNGKey(0), params)
    assert genv.observation_space(params).contains(obs)
    assert genv.action_space(params).n == env.num_actions
    ended = False
    for k in jax.random.split(jax.random.PRNGKey(1), 6):
        a = _legal(k, obs.action_mask)
        obs, state, reward, terminated, truncated, info = genv.step(k, state, a, params)
        assert not bool(info["illegal"])
        ended |= bool(terminated | truncated)
    assert ended and "final_observation" in info  # 6 steps: truncated at max_steps_in_episode
    # one compiled step over a batch of parameters (reward weights and episode limits)
    batch = jax.tree.map(lambda x: jnp.stack([x, x]), params)
    batch = batch.replace(max_steps_in_episode=jnp.array([1, 6]),
                          env=batch.env.replace(step_cost=jnp.array([0.0, 0.5])))
    keys = jax.random.split(jax.random.PRNGKey(2), 2)
    obs, state = jax.vmap(genv.reset)(keys, batch)
    actions = jax.vmap(_legal)(keys, obs.action_mask)
    _, _, reward, terminated, truncated, _ = jax.vmap(genv.step)(keys, state, actions, batch)
    assert bool(truncated[0] | terminated[0]) and not bool(truncated[1])
    distance_part = reward + jnp.array([0.0, 0.5])  # same move terms once the step cost is added back
    assert np.isfinite(np.asarray(distance_part)).all()


def test_gymnasium_checker_and_vector_env(env):
    pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    from envs.adapters.gymnasium import GymnasiumEnv, GymnasiumVectorEnv

    single = GymnasiumEnv(env)
    check_env(single, skip_render_check=True)
    obs, info = single.reset(seed=3)
    assert single.observation_space.contains(obs) and set(info) >= {"solved", "distance"}

    vec = GymnasiumVectorEnv(env, num_envs=3)
    obs, info = vec.reset(seed=0)
    assert vec.observation_space.contains(obs)
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(7):
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in obs["action_mask"]])
        assert vec.action_space.contains(actions)
        obs, reward, terminated, truncated, info = vec.step(actions)
        assert vec.observation_space.contains(obs) and reward.shape == (3,)
        assert not info["illegal"].any()
        done = terminated | truncated
        if done.any():
            finished += int(done.sum())
            np.testing.assert_array_equal(info["_final_obs"], done)
    assert finished >= 3  # every env hit max_steps = 6 within 7 steps
    obs_again, _ = vec.reset(seed=0)
    np.testing.assert_array_equal(obs_again["positions"], vec.reset(seed=0)[0]["positions"])


def test_a_factored_env_is_seen_through_the_adapters_in_the_dense_form(env):
    """The adapters give an ``actions = "factored"`` env's observation as the dense env's:
    same shapes (``observation_shapes``) and the same arrays after the same legal steps."""
    pytest.importorskip("gymnax")
    pytest.importorskip("jumanji")
    from envs.adapters import observation_shapes
    from envs.adapters.gymnax import GymnaxEnv
    from envs.adapters.jumanji import JumanjiEnv

    factored_env = env.replace(actions="factored")
    assert observation_shapes(factored_env) == observation_shapes(env)
    pair = [GymnaxEnv(e) for e in (env, factored_env)]
    params = pair[0].default_params
    (obs, state), (fobs, fstate) = (g.reset(jax.random.PRNGKey(0), params) for g in pair)
    for k in jax.random.split(jax.random.PRNGKey(1), 4):
        jax.tree.map(np.testing.assert_array_equal, fobs, obs)
        a = _legal(k, obs.action_mask)
        obs, state, *_ = pair[0].step(k, state, a, params)
        fobs, fstate, *_ = pair[1].step(k, fstate, a, params)
    JumanjiEnv(factored_env).observation_spec.validate(fobs)
