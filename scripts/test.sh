#!/usr/bin/env bash
# benzine's one check script: the README's test command, run the same way
# locally and by CI (.ci/run). It installs what the checks need when it is
# missing: Python packages into a venv it makes (.venv), and — when run as
# root — Debian packages.
#
#   scripts/test.sh            fmt, clippy, Rust tests, docs, Python tests
#   SKIP_PYTHON=1 scripts/test.sh   the Rust part only
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

step() { printf '\n==> %s\n' "$*"; }

# --- system packages (only what the checks need; none yet beyond a C
# compiler and Python's venv module) ------------------------------------
need_apt=()
command -v cc >/dev/null 2>&1 || need_apt+=(build-essential)
python3 -c 'import venv, ensurepip' >/dev/null 2>&1 || need_apt+=(python3-venv)
if ((${#need_apt[@]})); then
  if [ "$(id -u)" = 0 ]; then
    step "installing ${need_apt[*]}"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}"
  else
    echo "missing system packages: run  sudo apt-get install ${need_apt[*]}" >&2
    exit 1
  fi
fi

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (all targets, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo test (release-optimised test profile)"
cargo test --workspace

step "cargo doc (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet

if [ "${SKIP_PYTHON:-0}" != 1 ] && [ -d python/benzine ]; then
  step "Python package: build into .venv and run pytest"
  if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
  fi
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q maturin pytest numpy mypy
  .venv/bin/python -m pip install -q "$root/python"
  (cd python && "$root/.venv/bin/python" -m pytest -q tests)
fi

step "all checks passed"
