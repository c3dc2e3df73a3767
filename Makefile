# dmpc — set-up and entry points. `make run` and `make test` work on a fresh Debian
# machine: their first step installs the system packages the build needs.

SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
SCENARIO ?= deploy/scenarios/robust-feasibility.toml

.PHONY: deps run test test-heavy bench lint

# cmake builds the bundled OSQP C sources (benchmark peer, dev-dependency only).
deps:
	@command -v cmake >/dev/null 2>&1 || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq --no-install-recommends cmake; }
	@command -v cargo >/dev/null 2>&1 || { echo "cargo not found: install Rust with rustup (https://rustup.rs)"; exit 1; }

# Default scenario: thesis Section 2.5.1, robust and nominal MPC over 100 random runs.
run: deps
	cargo run --release -q -p dmpc-cli -- design $(SCENARIO)
	cargo run --release -q -p dmpc-cli -- sim $(SCENARIO) --plot target/robust-feasibility.svg
	cargo run --release -q -p dmpc-cli -- sim $(SCENARIO) --nominal --plot target/robust-feasibility-nominal.svg

lint: deps
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -q -- -D warnings

# The test command CI runs (.ci/run calls exactly this).
test: lint
	cargo test --workspace --release -q

# Long Monte Carlo checks (ignored by default).
test-heavy: deps
	cargo test --workspace --release -q -- --ignored

bench: deps
	cargo bench -p mpc
