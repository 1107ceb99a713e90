# quadmanip — the two commands of the README, and helpers.
#   make demo   the main job on the embedded default
#   make test   every check CI runs (.ci/run calls this and nothing else)
SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
CARGO ?= cargo
RESULTS ?= results
BIN := target/release/quadmanip

.PHONY: all build demo test fmt clippy cargo-test bench toolchain clean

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

test: toolchain fmt clippy cargo-test

bench:
	$(CARGO) bench --bench physics

clean:
	$(CARGO) clean
	rm -rf $(RESULTS)
