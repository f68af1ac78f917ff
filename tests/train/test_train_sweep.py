"""Sweeps and large batches as one program: a sweep member equals the plain run of its values,
microbatched gradients equal the whole batch's, bad sweeps are config errors."""

import json

import chex
import jax
import numpy as np
import optax
import pytest
from train_helpers import tiny_config, tiny_suite

from train import a2c, algorithms, hyper, loop, networks
from train.checkpoint import load_policy
from train.config import ConfigError, replace
from train.grads import mean_grad
from train.rollout import collect
from train.trainer import flat


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    return tiny_suite(tmp_path_factory.mktemp("suite"))


def test_sweep_members_equal_plain_runs_of_their_values(suite, tmp_path):
    """One program over (member, seed) lanes gives each member the result of the plain run."""
    lrs = [1e-3, 3e-2]
    config = tiny_config(suite, tmp_path, algo={"name": "a2c"}, train={"sweep": {"algo.lr_actor": lrs}})
    assert [m["lr_actor"] for m in hyper.members(config)] == lrs
    trainer = algorithms.make_train(config)
    keys = jax.random.split(jax.random.PRNGKey(0), 1)
    swept, _ = jax.jit(jax.vmap(trainer))(np.repeat(keys, 2, axis=0), hyper.lanes(config))
    for m, lr in enumerate(lrs):
        plain_config = replace(config, algo={"lr_actor": lr}, train={"sweep": {}})
        plain, _ = jax.jit(jax.vmap(algorithms.make_train(plain_config)))(keys)
        chex.assert_trees_all_close(jax.tree.map(lambda x, m=m: x[m], swept.params),
                                    jax.tree.map(lambda x: x[0], plain.params), rtol=1e-5, atol=1e-7)
    leaves = jax.tree.leaves(swept.params)
    assert any(not np.allclose(x[0], x[1]) for x in leaves)  # the learning rate mattered


def test_a_one_member_sweep_is_the_plain_run_bit_for_bit(suite, tmp_path):
    plain = tiny_config(suite, tmp_path, algo={"name": "a2c"})
    one = replace(plain, train={"sweep": {"algo.lr_actor": [plain.algo.lr_actor]}})
    loop.run(plain, out=tmp_path / "plain", print_fn=lambda *_: None)
    lines = []
    loop.run(one, out=tmp_path / "one", print_fn=lines.append)
    chex.assert_trees_all_equal(load_policy(tmp_path / "plain")[1], load_policy(tmp_path / "one")[1])
    assert any("<- best" in line for line in lines)
    assert (tmp_path / "one" / "sweep.json").is_file()


def test_run_reports_every_member_and_checkpoints_the_best(suite, tmp_path):
    config = tiny_config(suite, tmp_path, algo={"name": "a2c"},
                         train={"num_seeds": 2, "sweep": {"algo.ent_coef": [0.0, 0.05], "algo.lr_actor": [1e-3, 1e-2]}})
    lines = []
    loop.run(config, out=tmp_path, print_fn=lines.append)

    records = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert len(records[-1]["members"]) == 4 and len(records[-1]["lanes"]["mean_return"]) == 8
    sweep = json.loads((tmp_path / "sweep.json").read_text())
    assert [m["member"] for m in sweep["members"]][1] == "ent_coef=0,lr_actor=0.01"
    assert 0 <= sweep["best"] < 4
    assert sum("<- best" in line for line in lines) == 1


def test_member_metrics_and_best_member():
    info = {"success_rate": np.array([0.0, 1.0, 0.5, 0.5]), "mean_return": np.array([1.0, np.nan, 2.0, 3.0])}
    members = loop.member_metrics(info, 2)
    assert members[0] == {"success_rate": 0.5, "mean_return": 1.0}
    assert loop.best_member(members) == 1  # same success, higher return


@pytest.mark.parametrize("sweep, message", [
    ({"algo.num_envs": [4, 8]}, "not sweepable"),
    ({"algo.lr_actor": []}, "non-empty list"),
    ({"algo.lr_actor": [1e-3, float("nan")]}, "finite number"),
    ({"algo.lr_actor": 1e-3}, "non-empty list"),
])
def test_bad_sweeps_are_config_errors(suite, tmp_path, sweep, message):
    with pytest.raises(ConfigError, match=message):
        tiny_config(suite, tmp_path, train={"sweep": sweep})


def test_microbatched_gradient_equals_the_whole_batch(suite, tmp_path):
    config = tiny_config(suite, tmp_path, algo={"name": "a2c", "num_envs": 8, "num_steps": 4})
    trainer = algorithms.make_train(config)
    runner = trainer.init(jax.random.PRNGKey(0), trainer.env, trainer.expert)

    ac_apply = networks.make_actor_critic(config.network, networks.env_spec(trainer.env)).apply
    _, traj = collect(trainer.env, ac_apply, None, runner.params, runner.env_state, runner.obs, runner.stats,
                      jax.random.PRNGKey(1), 4)
    batch = flat({"obs": traj["obs"], "action": traj["action"], "advantage": traj["reward"],
                        "target": traj["reward"]})
    whole = jax.grad(a2c.loss, has_aux=True)(runner.params, ac_apply, batch, ent_coef=0.01, vf_coef=0.5)
    micro = mean_grad(lambda p, b: a2c.loss(p, ac_apply, b, ent_coef=0.01, vf_coef=0.5), runner.params, batch, 8)
    chex.assert_trees_all_close(whole, micro, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="does not divide"):
        mean_grad(lambda p, b: a2c.loss(p, ac_apply, b, ent_coef=0.01, vf_coef=0.5), runner.params, batch, 5)


def test_microbatch_size_must_divide_the_gradient_batch(suite, tmp_path):
    with pytest.raises(ConfigError, match="algo.microbatch_size"):
        tiny_config(suite, tmp_path, algo={"name": "ppo", "microbatch_size": 3})
    tiny_config(suite, tmp_path, algo={"name": "ppo", "microbatch_size": 4})  # 16 steps / 2 minibatches


def test_microbatched_discriminator_step_equals_the_whole_batch(suite, tmp_path):
    from train import bc, gail
    from train.networks import make_discriminator

    config = tiny_config(suite, tmp_path, algo={"name": "gail", "num_envs": 8, "num_steps": 2, "microbatch_size": 4})
    trainer = algorithms.make_train(config)
    disc_init, disc_apply = make_discriminator(config.network, networks.env_spec(trainer.env))
    expert = bc.sample(trainer.expert, jax.random.PRNGKey(1), 16)
    policy = bc.sample(trainer.expert, jax.random.PRNGKey(2), 16)
    params = disc_init(jax.random.PRNGKey(0), jax.tree.map(lambda x: x[0], expert["obs"]), expert["action"][0])
    tx = optax.sgd(0.1)
    whole = gail.update_discriminator(params, tx.init(params), tx, disc_apply, expert, policy)
    micro = gail.update_discriminator(params, tx.init(params), tx, disc_apply, expert, policy, 4)
    chex.assert_trees_all_close(whole[0], micro[0], rtol=1e-5, atol=1e-6)


def test_sweep_values_obey_their_keys_rules(suite, tmp_path):
    with pytest.raises(ConfigError, match=r"train.sweep.algo.lr_actor\[1\]: must be > 0"):
        tiny_config(suite, tmp_path, train={"sweep": {"algo.lr_actor": [1e-3, 0.0]}})
    with pytest.raises(ConfigError, match=r"train.sweep.algo.gamma\[0\]: must be within \[0, 1\]"):
        tiny_config(suite, tmp_path, train={"sweep": {"algo.gamma": [1.5]}})
