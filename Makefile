# bdq-control. The two commands a new user needs: `make demo` and `make test`.
# Everything runs inside a local virtual environment made here (.venv).
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
BDQ := $(VENV)/bin/bdq
CONFIG ?= configs/paper.toml
STAMP := $(VENV)/.installed

.PHONY: all venv codegen codegen-check build test demo bench bench-deps bench-quick bench-sim firmware wcet fixtures clean

all: build

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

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
test: codegen-check build
	$(PY) -m pytest -q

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

# Simulation speed (plant step, log append, realtime factor of `bdq sim flips`):
# out/bench/sim_speed.json. Wall-clock figures live here, never in tests.
bench-sim: build
	$(PY) -m bench.sim_speed

firmware: $(STAMP)
	$(PY) -m firmware_shim.build firmware

wcet: build
	$(PY) -m firmware_shim.build wcet

# Regenerate the small recorded-input fixtures the M7 cost tests replay.
fixtures: build
	$(PY) -m firmware_shim.build fixtures

clean:
	rm -rf build out sim/_bdq_ffi*
