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
RLLIB_VENV := .venv-rllib
RLLIB_PY := $(RLLIB_VENV)/bin/python
RLLIB_STAMP := $(RLLIB_VENV)/.deps-stamp

.PHONY: all build demo benchmark test fmt clippy cargo-test python pytest bench bench-python bench-scaling python-lint toolchain clean

all: build

toolchain:
	@command -v $(CARGO) >/dev/null || { echo "cargo not found: install Rust (rustup) first"; exit 1; }
	@$(CARGO) fmt --version >/dev/null 2>&1 || { echo "rustfmt missing: rustup component add rustfmt"; exit 1; }
	@$(CARGO) clippy --version >/dev/null 2>&1 || { echo "clippy missing: rustup component add clippy"; exit 1; }

build: toolchain
	$(CARGO) build --release --bin quadmanip

# The main job (README): the paper's DOB-vs-FMRLC reproduction, an SB3 PPO policy trained on
# Reach-v1 (dob mode) with PPO from scratch, the shipped recipe [ppo."Reach-v1".dob] (no
# imitation, no teacher: 4 M steps, about 9 min here, at most DEMO_MINUTES; seed 0, so unless
# the budget stops it first its policy is models/reach-dob-scratch on the machine that trained
# that model; another CPU or torch version may change its bits), and the benchmark of what
# it trained against the DOB and FMRLC on held-out episodes. Everything lands under $(RESULTS)/.
DEMO_MINUTES ?= 10
demo: build python
	@mkdir -p $(RESULTS)
	@echo "== 1. the paper's §5 scenario: DOB vs FMRLC (Figs. 4-6, table) =="
	$(VPY) -m baselines.paper --out $(RESULTS)/paper
	@echo
	@echo "== 2. the paper's Table 1 gains on the same plant (see README: eq. 33) =="
	$(BIN) gains --gains paper
	$(BIN) paper --controller dob --gains paper --noise on --seed 0 --out $(RESULTS)/paper-dob-table1 | tail -4
	@echo
	@echo "== 3. PPO from scratch on Reach-v1 (dob mode), the shipped recipe, at most $(DEMO_MINUTES) min =="
	rm -rf $(RESULTS)/runs/reach-ppo-demo
	$(VPY) -m baselines.train --algo ppo --task Reach-v1 --action-mode dob --eval-every 500000 \
		--time-budget-min $(DEMO_MINUTES) --out $(RESULTS)/runs/reach-ppo-demo
	@echo
	@echo "== 4. the benchmark: learned vs DOB vs FMRLC on held-out episodes =="
	$(VPY) -m baselines.benchmark --task Reach-v1 --suite standard \
		--policy $(RESULTS)/runs/reach-ppo-demo --policy dob --policy dob:dob --policy fmrlc \
		--out $(RESULTS)/benchmark-demo

# Every learned-vs-DOB figure of docs/benchmark.md and the README's learning table: the benchmark
# of the shipped models/ against the analytic controllers, written into their benchmark blocks;
# reports under $(RESULTS)/benchmark/.
benchmark: python
	$(VPY) -m baselines.benchmark --task Reach-v1 --suite standard \
		--policy models/reach-dob --policy models/reach-dob-seed1 --policy models/reach-dob-seed2 \
		--policy models/reach-dob-scratch --policy models/reach-dob-scratch-seed1 --policy models/reach-dob-scratch-seed2 \
		--policy models/reach-residual --policy models/reach-residual-seed1 --policy models/reach-residual-seed2 \
		--policy models/reach-motor --policy models/reach-motor-seed1 --policy models/reach-motor-seed2 \
		--policy dob --policy dob:dob --policy dob:motor --policy fmrlc \
		--out $(RESULTS)/benchmark/reach --readme docs/benchmark.md --readme README.md
	$(VPY) -m baselines.benchmark --task PickPlace-v1 --suite standard --sweep-episodes 16 \
		--policy models/pickplace-residual --policy models/pickplace-residual-seed1 --policy models/pickplace-residual-seed2 \
		--policy dob --policy dob:dob \
		--out $(RESULTS)/benchmark/pickplace --readme docs/benchmark.md --readme README.md
	$(VPY) -m baselines.benchmark --task Track-v1 --suite standard --episodes 40 --sweep-episodes 8 \
		--policy models/track-residual --policy models/track-residual-seed1 --policy models/track-residual-seed2 \
		--policy dob --policy dob:dob --policy dob:motor --policy fmrlc \
		--out $(RESULTS)/benchmark/track --readme docs/benchmark.md --readme README.md

fmt:
	$(CARGO) fmt --all -- --check

clippy:
	$(CARGO) clippy --workspace --all-targets --locked -- -D warnings

cargo-test:
	$(CARGO) test --workspace --locked

# The virtualenv with every Python dependency (PyPI only), reinstalled when the list changes.
# No pip cache: torch's CUDA wheels alone are ~3 GB, and a second copy of them in ~/.cache
# once filled a CI machine's disk (`No space left on device`).
$(STAMP): requirements-dev.txt
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --no-cache-dir --upgrade pip
	$(VPY) -m pip install --quiet --no-cache-dir -r requirements-dev.txt
	touch $(STAMP)

# RLlib's virtualenv: ray[rllib] with the Gymnasium it pins, then .venv behind it (torch, the
# quadmanip package built into .venv) through a .pth file that site processes after its own.
$(RLLIB_STAMP): requirements-rllib.txt $(STAMP)
	test -x $(RLLIB_PY) || $(PYTHON) -m venv $(RLLIB_VENV)
	$(RLLIB_PY) -m pip install --quiet --no-cache-dir --upgrade pip
	$(RLLIB_PY) -m pip install --quiet --no-cache-dir -r requirements-rllib.txt
	echo "import site; site.addsitedir('$$(cd $(VENV) && $(CURDIR)/$(VPY) -c 'import sysconfig; print(sysconfig.get_path("purelib"))')')" \
		> $$($(RLLIB_PY) -c 'import sysconfig; print(sysconfig.get_path("purelib"))')/zz_quadmanip_main_venv.pth
	touch $(RLLIB_STAMP)

# Build the quadmanip package with maturin into .venv.
python: toolchain $(STAMP)
	cd env-py && ../$(VENV)/bin/maturin develop --release --quiet
	$(VPY) env-py/gen_proto.py --check
	$(CARGO) build --release --locked --bin quadmanip-server

pytest: python $(RLLIB_STAMP)
	$(VPY) -m pytest env-py/tests tests -q --ignore=tests/rllib
	@echo "== the same package under RLlib's Gymnasium ($(RLLIB_VENV)) =="
	$(RLLIB_PY) -m pytest env-py/tests tests/rllib -q

# The Python side's lint, format and type checks (ruff.toml, mypy.ini).
python-lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

test: toolchain fmt clippy cargo-test python-lint pytest

bench:
	$(CARGO) bench -p quadmanip-core

bench-python: python
	$(VPY) bench/bench_python.py

# The README's Performance block: physics and env steps/s against MuJoCo, N = 1 ... 4096, 1 and
# 2 threads, in one run (about 16 min on the AMD EPYC; run it on an otherwise idle machine).
bench-scaling: python
	$(VPY) bench/bench_scaling.py --runs 5 --readme --json $(RESULTS)/bench-scaling.json

clean:
	$(CARGO) clean
	rm -rf $(RESULTS) $(VENV) $(RLLIB_VENV)
