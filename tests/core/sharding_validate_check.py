"""Run by tests/core/test_sharding.py with 4 forced host devices: MJX validation of a small batch,
sharded over the 4 devices and not, gives the same verdicts. Prints one JSON object."""

import dataclasses
import json

import numpy as np

from reconfig.arm import handling
from reconfig.core import generate, sharding
from reconfig.physics import batch as physics_batch
from reconfig.physics import validate_mjx


def main() -> None:
    entry = generate.scrambled_task(1, 6, 2)
    motion = handling.execute_plan(entry.task, entry.reference_plan)
    # the first 40 steps of 6 stretches (MJX compiles slowly on a CPU); padded to 8 over 4 devices
    trajectories = [dataclasses.replace(t, q=t.q[:40], clearance_mask=t.clearance_mask[:40])
                    for t in physics_batch.trajectories_from_motion(motion)[:6]]
    batch = physics_batch.make_batch(trajectories, n_steps=40)
    plain = validate_mjx.reduce(batch)
    split = validate_mjx.reduce(batch, sharding.data_mesh(4))
    verdicts = [v.passed for v in validate_mjx.validate(batch)]
    sharded = [v.passed for v in validate_mjx.validate(batch, sharding.data_mesh(4))]
    diff = max(float(np.max(np.abs(plain[k].astype(float) - split[k].astype(float)))) for k in plain)
    print(json.dumps({"size": len(trajectories), "same_verdicts": verdicts == sharded,
                      "max_metric_diff": diff, "rows": len(next(iter(split.values())))}))


if __name__ == "__main__":
    main()
