"""Test session set-up and the system parts some tests need.

MuJoCo fixes its GL back end when first imported, and test modules import it while they are
collected, so the back end that renders here (EGL, else OSMesa) is chosen now, in a child
process (``reconfig.view.gl``), and passed on to pytest-xdist workers through the environment.
Tests that need a part this machine lacks (GL, OSMesa, Chromium) skip with the reason, or
fail where ``RECONFIG_REQUIRE_SYSTEM_DEPS`` is set (CI, which installs them all).

Many tests compile the same JAX programs (the tiny training run above all, in-process and in
``reconfig`` subprocesses), so each test process (the session, or each pytest-xdist worker) gets
JAX's persistent compilation cache in a new, empty folder of its own, removed when it ends: a
program is compiled once per process and its CLI children instead of once per test, and nothing
outlives the session (a clean clone starts cold, as CI does).

Test programs are tiny and most of the suite's CPU time is XLA compiling them, so the tests ask
XLA's CPU back end for no LLVM optimisation (``TEST_XLA_FLAGS``): about a third less CPU time in
the training tests, whose programs run only a few steps.
"""

import functools
import os
import shutil
import sys
import tempfile

import pytest

from reconfig.view import gl

#: Set by the session (here) when no headless back end renders: why not.
GL_UNAVAILABLE_ENV = "RECONFIG_GL_UNAVAILABLE"
REQUIRE_ENV = "RECONFIG_REQUIRE_SYSTEM_DEPS"

if gl.PROBED_ENV not in os.environ and GL_UNAVAILABLE_ENV not in os.environ:
    _backend, _failures = gl.choose()
    if _backend is None:
        os.environ[GL_UNAVAILABLE_ENV] = gl.explain(_failures)
    else:
        os.environ.update({"MUJOCO_GL": _backend, "PYOPENGL_PLATFORM": _backend, gl.PROBED_ENV: _backend})

#: XLA flags for every test process and its subprocesses: compile fast, the programs are tiny.
TEST_XLA_FLAGS = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
if TEST_XLA_FLAGS not in os.environ.get("XLA_FLAGS", ""):  # before jax starts its back end
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {TEST_XLA_FLAGS}".strip()

#: The test process whose compilation cache JAX_COMPILATION_CACHE_DIR is (xdist workers inherit it).
CACHE_OWNER_ENV = "RECONFIG_TEST_JAX_CACHE_OWNER"


def _private_compilation_cache() -> str | None:
    """A new persistent compilation cache for this test process (its folder); its subprocesses
    inherit it. One per process: JAX writes entries in place, so two workers sharing one could read
    a partial one."""
    owner = os.environ.get("PYTEST_XDIST_WORKER", f"pid {os.getpid()}")
    if os.environ.get(CACHE_OWNER_ENV) == owner:
        return None
    folder = tempfile.mkdtemp(prefix="reconfig-test-jax-cache-")
    settings = {"jax_compilation_cache_dir": folder, "jax_persistent_cache_min_compile_time_secs": 0}
    os.environ.update({name.upper(): str(value) for name, value in settings.items()} | {CACHE_OWNER_ENV: owner})
    if "jax" in sys.modules:  # imported before this file: its config read the environment already
        for name, value in settings.items():
            sys.modules["jax"].config.update(name, value)
    return folder


_CACHE_FOLDER = _private_compilation_cache()


def pytest_unconfigure(config):
    # here, not atexit: pytest-xdist workers end without running atexit handlers
    if _CACHE_FOLDER is not None:
        shutil.rmtree(_CACHE_FOLDER, ignore_errors=True)


def missing_part(reason: str):
    """Skip the test for a system part this machine lacks (fail under RECONFIG_REQUIRE_SYSTEM_DEPS)."""
    message = f"{reason} (make install adds it where it can: tools/system-deps.sh)"
    if os.environ.get(REQUIRE_ENV):
        pytest.fail(message)
    pytest.skip(message)


@pytest.fixture()
def gl_backend() -> str:
    """The MuJoCo back end this session renders with; skips when none works here."""
    if GL_UNAVAILABLE_ENV in os.environ:
        missing_part(os.environ[GL_UNAVAILABLE_ENV])
    return os.environ["MUJOCO_GL"]


@functools.cache
def _osmesa_failure() -> str | None:
    return gl.probe("osmesa")


@pytest.fixture()
def osmesa() -> None:
    """Skips unless OSMesa renders here."""
    reason = _osmesa_failure()
    if reason is not None:
        missing_part(gl.explain({"osmesa": reason}))


@pytest.fixture(scope="session")
def chromium_path() -> str:
    """Debian's Chromium; skips when it is not installed."""
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        missing_part("Chromium is not installed (Debian/Ubuntu package: chromium)")
    return path
