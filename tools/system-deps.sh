#!/usr/bin/env bash
# System parts that `make install` needs besides Python packages: venv support for the Python
# that builds .venv, Mesa's EGL and OSMesa for headless rendering, and Chromium for the viewer
# test. `install` (the default) adds the missing ones with apt-get where it can (root, apt, a
# network), and otherwise says plainly what is missing and what that costs; it never fails the
# install. `check` only reports, and exits 1 when something is missing (CI uses it).
#   tools/system-deps.sh [install|check]      PY=python3 (the Python that builds .venv)
set -uo pipefail
mode="${1:-install}"
PY="${PY:-python3}"

LDCONFIG="$(command -v ldconfig || echo /sbin/ldconfig)"
has_lib() { "$LDCONFIG" -p 2>/dev/null | grep -q "$1"; }
present() {  # is part $1 on this machine?
  case "$1" in
    venv) "$PY" -c 'import ensurepip' >/dev/null 2>&1 ;;
    EGL) has_lib 'libEGL\.so\.1' && has_lib 'libEGL_mesa\.so\.0\|libEGL_nvidia\.so' ;;
    OpenGL) has_lib 'libGL\.so\.1' ;;
    OSMesa) has_lib 'libOSMesa\.so' ;;
    Chromium) command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 ;;
  esac
}
declare -A package=([venv]=python3-venv [EGL]="libegl1 libegl-mesa0" [OpenGL]=libgl1 [OSMesa]=libosmesa6
                    [Chromium]=chromium)
declare -A lost=([venv]="make install cannot create .venv" [EGL]="no headless rendering with MUJOCO_GL=egl"
                 [OpenGL]="no headless rendering" [OSMesa]="no OSMesa rendering fallback (and its test is skipped)"
                 [Chromium]="the viewer test in a real browser is skipped")
parts=(venv EGL OpenGL OSMesa Chromium)

missing() { local p; for p in "${parts[@]}"; do present "$p" || echo "$p"; done; }
report() {
  local p
  for p in $1; do echo "system-deps: missing $p (Debian/Ubuntu: ${package[$p]}): ${lost[$p]}" >&2; done
}

need="$(missing)"
if [ -z "$need" ]; then
  echo "system-deps: all present (${parts[*]})"
  exit 0
fi
if [ "$mode" = check ]; then
  report "$need"
  exit 1
fi
pkgs="$(for p in $need; do echo "${package[$p]}"; done | tr '\n' ' ')"
if ! command -v apt-get >/dev/null 2>&1; then
  why="no apt-get on this machine: install the equivalents of  $pkgs with its package manager"
elif [ "$(id -u)" != 0 ]; then
  why="not root: run  sudo apt-get install -y $pkgs  and then make install again"
else
  echo "system-deps: installing $pkgs with apt-get"
  if apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs >/dev/null; then
    need="$(missing)"
    if [ -z "$need" ]; then echo "system-deps: all present now"; exit 0; fi
    why="still missing after apt-get install"
  else
    why="apt-get could not install  $pkgs (offline, or no such package here)"
  fi
fi
echo "system-deps: $why" >&2
report "$need"
echo "system-deps: make install goes on; tests that need these parts are skipped, each with its reason" >&2
exit 0
