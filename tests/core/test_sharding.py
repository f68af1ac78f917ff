"""Data parallelism on 4 forced CPU devices: a sharded training chunk equals the unsharded one.

XLA_FLAGS must be set before jax initialises, so the comparison runs in a subprocess
(tests/core/sharding_check.py).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from train import distributed, sharding

HERE = Path(__file__).parent


def run_on_four_devices(script: str, *args: str) -> dict:
    # PYTHONPATH: the script imports this checkout's packages, not those of another install
    path = os.pathsep.join([str(HERE.parents[1]), *filter(None, [os.environ.get("PYTHONPATH")])])
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "JAX_PLATFORMS": "cpu",
           "PYTHONPATH": path}
    # A guard against hangs only: on a quiet 2-core machine the file takes about 2.5 min; at load
    # average 19 (seven jobs at once) it took just over 900 s, so the guard is far above that.
    proc = subprocess.run([sys.executable, str(HERE / script), *args], capture_output=True, text=True, env=env,
                          timeout=2400)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_sharded_chunk_matches_unsharded():
    out = run_on_four_devices("sharding_check.py", "a2c")
    assert out["devices"] == 4 and out["update_norm"] > 0
    for mode in ("seeds", "envs"):
        r = out[mode]
        assert r["obs_shards"] == 4, r  # the env batch really is split over the 4 devices
        assert r["env_states_equal"], r  # same rollouts, step for step
        assert r["relative_update_diff"] < 1e-2, r


def test_sharded_validation_batch_gives_the_same_verdicts():
    out = run_on_four_devices("sharding_validate_check.py")
    assert out["rows"] == out["size"] == 6  # padding to 8 rows is dropped again
    assert out["same_verdicts"] and out["max_metric_diff"] < 1e-4, out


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
