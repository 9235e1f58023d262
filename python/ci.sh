#!/usr/bin/env bash
# CI of the Python package: a fresh venv, `pip install ./python pytest numpy dask[distributed]`,
# then pytest, whose results are compared with the `crank` command built from the same core.
#
#   bash python/ci.sh            (from anywhere; .ci/run calls it after `cargo test`)
#
# The extension is built in the dev profile (python/Cargo.toml repeats the root's) into the root's
# target directory, so that after `cargo test` the dependencies whose features the root's
# dev-dependencies do not widen are reused; a user's `pip install ./python` builds in release.
# (Not Cargo's test profile, the one `cargo test` uses: maturin runs `cargo rustc`, which builds
# a test harness in that profile.)
#
# Environment: CRANK_BIN, a `crank` binary to compare with (default: the repository's
# target/debug/crank, which `cargo test` builds; built here if missing); CRANK_PY_TARGET_DIR,
# the Cargo target directory of the extension's build (default: CARGO_TARGET_DIR, else the
# repository's target/); CRANK_PY_PROFILE, the Cargo profile of the extension (default dev);
# CRANK_PY_VENV, the venv (default python/.venv-ci, recreated each run). CARGO_BUILD_JOBS is
# passed on.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
venv="${CRANK_PY_VENV:-$here/.venv-ci}"
py_target="${CRANK_PY_TARGET_DIR:-${CARGO_TARGET_DIR:-$root/target}}"
py_profile="${CRANK_PY_PROFILE:-dev}"
start=$SECONDS

step() { printf '\n== python/ci.sh: %s (%ds)\n' "$1" "$((SECONDS - start))"; }
fail() { printf '\npython/ci.sh: FAILED: %s\n' "$1" >&2; exit 1; }
trap 'fail "the command on line $LINENO exited with status $?"' ERR

step "venv $venv"
python3 -m venv --clear "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip

step "pip install ./python pytest numpy dask[distributed] (builds the extension, profile $py_profile)"
# MATURIN_PEP517_ARGS: maturin's arguments for a build through pip, over pyproject.toml's.
CARGO_TARGET_DIR="$py_target" MATURIN_PEP517_ARGS="--profile $py_profile" "$venv/bin/python" -m pip install --quiet \
  "$here" pytest numpy "dask[distributed]"

if [[ -z "${CRANK_BIN:-}" ]]; then
  # As `cargo test` builds it (with the dev-dependencies' features unified in), so that after
  # `cargo test` this is a no-op; `cargo build --bin crank` resolves other features and
  # rebuilt the dependencies for about 4 minutes.
  step "the crank command (cargo test --no-run: a no-op after cargo test)"
  (cd "$root" && cargo test --locked --no-run)
  CRANK_BIN="${CARGO_TARGET_DIR:-$root/target}/debug/crank"
fi
[[ -x "$CRANK_BIN" ]] || fail "no crank binary at $CRANK_BIN"
export CRANK_BIN

step "pytest (against $CRANK_BIN)"
# The pytest executable, not `python -m pytest`: the working directory stays off sys.path, so
# the installed package is tested, not the source folder.
cd "$here"
"$venv/bin/pytest" tests -q -p no:cacheprovider --durations=10 || fail "pytest"
step "done"
