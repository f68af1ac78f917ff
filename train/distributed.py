"""Several hosts: ``jax.distributed.initialize`` when a multi-process launch is detected.

Recognised launches (the usual environment variables):

- explicit: ``JAX_COORDINATOR_ADDRESS`` (host:port of process 0), ``JAX_NUM_PROCESSES``,
  ``JAX_PROCESS_ID``;
- SLURM (``SLURM_NTASKS`` > 1) and Open MPI (``OMPI_COMM_WORLD_SIZE`` > 1), which JAX's own
  cluster detection reads when ``initialize()`` is called without arguments.

After initialisation ``jax.devices()`` lists the devices of every process, so the mesh of
``train.sharding`` spans the cluster. Only process 0 prints and writes logs; orbax checkpoints
are saved collectively (every process takes part, the primary host, process 0, writes the files).
"""

from __future__ import annotations

import os

import jax

_initialized = False


def multi_process_launch(environ=os.environ) -> bool:
    """True when the environment describes a launch of more than one process."""
    if environ.get("JAX_COORDINATOR_ADDRESS"):
        return True
    for var in ("SLURM_NTASKS", "OMPI_COMM_WORLD_SIZE"):
        if int(environ.get(var, "1") or 1) > 1:
            return True
    return False


def initialize_from_environment(environ=os.environ) -> bool:
    """Initialise JAX's distributed runtime once if this is a multi-process launch; returns
    whether it is initialised."""
    global _initialized
    if _initialized:
        return True
    if not multi_process_launch(environ):
        return False
    if environ.get("JAX_COORDINATOR_ADDRESS"):
        jax.distributed.initialize(
            coordinator_address=environ["JAX_COORDINATOR_ADDRESS"],
            num_processes=int(environ.get("JAX_NUM_PROCESSES", "1")),
            process_id=int(environ.get("JAX_PROCESS_ID", "0")),
        )
    else:
        jax.distributed.initialize()  # SLURM / Open MPI cluster auto-detection
    _initialized = True
    return True


def is_main_process() -> bool:
    """Process 0 of a multi-host run (always True on one host)."""
    return jax.process_index() == 0
