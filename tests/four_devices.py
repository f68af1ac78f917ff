"""Run a check script in a subprocess with 4 forced CPU devices (XLA_FLAGS must be set before jax
starts); the script prints one JSON object as its last line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

TESTS = Path(__file__).parent


def run_on_four_devices(script: Path, *args: str) -> dict:
    """The JSON object ``script`` printed last, run with this checkout's packages and tests/ importable."""
    # PYTHONPATH: the script imports this checkout's packages, not those of another install
    path = os.pathsep.join([str(TESTS.parent), str(TESTS), *filter(None, [os.environ.get("PYTHONPATH")])])
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=4".strip()
    env = {**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu",
           "PYTHONPATH": path}
    # A guard against hangs only: on a quiet 2-core machine the slowest script takes about 2 min; at
    # load average 19 (seven jobs at once) one took just over 900 s, so the guard is far above that.
    proc = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, env=env,
                          timeout=2400)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])
