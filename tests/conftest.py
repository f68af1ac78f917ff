"""Test session set-up and the system parts some tests need.

MuJoCo fixes its GL back end when first imported, and test modules import it while they are
collected, so the back end that renders here (EGL, else OSMesa) is chosen now, in a child
process (``reconfig.view.gl``), and passed on to pytest-xdist workers through the environment.
Tests that need a part this machine lacks (GL, OSMesa, Chromium) skip with the reason, or
fail where ``RECONFIG_REQUIRE_SYSTEM_DEPS`` is set (CI, which installs them all).
"""

import functools
import os
import shutil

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
