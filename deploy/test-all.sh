#!/usr/bin/env bash
# Every test of the workspace, then the Python package's: `make test`'s last step.
#
# `cargo test` stops at the first test binary that fails, so one failing test would hide
# whether the others pass; here every binary runs (`--no-fail-fast`), then pytest, and
# the exit status is non-zero when anything failed. The output ends with the failures by
# name (if any) and one closing line `summary: N passed, M failed`.
#
# Usage: deploy/test-all.sh PYTHON   (the virtual environment's interpreter)
set -uo pipefail
python=${1:?usage: deploy/test-all.sh PYTHON}
logs=$(mktemp -d)
trap 'rm -rf "$logs"' EXIT

cargo test --workspace --exclude dmpc-python --release -q --no-fail-fast 2>&1 | tee "$logs/cargo"
cargo_rc=${PIPESTATUS[0]}
# the examples' own tests (`cargo test` only builds examples): runtime/examples/platoon.rs
# is a team kind in one file, with Theorem 4.1's check and the kind conformance suite
cargo test --workspace --exclude dmpc-python --release -q --no-fail-fast --examples 2>&1 | tee -a "$logs/cargo"
examples_rc=${PIPESTATUS[0]}
[ "$cargo_rc" -ne 0 ] || cargo_rc=$examples_rc

py_rc=0
if ! "$python" -m pip install -q 'cvxpy>=1.4' 2>&1 | tee "$logs/pip"; then
  py_rc=1
fi
"$python" -m pytest -q python/tests 2>&1 | tee "$logs/pytest"
pytest_rc=${PIPESTATUS[0]}

# cargo: the totals of every `test result:` line; the names under each closing
# `failures:` list (indented, up to the blank line); the targets that ended without a
# result (a crash or a build failure) from cargo's `error: … targets failed` list.
read -r c_passed c_failed < <(awk '
  /^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
  END { print p + 0, f + 0 }' "$logs/cargo")
cargo_failures=$(awk '
  /^failures:$/ { list = 1; names = ""; next }
  list && /^    [^ ]/ { sub(/^    /, ""); names = names " " $0; next }
  list && /^$/ { if (names != "") print names; list = 0 }' "$logs/cargo" | tr ' ' '\n' | sed '/^$/d' | sort -u)
cargo_targets=$(grep -E '^ +`-p [^`]+`' "$logs/cargo" | sed -E 's/^ +`(.*)`$/\1/')

# pytest: its closing line, e.g. `2 failed, 40 passed, 1 error in 12.3s`
read -r p_passed p_failed < <(grep -E '[0-9]+ (passed|failed|errors?).* in [0-9.]+s' "$logs/pytest" | tail -1 | awk '
  { for (i = 1; i <= NF; i++) { w = $(i+1); gsub(/[^a-z]/, "", w); if (w == "passed") p += $i; if (w == "failed" || w == "error" || w == "errors") f += $i } }
  END { print p + 0, f + 0 }')
pytest_failures=$(grep -E '^(FAILED|ERROR) ' "$logs/pytest" | sed -E 's/^(FAILED|ERROR) ([^ ]+).*/\2/')

passed=$(( c_passed + p_passed ))
failed=$(( c_failed + p_failed ))
names=()
while read -r n; do [ -n "$n" ] && names+=("cargo:$n"); done <<< "$cargo_failures"
while read -r n; do [ -n "$n" ] && names+=("pytest:$n"); done <<< "$pytest_failures"
# a non-zero exit with no failing test named: a crash, a build or an install failure
if [ "$cargo_rc" -ne 0 ] && [ "$c_failed" -eq 0 ]; then
  failed=$(( failed + 1 ))
  names+=("cargo test exited $cargo_rc without a failing test (a crash or a build failure; targets: ${cargo_targets:-none named})")
fi
if [ "$pytest_rc" -ne 0 ] && [ "$p_failed" -eq 0 ]; then
  failed=$(( failed + 1 ))
  names+=("pytest exited $pytest_rc without a failing test")
fi
if [ "$py_rc" -ne 0 ]; then
  failed=$(( failed + 1 ))
  names+=("pip could not install cvxpy")
fi

echo
if [ "${#names[@]}" -gt 0 ]; then
  targets=$(echo "$cargo_targets" | paste -sd, -)
  echo "failures: ${names[*]}${targets:+ (in cargo targets: $targets)}"
fi
echo "summary: $passed passed, $failed failed"
[ "$failed" -eq 0 ] && [ "$cargo_rc" -eq 0 ] && [ "$pytest_rc" -eq 0 ] && [ "$py_rc" -eq 0 ]
