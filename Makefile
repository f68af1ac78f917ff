# reconfig: one command each for set-up, tests, demo, lint and benchmarks.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

.PHONY: install system-deps test demo lint bench figures suites clean

# System parts (venv, EGL/OSMesa, Chromium): installed with apt-get where possible, else reported.
# `make install` always checks them; `make test`/`make demo` do when they create .venv.
system-deps:
	@PY=$(PY) tools/system-deps.sh install

$(BIN)/reconfig: pyproject.toml
	$(if $(filter install system-deps,$(MAKECMDGOALS)),,@PY=$(PY) tools/system-deps.sh install)
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"
	@touch $@

install: system-deps $(BIN)/reconfig

test: $(BIN)/reconfig
	$(BIN)/python -m pytest -n 2 tests

demo: $(BIN)/reconfig
	$(BIN)/python -m reconfig.demo --out out/demo

lint: $(BIN)/reconfig
	$(BIN)/ruff check reconfig envs train tests experiments

bench: $(BIN)/reconfig
	$(BIN)/python experiments/bench_env.py
	$(BIN)/python experiments/bench_planners.py
	$(BIN)/python experiments/bench_physics.py

figures: $(BIN)/reconfig
	$(BIN)/python -m experiments.figures --out docs/figures

suites: $(BIN)/reconfig
	$(BIN)/reconfig suite make-all --dir experiments/suites

clean:
	rm -rf out build *.egg-info
