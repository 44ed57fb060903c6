#!/usr/bin/env bash
# Installs everything the tests need and runs all of them:
# rustfmt check, clippy -D warnings, cargo test --workspace, cargo doc with
# warnings as errors, the dexwm_py wheel build, ruff format and lint, pytest
# (which also runs mypy --strict over dexwm_py and stubtest on the stubs).
# Works on a fresh machine with a Rust toolchain and Python >= 3.10.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=${DEXWM_VENV:-.venv}

step() { printf '\n==> %s\n' "$*"; }

step "Rust toolchain components"
rustup component add rustfmt clippy >/dev/null 2>&1 || true

step "cargo fmt --check"
cargo fmt --all -- --check

step "clippy (all crates, all targets, -D warnings)"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "cargo test --workspace"
cargo test --workspace --locked

step "cargo doc (README-as-crate-docs links, -D warnings)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked --exclude dexwm-py

step "Python virtualenv ($VENV) with maturin and the test dependencies"
if [ ! -x "$VENV/bin/python" ]; then
  if ! "$PYTHON" -m venv "$VENV" >/dev/null 2>&1; then
    # Debian and Ubuntu ship the venv module (ensurepip) as its own package.
    if command -v apt-get >/dev/null 2>&1; then
      SUDO=$([ "$(id -u)" -eq 0 ] && echo "" || echo "sudo")
      $SUDO apt-get update -qq
      $SUDO apt-get install -y -qq python3-venv
      rm -rf "$VENV"
      "$PYTHON" -m venv "$VENV"
    else
      echo "cannot create a virtualenv with $PYTHON: install its venv module" >&2
      exit 1
    fi
  fi
fi
"$VENV/bin/python" -m pip install --quiet --upgrade pip
"$VENV/bin/python" -m pip install --quiet "maturin>=1.9,<2"

step "dexwm_py wheel"
rm -rf target/wheels
"$VENV/bin/maturin" build --release --locked -m crates/dexwm-py/Cargo.toml -o target/wheels
wheel=$(ls target/wheels/dexwm_py-*.whl)
"$VENV/bin/python" -m pip install --quiet --force-reinstall "${wheel}[test]"

step "ruff (format and lint of the Python code)"
"$VENV/bin/ruff" format --check .
"$VENV/bin/ruff" check .

step "pytest"
"$VENV/bin/python" -m pytest
