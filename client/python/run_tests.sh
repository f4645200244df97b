#!/usr/bin/env bash
# Builds and tests the Python package `prfit` from a clean state (docs/model.md §9.5):
# fresh venv → pip install maturin numpy pytest, the pinned optimizers (pymoo, pygmo, Optuna,
# nevergrad, cma, pyswarms, SciPy) and Ray → abi3 wheel (maturin, release) →
# install it → release build of prfit-server and the CLI (the real-model tests and the comparison
# of the wheel's `prfit` command need both) → pytest against real servers.
#
# Needs only PyPI and crates.io. Environment: CARGO_TARGET_DIR (default <repo>/target),
# PYTHON (default python3), PRFIT_VENV (default $CARGO_TARGET_DIR/python-venv).
# Extra arguments go to pytest.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$REPO/target}"
VENV="${PRFIT_VENV:-$CARGO_TARGET_DIR/python-venv}"
WHEELS="$CARGO_TARGET_DIR/wheels"
PY="${PYTHON:-python3}"
T0=$(date +%s)
step() { printf '\n== [%4ds] %s\n' "$(( $(date +%s) - T0 ))" "$*"; }

step "fresh virtual environment in $VENV"
rm -rf "$VENV"
"$PY" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check maturin numpy pytest
# The optimizers the adapters serve, pinned; a package that does not install fails the run.
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
    pymoo==0.6.2 pygmo==2.20.0 optuna==5.1.0
# The optimizers of the other examples (examples/, tests/test_optimizers.py), pinned; a package
# that does not install fails the run.
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
    nevergrad==1.0.12 cma==4.6.0 pyswarms==1.3.0 scipy==1.17.1
# Ray for prfit.ray (tests/test_ray.py: a two-node ray.cluster_utils.Cluster), pinned; a failed
# install fails the run.
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check ray==2.60.1

step "wheel (maturin build --release, abi3)"
rm -rf "$WHEELS"
"$VENV/bin/maturin" build --release --manifest-path "$HERE/Cargo.toml" \
    --interpreter "$VENV/bin/python" --out "$WHEELS"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall "$WHEELS"/prfit-*.whl

# Server and CLI in one build, the command of tests/run: one feature set, so a suite run after it
# reuses its artifacts instead of building the crates again.
step "server and CLI (cargo build --release -p prfit-cli -p prfit-server)"
cargo build --release -p prfit-cli -p prfit-server

step "pytest"
export PRFIT_SERVER_BIN="${PRFIT_SERVER_BIN:-$CARGO_TARGET_DIR/release/prfit-server}"
export PRFIT_CLI_BIN="${PRFIT_CLI_BIN:-$CARGO_TARGET_DIR/release/prfit}"
cd "$HERE"
status=0
"$VENV/bin/python" -m pytest tests -v -rs "$@" || status=$?
step "done (pytest exit status $status)"
exit "$status"
