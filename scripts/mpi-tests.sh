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

# $MPI_SUITE_BIN: the suite's binary from the caller's build with the MPI
# backend (scripts/test.sh passes its workspace test build's, whose clippy
# already covered --features mpi); else clippy and a build here.
if [ -n "${MPI_SUITE_BIN:-}" ]; then
  suite=$MPI_SUITE_BIN
else
  step "cargo clippy -p benzine-mdl --features mpi --all-targets -D warnings"
  cargo clippy -p benzine-mdl --features mpi --all-targets -- -D warnings

  step "build the MDL suite with --features mpi"
  suite=$(cargo test -p benzine-mdl --features mpi --test suite --no-run --message-format=json \
    | grep -o '"executable":"[^"]*"' | tail -n 1 | cut -d'"' -f4)
fi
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
# trees and hence the outputs are identical: compared byte for byte, the
# runs by their float64 state (the checkpoint at the last step: every
# particle's position, velocity, acceleration, potential, rung and gas
# fields), not only the float32 snapshot.
# The binary: $BENZINE_BIN when it is given (scripts/test.sh passes the
# one its test build made with --features mpi,hdf5, so CI builds the
# workspace once), else a release build made here.
if [ -n "${BENZINE_BIN:-}" ]; then
  bin=$BENZINE_BIN
  "$bin" --version | grep -q . || fail "BENZINE_BIN=$bin does not run"
else
  step "build benzine with --features mpi,hdf5"
  cargo build --release -p benzine-cli --features mpi,hdf5
  bin=${CARGO_TARGET_DIR:-target}/release/benzine
fi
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
u64_at() { od -An -t u8 -j "$2" -N 8 "$1" | tr -d ' '; } # file, offset
records_at() { # checkpoint: the offset of its particle records (crates/integrate/src/checkpoint.rs)
  local r l
  r=$(u64_at "$1" 88)
  l=$(u64_at "$1" 104)
  echo $(((112 + 8 * r + l + 7) / 8 * 8))
}
state() { # checkpoint, output: its state alone, without the parameter text
  # (which names the threads backend's --ranks) or the checksum: step,
  # times, the energy-check state, particle counts, and every particle
  # record (layout version 5).
  local r at size
  r=$(u64_at "$1" 88)
  at=$(records_at "$1")
  size=$(stat -c %s "$1")
  {
    head -c 104 "$1" | tail -c +25
    head -c $((112 + 8 * r)) "$1" | tail -c +113
    # head first: tail reads all it is given, so no SIGPIPE under
    # pipefail (tail | head killed tail when head stopped early, seen on
    # a 1 MB checkpoint).
    head -c $((size - 8)) "$1" | tail -c +$((at + 1))
  } >"$2"
}
check_state() { # name, then the two checkpoints whose states must be identical
  if [ ! -s "$2" ] || [ ! -s "$3" ]; then
    failed=$((failed + 1)); echo "FAILED: $1 (no checkpoint $2 or $3)"; return
  fi
  state "$2" "$2.state"
  state "$3" "$3.state"
  check "$1 (float64 state)" "$2.state" "$3.state"
}
one_ulp() { # checkpoint, output: the same with one ulp more or less in the
  # x velocity of its first particle (the lowest bit of that f64 flipped;
  # a record starts with 3 f64 of position)
  local at b
  at=$(($(records_at "$1") + 24))
  b=$(od -An -t u1 -j "$at" -N 1 "$1" | tr -d ' ')
  cp "$1" "$2"
  # shellcheck disable=SC2059
  printf "$(printf '\\%03o' $((b ^ 1)))" | dd of="$2" bs=1 seek="$at" conv=notrunc status=none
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
checkpoint_interval = 4
[gravity]
softening = 0.01
TOML
# GASOLINE's SPH problems, shortened (issue 17): the Sod tube (periodic
# 30 x 2 x 2, no gravity, one rung) for 3 steps, the Evrard collapse
# (gravity and gas, fast gas, up to 10 rungs) for 2, each checkpointed
# at its last step.
sph=$(realpath -m ../shared/reference/flatiron-tests)
cases_sph=()
if [ -f "$sph/sod_shocktube/shocktube.param" ]; then
  cases_sph+=("sod|sod_shocktube|shocktube|shocktube.std|3")
  cases_sph+=("evrard|evrardcollapse|evrardcollapse|evrardcollapse_28721.std|2")
  # The same with ChaNGa's SPH build, which made the Evrard reference
  # (docs/sph.md): the gather density, RT forces, signal-velocity viscosity.
  cases_sph+=("evrard-changa|evrardcollapse|evrardcollapse|evrardcollapse_28721.std|2|--set gas.kernel=wendland_c4 --set gas.density_form=gather --set gas.force_form=rtforce --set gas.viscosity=signal_velocity")
else
  echo "mpi-tests: reference data $sph not found: SPH parity skipped"
fi
for entry in "${cases_sph[@]}"; do
  IFS='|' read -r name folder base input steps _ <<<"$entry"
  mkdir -p "$work/$name"
  cp "$sph/$folder/$input" "$work/$name/"
  sed -E -e "s/^nSteps([[:space:]]*)=.*/nSteps = $steps/" \
    -e "s/^iCheckInterval([[:space:]]*)=.*/iCheckInterval = $steps/" \
    "$sph/$folder/$base.param" >"$work/$name/$base.param"
  grep -q "^nSteps = $steps\$" "$work/$name/$base.param" || fail "$name: nSteps not overridden"
done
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
  check_state "Plummer run with rungs, np $np = threads $np" "$work/t$np/out.chk" "$work/m$np/out.chk"
  for entry in "${cases_sph[@]}"; do
    IFS='|' read -r name folder base input steps extra <<<"$entry"
    for b in t m; do
      rm -rf "$work/$b$np$name"
      cp -r "$work/$name" "$work/$b$np$name"
    done
    # shellcheck disable=SC2086
    (cd "$work/t$np$name" && "$bin" run "$base.param" $extra --ranks "$np" >/dev/null)
    # shellcheck disable=SC2086
    (cd "$work/m$np$name" && timeout "$limit" mpirun "${mpirun_args[@]}" -np "$np" "$bin" run "$base.param" $extra >/dev/null)
    snap=$(printf '%s.%06d' "$base" "$steps")
    check "$name, $steps steps, np $np = threads $np (snapshot)" "$work/t$np$name/$snap" "$work/m$np$name/$snap"
    check_state "$name, $steps steps, np $np = threads $np" "$work/t$np$name/$base.chk" "$work/m$np$name/$base.chk"
  done
done
# --- Halos across ranks (issue 13) ---------------------------------------
# A comoving box with the analysis at its last step: every rank links its
# own particles and the classes are merged across ranks
# (benzine_analysis::fof::fof_on_ranks), so the catalogue, the power
# spectrum and the float64 state agree byte for byte with the threads
# backend. 16^3 dark matter in 8 Mpc/h from z = 49 to 3 in 2 base steps
# (rungs to 2): 15 to 17 groups of >= 5 particles (the run differs with the
# rank count), about 3 CPU-s a run.
"$bin" ic cosmo --n-grid 16 --box 8 --z-start 49 --seed 1 -o "$work/halos.std" >/dev/null
for np in $(seq 1 "$max_np"); do
  for b in t m; do
    d="$work/halos-$b$np"
    mkdir -p "$d"
    cp "$work/halos.std" "$d/"
    sed -e 's/^n_steps = .*/n_steps = 2\noutput_interval = 2\ncheckpoint_interval = 2\nmax_rung = 2/' \
      -e 's/^redshift_final = .*/redshift_final = 3.0/' -e 's/^output = .*/output = "h"/' \
      "$work/halos.std.toml" >"$d/h.toml"
    printf '\n[analysis]\nenabled = true\nmin_members = 5\nimage_pixels = 0\npk_grid = 16\n' >>"$d/h.toml"
  done
  (cd "$work/halos-t$np" && "$bin" run h.toml --ranks "$np" >/dev/null)
  (cd "$work/halos-m$np" && timeout "$limit" mpirun "${mpirun_args[@]}" -np "$np" "$bin" run h.toml >/dev/null)
  rows=$(($(wc -l <"$work/halos-t$np/h.000002.halos.csv") - 2))
  if [ "$rows" -lt 5 ]; then
    failed=$((failed + 1)); echo "FAILED: halos np $np: only $rows groups in the catalogue (want >= 5)"
  fi
  check "halos across ranks, np $np = threads $np (catalogue)" "$work/halos-t$np/h.000002.halos.csv" "$work/halos-m$np/h.000002.halos.csv"
  check "halos across ranks, np $np = threads $np (P(k))" "$work/halos-t$np/h.000002.pk.csv" "$work/halos-m$np/h.000002.pk.csv"
  check_state "halos across ranks, np $np = threads $np" "$work/halos-t$np/h.chk" "$work/halos-m$np/h.chk"
done
# --set took effect: ChaNGa's build is another calculation.
if [ -f "$work/t1evrard/evrardcollapse.000002" ]; then
  if cmp -s "$work/t1evrard/evrardcollapse.000002" "$work/t1evrard-changa/evrardcollapse.000002"; then
    failed=$((failed + 1)); echo "FAILED: evrard with ChaNGa's build (--set) wrote the default build's snapshot"
  else
    passed=$((passed + 1)); echo "ok: evrard with ChaNGa's build (--set) differs from the default build"
  fi
fi
# The state comparison sees one ulp of one velocity.
one_ulp "$work/t1/out.chk" "$work/t1/out-ulp.chk"
state "$work/t1/out.chk" "$work/t1/out.chk.state"
state "$work/t1/out-ulp.chk" "$work/t1/out-ulp.chk.state"
if cmp -s "$work/t1/out.chk.state" "$work/t1/out-ulp.chk.state"; then
  failed=$((failed + 1)); echo "FAILED: one ulp of one velocity went unseen by the state comparison"
else
  passed=$((passed + 1)); echo "ok: one ulp of one velocity makes the state comparison fail"
fi
# --- HDF5 snapshots, one file per rank (issue 12) -----------------------
# Under MPI with run.snapshot_files = "per_rank", rank K writes its own
# particles to NAME.K.hdf5. The set, read through its base name, must be
# the one-file snapshot of the same run (the threads backend, same ranks,
# one file): `benzine convert` of both to Tipsy gives the same bytes, and a
# run from the set (under MPI) and one from the one file (threads) end in
# the same float64 state. A missing file is an error naming it. (The
# library's test crates/cli/tests/hdf5.rs compares the float64 values of
# the two readings directly, on the threads backend.)
"$bin" ic plummer --n 3000 --eps 0.02 --seed 5 -o "$work/small.std"
for np in 2 3; do
  [ "$np" -le "$max_np" ] || continue
  d="$work/h5-$np"
  mkdir -p "$d"
  cp "$work/small.std" "$d/"
  for name in s m rs rm; do
    case $name in
      s) input=small.std files=single format=hdf5 steps=2 ;;
      m) input=small.std files=per_rank format=hdf5 steps=2 ;;
      rs) input=s.000002.hdf5 files=single format=tipsy steps=1 ;;
      rm) input=m.000002.hdf5 files=single format=tipsy steps=1 ;;
    esac
    cat >"$d/$name.toml" <<TOML
[run]
input = "$input"
output = "$name"
n_steps = $steps
dt = 0.03125
max_rung = 3
eta = 0.1
checkpoint_interval = $steps
snapshot_format = "$format"
snapshot_files = "$files"
[gravity]
softening = 0.02
TOML
  done
  (cd "$d" && "$bin" run s.toml --ranks "$np" >/dev/null)
  (cd "$d" && timeout "$limit" mpirun "${mpirun_args[@]}" -np "$np" "$bin" run m.toml >/dev/null 2>"$d/m.err")
  # The run names the set's files, not its base name.
  want="wrote m.000002.0.hdf5 to m.000002.$((np - 1)).hdf5 (one file per rank)"
  if grep -qxF "$want" "$d/m.err"; then
    passed=$((passed + 1)); echo "ok: np $np per-rank HDF5: the run names the files"
  else
    failed=$((failed + 1)); echo "FAILED: np $np per-rank HDF5: no line '$want' in the run's messages:"; cat "$d/m.err"
  fi
  missing=""
  for k in $(seq 0 $((np - 1))); do
    [ -f "$d/m.000002.$k.hdf5" ] || missing="$missing m.000002.$k.hdf5"
  done
  if [ -n "$missing" ] || [ -e "$d/m.000002.hdf5" ]; then
    failed=$((failed + 1)); echo "FAILED: np $np per-rank HDF5: files missing ($missing) or a one-file snapshot written"
    continue
  fi
  passed=$((passed + 1)); echo "ok: np $np per-rank HDF5: m.000002.0..$((np - 1)).hdf5 written"
  "$bin" convert "$d/m.000002.hdf5" "$d/m.std" 2>/dev/null
  "$bin" convert "$d/s.000002.hdf5" "$d/s.std" 2>/dev/null
  check "np $np per-rank HDF5 set = one file (convert to Tipsy)" "$d/s.std" "$d/m.std"
  (cd "$d" && "$bin" run rs.toml --ranks "$np" >/dev/null)
  (cd "$d" && timeout "$limit" mpirun "${mpirun_args[@]}" -np "$np" "$bin" run rm.toml >/dev/null)
  check_state "np $np run from the per-rank set = run from the one file" "$d/rs.chk" "$d/rm.chk"
  rm "$d/m.000002.$((np - 1)).hdf5"
  if "$bin" info "$d/m.000002.hdf5" >"$d/info.log" 2>&1 \
    || ! grep -q "m.000002.$((np - 1)).hdf5.*missing" "$d/info.log"; then
    failed=$((failed + 1)); echo "FAILED: np $np: a set without its last file"; cat "$d/info.log"
  else
    passed=$((passed + 1)); echo "ok: np $np: a set without its last file is an error naming it"
  fi
done
echo "mpi physics parity: $passed passed, $failed failed"
[ "$failed" = 0 ] || fail "physics under MPI differs from the threads backend"

step "MPI tests passed (np 1..$max_np)"
