#!/usr/bin/env bash
# benzine's one check script: the README's test command, run the same way
# locally and by CI (.ci/run). It installs what the checks need when it is
# missing: Python packages into a venv it makes (.venv), and — when run as
# root — Debian packages.
#
#   scripts/test.sh            fmt, clippy, Rust tests, docs, MPI, the
#                              portable build's bits, Python tests
#   SKIP_PYTHON=1 scripts/test.sh   the Rust part only
#
# With $CI set, tests whose reference data (../shared/reference) is
# missing fail; without it they are skipped and listed at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

# Each step's header carries the seconds since the start, so a CI log
# shows where the time goes (docs/ci.md).
# With it, the share of both cores busy since the last header (from
# /proc/stat): where it is low, there was room to overlap.
t0=$(date +%s)
cpu_busy() { awk '/^cpu / { print $2 + $3 + $4 + $7 + $8, $5 + $6 }' /proc/stat 2>/dev/null || echo "0 0"; }
read -r last_busy last_idle < <(cpu_busy)
step() {
  local busy idle pct=""
  read -r busy idle < <(cpu_busy)
  if (( busy + idle > last_busy + last_idle )); then
    pct=$(( 100 * (busy - last_busy) / (busy + idle - last_busy - last_idle) ))
    pct=" (cpu ${pct}% busy since the last step)"
  fi
  last_busy=$busy last_idle=$idle
  printf '\n==> [%4d s] %s%s\n' "$(($(date +%s) - t0))" "$*" "$pct"
}

# Background jobs: work that does not need the steps before it (the pip
# installs, the portable build of the vector-width check, the wheel) runs
# beside them at a lower priority, so it takes the cores' idle time and
# the step that needs it waits for it (docs/ci.md). Each writes a log,
# printed when it is joined.
jobs_dir=$(mktemp -d)
declare -A job_pid job_start
# Each runs in its own process group (setsid: in a shell without job
# control a background child is no group leader, so setsid does not fork
# and the pid is the group's), so that a failure elsewhere stops it whole.
bg_job() { # name, then the command (functions: exported, run by bash -c)
  local name=$1
  shift
  job_start[$name]=$(date +%s)
  nice -n 10 setsid "$@" >"$jobs_dir/$name.log" 2>&1 &
  job_pid[$name]=$!
}
join_job() { # name: wait for it, print its log, fail if it failed
  local name=$1 rc=0
  [ -n "${job_pid[$name]:-}" ] || return 0
  wait "${job_pid[$name]}" || rc=$?
  echo "--- background job $name ($(($(date +%s) - ${job_start[$name]})) s since its start, exit $rc):"
  cat "$jobs_dir/$name.log"
  unset "job_pid[$name]"
  [ "$rc" = 0 ] || { echo "background job $name failed" >&2; exit "$rc"; }
}

# --- system packages: a C compiler, Python's venv, OpenMPI and libclang
# (for the MPI backend's bindings), HDF5 ----------------------------------
need_apt=()
command -v cc >/dev/null 2>&1 || need_apt+=(build-essential)
python3 -c 'import venv, ensurepip' >/dev/null 2>&1 || need_apt+=(python3-venv)
command -v mpirun >/dev/null 2>&1 || need_apt+=(openmpi-bin)
[ -e /usr/include/x86_64-linux-gnu/openmpi/mpi.h ] || [ -e /usr/lib/x86_64-linux-gnu/openmpi/include/mpi.h ] \
  || need_apt+=(libopenmpi-dev)
ls /usr/lib/llvm-*/lib/libclang*.so* >/dev/null 2>&1 || need_apt+=(libclang-dev)
# HDF5 snapshots (benzine-io's feature hdf5, on in the tests below).
[ -e /usr/include/hdf5/serial/hdf5.h ] || [ -e /usr/include/hdf5.h ] || need_apt+=(libhdf5-dev)
if ((${#need_apt[@]})); then
  if [ "$(id -u)" = 0 ]; then
    step "installing ${need_apt[*]}"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}"
  else
    echo "missing system packages: run  sudo apt-get install ${need_apt[*]}" >&2
    exit 1
  fi
fi

# Tests that need the peer reference data (../shared/reference beside the
# repo) skip without it and record each skip in $BENZINE_SKIP_LOG, listed in
# the summary at the end; under CI a missing file fails them instead
# (crates/testdata; scripts/mpi-tests.sh reads the same variables).
skip_log=$(mktemp)
# On the way out, failed or not: stop the background jobs still running.
cleanup() {
  local pid
  for pid in "${job_pid[@]}"; do kill -- "-$pid" 2>/dev/null || true; done
  rm -rf "$skip_log" "$jobs_dir"
}
trap cleanup EXIT
export BENZINE_SKIP_LOG="$skip_log"
if [ -n "${CI:-}" ]; then
  export BENZINE_REQUIRE_REFERENCE=1
fi

# Serial HDF5 even where the parallel one is installed too: pkg-config's
# `hdf5` then names the OpenMPI build, which hdf5-metno would link along
# with libmpi (../shared/DEPENDENCIES.md).
if [ -z "${HDF5_DIR:-}" ] && [ -d /usr/lib/x86_64-linux-gnu/hdf5/serial/include ]; then
  export HDF5_DIR=/usr/lib/x86_64-linux-gnu/hdf5/serial
fi
# The HDF5 tests run in the one test build (and clippy checks the same
# feature set, so the two share their dependency builds); the default
# build, `cargo run --release` and `pip install ./python`, stays without
# HDF5. Where MPI is installed the test build has the MPI backend too: its
# `benzine` binary (target/debug, the test profile: opt-level 3 with debug
# assertions) is then the one the MPI parity and the Python CLI tests run,
# so the workspace is built once, not again in release (docs/ci.md).
# Outside mpirun that binary runs on threads.
features=(--features benzine-cli/hdf5)
if command -v mpirun >/dev/null 2>&1; then
  features=(--features benzine-cli/hdf5,benzine-cli/mpi)
fi

step "cargo fmt --check"
cargo fmt --all -- --check

# The Python step's installs (network and disk, little CPU) and the
# vector-width check's portable build (its own target directory) need
# nothing of the steps below: they start now, in the background.
python_wanted=0
if [ "${SKIP_PYTHON:-0}" != 1 ] && [ -d python/benzine ]; then
  python_wanted=1
fi
python_deps() {
  set -euo pipefail
  if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
  fi
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q maturin pytest numpy mypy
  # pynbody reads benzine's Tipsy snapshots in tests/test_pynbody.py
  # (wheels only: a source build would need a compiler toolchain for C
  # extensions and minutes).
  .venv/bin/python -m pip install -q --only-binary=:all: pynbody
  # gracklepy (Grackle's wheel, libgrackle inside) is the independent
  # answer of python/tests/test_cooling_grackle.py; wheels only, as above.
  .venv/bin/python -m pip install -q --only-binary=:all: gracklepy
  # scipy's cKDTree links friends independently of benzine's tree in
  # python/tests/test_analysis.py; colossus (pure Python, with scipy) is
  # the independent EH98 transfer function, sigma_8 normalisation and
  # growth factor of python/tests/test_cosmo_ic.py; yt and h5py read
  # benzine's HDF5 snapshots in tests/test_yt.py and tests/test_hdf5.py
  # (pynbody's HDF5 loader needs h5py too). Wheels only, as above.
  .venv/bin/python -m pip install -q --only-binary=:all: scipy colossus yt h5py
  echo "pip installs done"
}
if [ "$python_wanted" = 1 ]; then
  export -f python_deps
  bg_job pydeps bash -c python_deps
fi
# The vector-width check's program (crates/integrate/examples/vector_bits.rs):
# its native side is built after the test build, with its libraries (below);
# its portable side is built in the same profile, its own target directory
# and the background (scripts/vector-width.sh).
bg_job portable bash scripts/vector-width.sh --build-portable

step "cargo clippy (all targets, -D warnings)"
cargo clippy --workspace --all-targets "${features[@]}" -- -D warnings
# and the default build's code paths (no HDF5, no MPI), which only that
# checks: a re-check of the whole workspace (42 CPU-s after the first's
# 144, measured on a loaded machine), not narrowed: a third of it is third-party
# crates that syn's features (bindgen's, for MPI) make differ, which no
# `-p` avoids (docs/ci.md, stop 26).
cargo clippy --workspace --all-targets -- -D warnings

# The test targets (`test = true`: the libraries' and binaries' unit
# tests, the integration tests), not the examples (profiling tools nobody
# runs here, 44 of the build's 674 unit-seconds; clippy --all-targets
# above checks that they compile). Not `--lib`: it would override a
# library's `test = false` (benzine-python, benzine-fft). The doc tests
# run after them (docs/ci.md, stop 26).
test_targets=(--tests)

step "cargo test: the build (release-optimised test profile)"
# Its artifact list names the MDL suite's binary for the MPI step.
cargo test --workspace "${features[@]}" "${test_targets[@]}" --no-run \
  --message-format=json-render-diagnostics >"$jobs_dir/test-build.json"
# The vector-width check's native side (crates/integrate/examples/vector_bits.rs):
# a plain build of that one example, in the same profile and features, so
# it reuses every library above and compiles the example alone
# (`--example` under `cargo test` would build it as a test harness).
cargo build --workspace "${features[@]}" --example vector_bits \
  --message-format=json-render-diagnostics >"$jobs_dir/vector-bits-build.json"

# The wheel (with HDF5: the python crate's feature hdf5; HDF5_DIR above
# picks the serial library, so the HDF5 tests run; the default `pip
# install ./python` stays without it), in the dev profile (the test
# profile's settings: opt-level 3, with debug assertions; Cargo.toml), so
# that it reuses the test build's dependencies rather than building them
# all again in release. It is built beside the tests, once their cargo
# has started running them: cargo holds the build directory's lock only
# while it builds.
wheel() {
  set -euo pipefail
  until grep -q '^ *Running ' "$jobs_dir/tests.log" 2>/dev/null; do sleep 1; done
  MATURIN_PEP517_ARGS="--features hdf5 --profile dev" .venv/bin/python -m pip install -q "$root/python"
  echo "wheel built and installed"
}
if [ "$python_wanted" = 1 ]; then
  join_job pydeps
  export -f wheel
  export jobs_dir root
  bg_job wheel bash -c wheel
fi

step "cargo test: the tests"
cargo test --workspace "${features[@]}" "${test_targets[@]}" 2>&1 | tee "$jobs_dir/tests.log"
cargo test --workspace "${features[@]}" --doc

# The vector-width check's native side, built above (scripts/vector-width.sh
# finds it, and its profile, in the messages).
export VECTOR_BITS_JSON=$jobs_dir/vector-bits-build.json

step "cargo doc (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet

if [ "${features[*]}" = "--features benzine-cli/hdf5,benzine-cli/mpi" ]; then
  export BENZINE_BIN="${CARGO_TARGET_DIR:-$root/target}/debug/benzine"
  [ -x "$BENZINE_BIN" ] || { echo "the test build made no $BENZINE_BIN" >&2; exit 1; }
  # The MDL suite's binary from the same build.
  MPI_SUITE_BIN=$(python3 -c '
import json, sys
for line in open(sys.argv[1]):
    m = json.loads(line)
    t = m.get("target", {})
    if m.get("reason") == "compiler-artifact" and t.get("name") == "suite" \
            and "benzine-mdl" in m.get("package_id", "") and m.get("executable"):
        print(m["executable"])' "$jobs_dir/test-build.json")
  export MPI_SUITE_BIN
  [ -x "$MPI_SUITE_BIN" ] || { echo "the test build made no MDL suite binary" >&2; exit 1; }
fi

# The MPI step's ranks spin while they wait: nothing runs beside them.
step "waiting for the background jobs"
join_job portable
join_job wheel

step "MPI: the MDL suite and physics parity under mpirun -np 1..4"
bash scripts/mpi-tests.sh

step "the same bits for any vector width: native and portable builds"
bash scripts/vector-width.sh

if [ "$python_wanted" = 1 ]; then
  # The CLI-equality tests use the test build's binary (above); without
  # MPI there is none yet, so a release build.
  if [ -z "${BENZINE_BIN:-}" ]; then
    export BENZINE_BIN="${CARGO_TARGET_DIR:-$root/target}/release/benzine"
    [ -x "$BENZINE_BIN" ] || cargo build --release -p benzine-cli --quiet
  fi
  step "Python: pytest"
  (cd python && "$root/.venv/bin/python" -m pytest -q tests)
fi

if [ -s "$skip_log" ]; then
  # One line per missing file; a test may miss several.
  n=$(sed 's/: .*//' "$skip_log" | sort -u | wc -l)
  step "$n tests skipped for missing reference data (under CI they fail):"
  awk -F': ' '!seen[$1]++ { print "  " $0 }' "$skip_log"
  step "all checks passed ($n tests skipped for missing reference data)"
else
  step "all checks passed"
fi
