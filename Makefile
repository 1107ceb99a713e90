# quadmanip — the two commands of the README, and helpers.
#   make demo   the main job on the embedded default
#   make test   every check CI runs (.ci/run calls this and nothing else)
SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
CARGO ?= cargo
PYTHON ?= python3
RESULTS ?= results
BIN := target/release/quadmanip
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.deps-stamp

.PHONY: all build demo test fmt clippy cargo-test python pytest bench bench-python toolchain clean

all: build

toolchain:
	@command -v $(CARGO) >/dev/null || { echo "cargo not found: install Rust (rustup) first"; exit 1; }
	@$(CARGO) fmt --version >/dev/null 2>&1 || { echo "rustfmt missing: rustup component add rustfmt"; exit 1; }
	@$(CARGO) clippy --version >/dev/null 2>&1 || { echo "clippy missing: rustup component add clippy"; exit 1; }

build: toolchain
	$(CARGO) build --release --bin quadmanip

demo: build
	@mkdir -p $(RESULTS)
	@echo "== paper scenario (§5), DOB controller, tuned gains, measurement noise on =="
	$(BIN) paper --controller dob --gains tuned --noise on --seed 0 --out $(RESULTS)/paper-dob-tuned
	@echo
	@echo "== the paper's Table 1 gains on the same plant (see README: eq. 33) =="
	$(BIN) gains --gains paper
	$(BIN) paper --controller dob --gains paper --noise on --seed 0 --out $(RESULTS)/paper-dob-table1

fmt:
	$(CARGO) fmt --all -- --check

clippy:
	$(CARGO) clippy --workspace --all-targets --locked -- -D warnings

cargo-test:
	$(CARGO) test --workspace --locked

# The virtualenv with every Python dependency (PyPI only), reinstalled when the list changes.
$(STAMP): requirements-dev.txt
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -r requirements-dev.txt
	touch $(STAMP)

# Build the quadmanip package with maturin into .venv.
python: toolchain $(STAMP)
	cd env-py && ../$(VENV)/bin/maturin develop --release --quiet
	$(VPY) env-py/gen_proto.py --check
	$(CARGO) build --release --locked --bin quadmanip-server

pytest: python
	$(VPY) -m pytest env-py/tests tests -q

test: toolchain fmt clippy cargo-test pytest

bench:
	$(CARGO) bench -p quadmanip-core

bench-python: python
	$(VPY) bench/bench_python.py

clean:
	$(CARGO) clean
	rm -rf $(RESULTS) $(VENV)
