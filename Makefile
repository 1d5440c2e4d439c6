# bdq-control. The two commands a new user needs: `make demo` and `make test`.
# Everything runs inside a local virtual environment made here (.venv).
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
BDQ := $(VENV)/bin/bdq
CONFIG ?= configs/paper.toml
STAMP := $(VENV)/.installed

.PHONY: all venv dev lint codegen codegen-check build test test-fast demo bench bench-deps bench-tick bench-quick bench-sim bench-plants sweeps sweeps-quick sweeps-mujoco firmware wcet fixtures fuzz hardening-findings clean

all: build

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# The developer tools (ruff, mypy, pre-commit: the `dev` extra); `pre-commit install` once
# to run ruff, codegen-check and test-fast before every commit (.pre-commit-config.yaml).
DEV_STAMP := $(VENV)/.installed-dev
$(DEV_STAMP): $(STAMP)
	$(VENV)/bin/pip install --quiet -e '.[test,dev]'
	touch $(DEV_STAMP)

dev: $(DEV_STAMP)

# Lint and format the whole tree (ruff: pyproject.toml [tool.ruff]), types on codegen/ (mypy).
LINT_PATHS := .
lint: $(DEV_STAMP)
	$(VENV)/bin/ruff check $(LINT_PATHS)
	$(VENV)/bin/ruff format --check $(LINT_PATHS)
	$(VENV)/bin/mypy

# Regenerate generated/ from the config (CasADi + Jinja). Byte-reproducible.
codegen: $(STAMP)
	$(BDQ) codegen --config $(CONFIG) --out generated

# Regenerate into a temporary folder and fail on any byte of difference from generated/.
codegen-check: $(STAMP)
	@tmp=$$(mktemp -d); trap 'rm -rf $$tmp' EXIT; \
	$(BDQ) codegen --config $(CONFIG) --out $$tmp >/dev/null && \
	diff -r generated $$tmp && echo "codegen-check: generated/ is up to date"

# The cffi extension over generated/ (the simulation and tests call this C).
build: $(STAMP)
	$(PY) -m sim.build_ffi

# test regenerates into a temporary folder and compares (codegen-check) instead of overwriting
# generated/, so a stale generated/ fails here rather than being silently refreshed.
test: codegen-check build bench-deps
	$(PY) -m pytest -q

# The fast tier (a few minutes): Python + the cffi build, no cross toolchain, no C++ module
# builds, no closed-loop scenario runs, no network. Markers: pyproject.toml [tool.pytest].
test-fast: build
	$(PY) -m pytest -q -m "not toolchain and not slow and not network"

demo: codegen build
	$(BDQ) demo --out out/demo

# Install step of the benchmark's peers (DAQP sources from its PyPI sdist, qpOASES and HPIPM
# wheels, into .cache/peers; cached, so a second run does nothing). Tests that need them skip
# with this instruction when they are absent; .ci/run runs it.
bench-deps: $(STAMP)
	$(PY) -m bench.peers --deps

bench: build bench-deps
	$(BDQ) bench

# A smoke run of the benchmark (~1 min): a few QPs per solver, no timing claims.
bench-quick: build bench-deps
	$(BDQ) bench --quick

# The controller's tick and position update on the emulated Cortex-M7 (float and double), the current generated C
# and the baseline commit's (bench/cli.py TICK_BASELINE_REV) side by side on the same inputs:
# out/bench/tick.json (a few minutes; `make bench` includes it in RESULTS.md).
bench-tick: build
	$(BDQ) bench --tick-only

# Simulation speed (plant step, log append, realtime factor of `bdq sim flips` for the Python,
# C and MuJoCo plants, per-part split): out/bench/sim_speed.json. Wall-clock figures live here,
# never in tests.
bench-sim: build
	$(PY) -m bench.sim_speed

# Built-in plant vs MuJoCo (no contact; 1 m and 2 m impacts): out/bench/plant_compare.{md,json,png}
bench-plants: build
	$(PY) -m bench.plant_compare
# The shipped sweeps on an embedded Dask LocalCluster (one worker per core):
# out/sweeps/{envelope,mismatch,hit-1m,hit-1m-friction,flip-regime,flip-regime-heavy}/report.md. Resumable: rerun to finish an interrupted one.
# Their quick tier (108 + 90 runs, ~10 min on 2 cores): out/sweeps/{envelope,mismatch}-quick/.
sweeps-quick: build
	$(BDQ) sweep sweeps/envelope-quick.toml --out out/sweeps/envelope-quick
	$(BDQ) sweep sweeps/mismatch-quick.toml --out out/sweeps/mismatch-quick

sweeps: build
	$(BDQ) sweep sweeps/envelope.toml --out out/sweeps/envelope
	$(BDQ) sweep sweeps/mismatch.toml --out out/sweeps/mismatch
	$(BDQ) sweep sweeps/hit-1m.toml --out out/sweeps/hit-1m
	$(BDQ) sweep sweeps/hit-1m-friction.toml --out out/sweeps/hit-1m-friction
	$(BDQ) sweep sweeps/flip-regime.toml --out out/sweeps/flip-regime
	$(BDQ) sweep sweeps/flip-regime-heavy.toml --out out/sweeps/flip-regime-heavy

# The impact grid where MuJoCo and the built-in contact model could differ, on both plants
# (120 + 240 runs on 1 worker each), and the flip regime on MuJoCo (24 runs):
# out/sweeps/{envelope-mujoco,envelope-mujoco-builtin,flip-regime-mujoco}/report.md.
sweeps-mujoco: build
	$(BDQ) sweep sweeps/envelope-mujoco.toml --out out/sweeps/envelope-mujoco --workers 1
	$(BDQ) sweep sweeps/envelope-mujoco-builtin.toml --out out/sweeps/envelope-mujoco-builtin --workers 1
	$(BDQ) sweep sweeps/flip-regime-mujoco.toml --out out/sweeps/flip-regime-mujoco --workers 1

firmware: $(STAMP)
	$(PY) -m firmware_shim.build firmware

wcet: build
	$(PY) -m firmware_shim.build wcet

# libFuzzer + ASan + UBSan over tick sequences and components, double and float (tests/fuzz/):
# FUZZ_SECONDS per harness binary (4 of them, one after the other; the tick-sequence harness
# FUZZ_STEP_SECONDS if set), then coverage of generated/ -> out/fuzz/campaign.json.
# Needs clang and libclang-rt-14-dev (.ci/run installs them). `make test` runs a 40 s campaign.
FUZZ_SECONDS ?= 300
FUZZ_STEP_SECONDS ?=
fuzz: $(STAMP)
	$(PY) -m tests.fuzz.build campaign $(FUZZ_SECONDS) $(FUZZ_STEP_SECONDS)

# The hardening findings replayed (controller, PX4 module, closed loop, CLI): every row asserted,
# written to out/hardening/{findings,cli_failures}.md (README "Hardening" quotes them). Run after
# `make fuzz` to include the campaign's numbers.
hardening-findings: build
	$(PY) -m pytest -q tests/test_hardening_findings.py

# Regenerate the small recorded-input fixtures the M7 cost tests replay.
fixtures: build
	$(PY) -m firmware_shim.build fixtures

clean:
	rm -rf build out sim/_bdq_ffi* sim/_bdq_plant*
