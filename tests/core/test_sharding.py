"""Data parallelism on 4 forced CPU devices: a sharded training chunk equals the unsharded one.

XLA_FLAGS must be set before jax initialises, so the comparison runs in a subprocess
(tests/core/sharding_check.py). The sharded MJX validation batch is checked in
tests/physics/test_physics_mjx.py, against that file's unsharded MJX run.
"""

from pathlib import Path

import pytest
from four_devices import run_on_four_devices

from train import distributed, sharding


def test_sharded_chunk_matches_unsharded():
    out = run_on_four_devices(Path(__file__).parent / "sharding_check.py", "a2c")
    assert out["devices"] == 4 and out["update_norm"] > 0
    for mode in ("seeds", "envs"):
        r = out[mode]
        assert r["obs_shards"] == 4, r  # the env batch really is split over the 4 devices
        assert r["env_states_equal"], r  # same rollouts, step for step
        assert r["relative_update_diff"] < 1e-2, r


def test_mode_choice_and_errors():
    assert sharding.choose_mode("auto", 8, 32, 4) == "seeds"
    assert sharding.choose_mode("auto", 1, 32, 4) == "envs"
    assert sharding.choose_mode("auto", 3, 5, 1) == "none"
    with pytest.raises(ValueError, match="algo.num_envs: 30 does not divide over 4"):
        sharding.choose_mode("envs", 1, 30, 4)
    with pytest.raises(ValueError, match="train.shard"):
        sharding.choose_mode("diagonal", 1, 32, 4)
    with pytest.raises(ValueError, match="train.devices"):
        sharding.data_mesh(64)


def test_multi_process_launch_detection():
    assert not distributed.multi_process_launch({})
    assert not distributed.multi_process_launch({"SLURM_NTASKS": "1"})
    assert distributed.multi_process_launch({"SLURM_NTASKS": "4"})
    assert distributed.multi_process_launch({"JAX_COORDINATOR_ADDRESS": "10.0.0.1:1234"})
    assert not distributed.initialize_from_environment({})
    assert distributed.is_main_process()
