"""Which MuJoCo offscreen GL back end works on this machine, probed in a child process.

MuJoCo picks its GL back end from ``MUJOCO_GL`` when it is first imported, and a broken GL
set-up can abort the whole process from C. So the default (``egl``) is set before anything
imports mujoco (``set_default``, called by ``reconfig.cli``), and whether a back end can really
render is found out in a separate Python process (``probe``), never in the caller's.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

#: Headless back ends in the order they are tried: EGL (Mesa or a GPU driver), then OSMesa.
HEADLESS = ("egl", "osmesa")
#: Names a back end already probed and working in this environment, so that it is not probed again.
PROBED_ENV = "RECONFIG_GL_PROBED"
#: What to install (Debian/Ubuntu package names) when a back end cannot render.
PACKAGES = {"egl": "libegl1 (and libegl-mesa0 or a GPU driver)", "osmesa": "libosmesa6"}

_PROBE = """
import os, sys
try:
    import mujoco
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><visual><global offwidth="16" offheight="16"/></visual><worldbody/></mujoco>')
    renderer = mujoco.Renderer(model, 16, 16)
    renderer.update_scene(mujoco.MjData(model))
    pixels = renderer.render()
    renderer.close()
    assert pixels.shape == (16, 16, 3)
except BaseException as err:
    text = ' '.join(str(err).split()) or type(err).__name__
    sys.stdout.write(text[:1000])
    sys.stdout.flush()
    os._exit(1)
sys.stdout.flush()
os._exit(0)
"""


def set_default() -> None:
    """Set ``MUJOCO_GL=egl`` unless the user chose a back end; call before mujoco is imported."""
    os.environ.setdefault("MUJOCO_GL", HEADLESS[0])


def probe(backend: str, timeout: float = 60.0) -> str | None:
    """None when MuJoCo can render offscreen with ``backend`` here, else one line saying why.

    Runs in a child process so that a C-level abort cannot take the caller with it."""
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                              timeout=timeout, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return f"the GL probe did not finish in {timeout:.0f} s"
    if proc.returncode == 0:
        return None
    if proc.returncode < 0:
        return f"the GL library killed the process ({signal.Signals(-proc.returncode).name})"
    text = proc.stdout.strip()
    return text.split(". ")[0][:160] if text else f"exit status {proc.returncode}"


def choose(backend: str | None = None) -> tuple[str | None, dict[str, str]]:
    """The first back end that renders: ``backend`` (default ``MUJOCO_GL``, else egl) and, when
    that is egl, OSMesa after it. Returns it (None if none does) and why the others failed."""
    first = backend or os.environ.get("MUJOCO_GL") or HEADLESS[0]
    candidates = HEADLESS if first == HEADLESS[0] else (first,)
    failures: dict[str, str] = {}
    for name in candidates:
        reason = probe(name)
        if reason is None:
            return name, failures
        failures[name] = reason
    return None, failures


def explain(failures: dict[str, str]) -> str:
    """One line naming each back end that failed, why, and the package that provides it."""
    parts = [f"MUJOCO_GL={name}: {reason}" + (f" (install {PACKAGES[name]})" if name in PACKAGES else "")
             for name, reason in failures.items()]
    return "offscreen rendering is not available: " + "; ".join(parts)
