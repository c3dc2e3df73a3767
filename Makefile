# dmpc — set-up and entry points. `make run` and `make test` work on a fresh Debian
# machine: their first step installs the system packages the build needs.

SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
SCENARIO ?= deploy/scenarios/robust-feasibility.toml
TEAM ?= deploy/scenarios/uav-team.toml

.PHONY: deps bins python run run-engine test test-heavy bench lint

# The C/C++ sources built by cmake (HiGHS, through highs-sys; OSQP for the benchmarks)
# compile through ccache. Cargo builds HiGHS once per feature set of its build
# dependencies, so every build of a single package (`cargo test -p mpc`, `cargo bench`,
# and the Python wheel should python/Cargo.toml's feature list fall behind) would compile
# it again: from the cache that takes 22 s instead of 5.6 min on 2 cores. CMake (3.17+)
# reads the launcher variables; BASEDIR and NOHASHDIR let the build folders under
# target/ share the cached objects.
export CMAKE_C_COMPILER_LAUNCHER := ccache
export CMAKE_CXX_COMPILER_LAUNCHER := ccache
export CCACHE_DIR := $(CURDIR)/target/ccache
export CCACHE_BASEDIR := $(CURDIR)/target
export CCACHE_NOHASHDIR := 1

# cmake builds HiGHS (the MILP solver, `highs` crate) and the bundled OSQP C sources
# (benchmark peer, dev-dependency only); libclang generates HiGHS's Rust bindings.
# ccache: HiGHS's C++ sources compile through it (below). python3 with venv builds and
# tests the Python package (python/).
deps:
	@command -v python3 >/dev/null 2>&1 && python3 -c 'import venv, ensurepip' 2>/dev/null || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq --no-install-recommends python3 python3-venv python3-pip; }
	@{ command -v cmake >/dev/null 2>&1 && command -v ccache >/dev/null 2>&1 && ldconfig -p | grep -q 'libclang\(-[0-9][0-9.]*\)\?\.so'; } || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq --no-install-recommends cmake ccache libclang1-14; }
	@command -v cargo >/dev/null 2>&1 || { echo "cargo not found: install Rust with rustup (https://rustup.rs)"; exit 1; }

bins: deps
	@[ -d target/release/build ] || echo "first build: compiling dmpc and its dependencies, HiGHS's C++ sources the longest (11 to 17 minutes on 2 cores)"
	cargo build --release -q --bins

# The Python package (python/, PyO3 + maturin): builds the abi3 wheel and installs it,
# with NumPy and pytest, into the virtual environment $(VENV). Then
# `$(VENV)/bin/python -c "import dmpc; help(dmpc)"`.
VENV ?= target/venv
python: deps
	@[ -x $(VENV)/bin/python ] || python3 -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q 'maturin>=1.9,<2' 'numpy>=1.21' 'pytest>=7'
	rm -rf target/wheels
	$(VENV)/bin/maturin build --release -q -m python/Cargo.toml -o target/wheels
	$(VENV)/bin/python -m pip install -q --force-reinstall --no-deps target/wheels/dmpc-*.whl

# The main job: the five-UAV team of thesis Sections 4.6-4.7 as separate processes
# (plant, coordinator, one agent per UAV, each solving its own MILP) over iceoryx2;
# writes runs/<name>-<time>/. `make run TEAM=deploy/scenarios/six-mass.toml` for the
# masses of Section 4.5.
run: bins
	target/release/dmpc run $(TEAM)

# The single-system engine on thesis Section 2.5.1: robust and nominal MPC, 100 runs.
run-engine: deps
	cargo run --release -q -p dmpc-cli -- design $(SCENARIO)
	cargo run --release -q -p dmpc-cli -- sim $(SCENARIO) --plot target/robust-feasibility.svg
	cargo run --release -q -p dmpc-cli -- sim $(SCENARIO) --nominal --plot target/robust-feasibility-nominal.svg

# clippy in the release profile: it then reuses the release build of HiGHS's C++ sources
# (a debug-profile lint would compile them a second time, about 7 minutes on 2 cores).
lint: deps
	@[ -d target/release/build ] || echo "first build: compiling dmpc, its dependencies and its tests, HiGHS's C++ sources the longest (12 to 18 minutes on 2 cores)"
	cargo fmt --all -- --check
	cargo clippy --release --workspace --all-targets -q -- -D warnings
	@# every public item of the library crates documented, every doc link resolved
	RUSTDOCFLAGS="-D missing_docs -D warnings" cargo doc --release --no-deps -q -p mpc -p dmpc-scenario -p dmpc-protocol -p dmpc-runtime

# The test command CI runs (.ci/run calls exactly this): the format check, the build,
# every test. Clippy is `make lint` (run it before each commit): it checks every
# dependency once more in check mode, and since the multi-host link brought Zenoh's
# ~370 crates that made a cold `make test` 29.6 min on 2 cores, against 30 min that
# CI should stay well under.
#
# The Python package is built by maturin (`make python`), not by cargo test (an extension
# module resolves CPython's symbols when Python loads it, so it is no test binary);
# pytest runs its tests against the installed wheel and the dmpc command built here.
test: deps bins python
	cargo fmt --all -- --check
	@# did the wheel reuse the workspace's build of dmpc-runtime and mpc (python/Cargo.toml's feature list)?
	@ws=$$(cargo build --release --bins --message-format=json 2>/dev/null | grep -o 'libdmpc_runtime-[0-9a-f]*\.rlib' | head -1); \
	 py=$$(cargo build --release -p dmpc-python --message-format=json 2>/dev/null | grep -o 'libdmpc_runtime-[0-9a-f]*\.rlib' | head -1); \
	 if [ -n "$$ws" ] && [ "$$ws" = "$$py" ]; then echo "the wheel shares the workspace build ($$ws)"; \
	 else echo "note: the wheel built dmpc-runtime apart from the workspace ($$py, not $$ws): the feature list in python/Cargo.toml has fallen behind (slower, not wrong)"; fi
	@# every test binary even when one fails, then pytest; ends with the failures by name
	@# and `summary: N passed, M failed`, non-zero when anything failed
	deploy/test-all.sh $(VENV)/bin/python

# Long Monte Carlo checks (ignored by default).
test-heavy: bins
	cargo test --workspace --exclude dmpc-python --release -q -- --ignored

bench: deps
	cargo bench -p mpc -p dmpc-scenario -p dmpc-protocol -p dmpc-runtime -p dmpc-link
