#!/usr/bin/env bash
# The MPI tests of benzine-mdl: clippy with `--features mpi`, then the MDL
# semantic suite (crates/mdl/tests/suite) under `mpirun -np 1, 2, 3, 4`, and
# the deliberate-failure cases (each must end every rank, non-zero, with its
# message printed once, within a time limit).
#
#   scripts/mpi-tests.sh
#
# Without mpirun it skips (exit 0) with a message, unless $CI is set, when
# it fails: CI must install OpenMPI (apt: libopenmpi-dev openmpi-bin
# libclang-dev). Any other failure exits non-zero.
#
# Environment: CARGO_TARGET_DIR as usual; MPI_TESTS_MAX_NP (default 4);
# MPI_TESTS_TIMEOUT seconds per mpirun (default 300).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
fail() { printf 'mpi-tests: FAILED: %s\n' "$*" >&2; exit 1; }

if ! command -v mpirun >/dev/null 2>&1; then
  if [ -n "${CI:-}" ]; then
    fail "mpirun is not installed, and \$CI is set (install libopenmpi-dev openmpi-bin libclang-dev)"
  fi
  echo "mpi-tests: SKIPPED: mpirun is not installed" \
    "(apt-get install libopenmpi-dev openmpi-bin libclang-dev to run the MPI tests)"
  exit 0
fi

max_np=${MPI_TESTS_MAX_NP:-4}
limit=${MPI_TESTS_TIMEOUT:-300}

# OpenMPI refuses to run as root unless told twice; more ranks than cores
# need oversubscription. No binding: each rank runs several threads (its
# own, one communication thread per open cache, rayon workers).
if [ "$(id -u)" = 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
mpirun_args=(--oversubscribe --bind-to none)
# Two rayon workers per rank keep np = 4 on a small machine reasonable.
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-2}

step "cargo clippy -p benzine-mdl --features mpi --all-targets -D warnings"
cargo clippy -p benzine-mdl --features mpi --all-targets -- -D warnings

step "build the MDL suite with --features mpi"
suite=$(cargo test -p benzine-mdl --features mpi --test suite --no-run --message-format=json \
  | grep -o '"executable":"[^"]*"' | tail -n 1 | cut -d'"' -f4)
[ -x "$suite" ] || fail "cannot find the suite's test binary"
echo "suite: $suite"

for np in $(seq 1 "$max_np"); do
  step "mpirun -np $np: MDL suite"
  log=$(mktemp)
  rc=0
  timeout "$limit" mpirun "${mpirun_args[@]}" -np "$np" "$suite" >"$log" 2>&1 || rc=$?
  cat "$log"
  if [ "$rc" = 124 ]; then
    rm -f "$log"
    fail "np $np: the suite did not finish within ${limit} s (a hang?)"
  fi
  if [ "$rc" != 0 ] || ! grep -Eq '^mdl suite \(MPI\): [1-9][0-9]* passed, 0 failed$' "$log"; then
    rm -f "$log"
    fail "np $np: the suite failed (exit code $rc)"
  fi
  rm -f "$log"
done

# Deliberate failures: case, smallest np, message that must appear once.
cases=(
  "panic|1|boom on rank"
  "panic-in-cache|2|rank 0 fails inside its closure"
  "panic-in-rayon|2|a rayon task of rank"
  "error|1|particle 42 has a negative mass"
  "mismatch|2|mismatched collectives"
  "skip|2|mismatched collectives"
)
for np in $(seq 1 "$max_np"); do
  for entry in "${cases[@]}"; do
    IFS='|' read -r case min_np message <<<"$entry"
    [ "$np" -ge "$min_np" ] || continue
    step "mpirun -np $np: failure case '$case'"
    log=$(mktemp)
    rc=0
    timeout 60 mpirun "${mpirun_args[@]}" -np "$np" "$suite" --fail "$case" >"$log" 2>&1 || rc=$?
    seen=$(grep -c -F -- "$message" "$log" || true)
    if [ "$rc" = 0 ] || [ "$rc" = 124 ] || [ "$seen" != 1 ]; then
      cat "$log"
      rm -f "$log"
      if [ "$rc" = 124 ]; then
        fail "np $np, case '$case': the job hung instead of ending"
      fi
      fail "np $np, case '$case': exit code $rc, message printed $seen times (want non-zero and once)"
    fi
    rm -f "$log"
    echo "ok: exit code $rc, '$message' printed once"
  done
done

# --- Physics under MPI: the same answers as the threads backend --------
# Particles start on rank 0 in both backends and ORB runs the same
# deterministic root finds over the same collectives, so the domains, the
# trees and hence the outputs are identical: compared byte for byte.
step "build benzine with --features mpi"
cargo build --release -p benzine-cli --features mpi
bin=${CARGO_TARGET_DIR:-target}/release/benzine
[ -x "$bin" ] || fail "cannot find $bin"
bin=$(realpath "$bin")
ref=$(realpath -m ../shared/reference/gasoline-tests/forces)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
passed=0
failed=0
check() { # name, then the two files that must be identical
  if cmp -s "$2" "$3"; then passed=$((passed + 1)); echo "ok: $1";
  else failed=$((failed + 1)); echo "FAILED: $1 ($2 and $3 differ)"; fi
}
cases_forces=()
if [ -f "$ref/lambs.00200_subsamp_30K" ]; then
  cases_forces+=("np|")
  cases_forces+=("periodic|--periodic 1")
  # Order 6 reads other ranks' order-5/6 moments through their own cache.
  cases_forces+=("periodic6|--periodic 1 --order 6")
  # The relative criterion: a first pass at theta, then the criterion.
  cases_forces+=("relative|--theta 1.0 --rel-tol 0.001")
elif [ -n "${CI:-}" ] || [ "${BENZINE_REQUIRE_REFERENCE:-}" = 1 ]; then
  fail "reference data $ref/lambs.00200_subsamp_30K not found (required under \$CI)"
else
  # Counted as skipped, in scripts/test.sh's summary too.
  echo "mpi-tests: SKIPPED: reference data $ref not found: the 4 lambs force-parity cases"
  [ -z "${BENZINE_SKIP_LOG:-}" ] \
    || echo "mpi-tests lambs-force-parity (4 cases x np 1..$max_np): reference data $ref/lambs.00200_subsamp_30K not found" >>"$BENZINE_SKIP_LOG"
fi
"$bin" ic plummer --n 20000 --eps 0.01 --seed 3 -o "$work/plummer.std"
cat >"$work/plummer.toml" <<TOML
[run]
input = "plummer.std"
output = "out"
n_steps = 4
dt = 0.0625
max_rung = 4
eta = 0.1
[gravity]
softening = 0.01
TOML
for np in $(seq 1 "$max_np"); do
  for entry in "${cases_forces[@]}"; do
    IFS='|' read -r name extra <<<"$entry"
    # shellcheck disable=SC2086
    "$bin" forces "$ref/lambs.00200_subsamp_30K" --soft 0 $extra --ranks "$np" -o "$work/t$np$name" 2>/dev/null
    # shellcheck disable=SC2086
    timeout "$limit" mpirun "${mpirun_args[@]}" -np "$np" "$bin" forces "$ref/lambs.00200_subsamp_30K" --soft 0 $extra -o "$work/m$np$name"
    check "lambs $name forces, np $np = threads $np (acc)" "$work/t$np$name.acc" "$work/m$np$name.acc"
    check "lambs $name forces, np $np = threads $np (pot)" "$work/t$np$name.pot" "$work/m$np$name.pot"
  done
  mkdir -p "$work/t$np" "$work/m$np"
  cp "$work/plummer.std" "$work/plummer.toml" "$work/t$np/"
  cp "$work/plummer.std" "$work/plummer.toml" "$work/m$np/"
  (cd "$work/t$np" && "$bin" run plummer.toml --ranks "$np" >/dev/null)
  (cd "$work/m$np" && timeout "$limit" mpirun "${mpirun_args[@]}" -np "$np" "$bin" run plummer.toml >/dev/null)
  check "Plummer run with rungs, np $np = threads $np" "$work/t$np/out.000004" "$work/m$np/out.000004"
done
echo "mpi physics parity: $passed passed, $failed failed"
[ "$failed" = 0 ] || fail "physics under MPI differs from the threads backend"

step "MPI tests passed (np 1..$max_np)"
