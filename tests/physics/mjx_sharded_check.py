"""Run by tests/physics/test_physics_mjx.py in a subprocess with 4 forced host devices (XLA_FLAGS
must be set before jax starts): MJX validation of that file's batch, split over the 4 devices.

Prints one JSON object: the folded metrics (B,) as lists.
"""

import json

import numpy as np
from test_physics_mjx import mjx_batch

from reconfig.core import sharding
from reconfig.physics import validate_mjx


def main() -> None:
    split = validate_mjx.reduce(mjx_batch(), sharding.data_mesh(4))
    print(json.dumps({k: np.asarray(v).tolist() for k, v in split.items()}))


if __name__ == "__main__":
    main()
