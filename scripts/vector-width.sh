#!/usr/bin/env bash
# "The same bits for any vector width" (README, docs/gravity.md), tested:
# the release `benzine` built for this CPU (-C target-cpu=native, from
# .cargo/config.toml) and built portable (no target-cpu: baseline x86-64,
# SSE2) must write byte-identical forces and a byte-identical short run
# (its float64 checkpoint, its snapshot and its log lines less the wall
# times). The interaction loops are written as independent per-lane
# arithmetic with no fused multiply-adds or reassociated sums, so the
# vector width must not change a bit; this is what catches a change that
# breaks that.
#
#   scripts/vector-width.sh
#   scripts/vector-width.sh --build-portable   the portable build alone
#                                              (scripts/test.sh runs it in
#                                              the background, early)
#
# The portable build goes to $CARGO_TARGET_DIR/portable (default
# target/portable), so it does not disturb the native one; it is a full
# release build of the CLI and its dependencies (a few minutes the first
# time), without MPI. The native side is $BENZINE_BIN when set, else a
# release build with the MPI step's features (mpi, and hdf5 where HDF5 is
# installed), which is then reused.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
fail() { printf 'vector-width: FAILED: %s\n' "$*" >&2; exit 1; }

build_only=0
case "${1:-}" in
  "") ;;
  --build-portable) build_only=1 ;;
  *) fail "unknown option $1 (the only one is --build-portable)" ;;
esac

target=${CARGO_TARGET_DIR:-target}
features=()
if command -v mpirun >/dev/null 2>&1; then
  # The MPI step's feature set (scripts/mpi-tests.sh: mpi,hdf5), so that
  # its build is reused rather than redone.
  if [ -e /usr/include/hdf5/serial/hdf5.h ] || [ -e /usr/include/hdf5.h ]; then
    features=(--features mpi,hdf5)
  else
    features=(--features mpi)
  fi
fi

# The native side: $BENZINE_BIN when given (scripts/test.sh passes its
# test build's binary, and BENZINE_PROFILE=dev: the profile it was built
# in, which the portable build then uses too, so that the two differ in
# target-cpu alone), else a release build.
profile=${BENZINE_PROFILE:-release}
case $profile in
  release) profile_dir=release ;;
  dev) profile_dir=debug ;;
  *) fail "BENZINE_PROFILE=$profile: must be release or dev" ;;
esac
if [ "$build_only" = 1 ]; then
  : # the native side is not needed yet
elif [ -n "${BENZINE_BIN:-}" ]; then
  native=$(realpath "$BENZINE_BIN")
else
  [ "$profile" = release ] || fail "BENZINE_PROFILE=$profile needs BENZINE_BIN"
  step "release build for this CPU (target-cpu=native)"
  cargo build --release -p benzine-cli "${features[@]}"
  native=$(realpath "$target/release/benzine")
fi

step "portable $profile build (no target-cpu) into $target/portable"
start=$(date +%s)
# Without MPI (the comparisons run on threads), so that it does not build
# the MPI bindings again; with HDF5 where the native side has it.
portable_features=()
if [ -e /usr/include/hdf5/serial/hdf5.h ] || [ -e /usr/include/hdf5.h ]; then
  portable_features=(--features hdf5)
fi
CARGO_ENCODED_RUSTFLAGS="" CARGO_TARGET_DIR="$target/portable" \
  cargo build --profile "$profile" -p benzine-cli "${portable_features[@]}"
echo "portable build: $(($(date +%s) - start)) s"
portable=$(realpath "$target/portable/$profile_dir/benzine")
[ "$build_only" = 0 ] || exit 0

if cmp -s "$native" "$portable"; then
  # Nothing to compare: this CPU's native target is the baseline.
  echo "vector-width: the two builds are the same binary on this CPU; nothing to compare"
  exit 0
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
passed=0
failed=0
check() { # name, then the two files that must be identical
  if cmp -s "$2" "$3"; then passed=$((passed + 1)); echo "ok: $1";
  else failed=$((failed + 1)); echo "FAILED: $1 ($2 and $3 differ)"; fi
}

step "forces and a short run, native against portable"
for b in native portable; do
  mkdir -p "$work/$b"
done
declare -A bins=([native]="$native" [portable]="$portable")
for b in native portable; do
  "${bins[$b]}" ic plummer --n 20000 --eps 0.01 --seed 3 -o "$work/$b/plummer.std"
  "${bins[$b]}" ic uniform --n 20000 --seed 4 -o "$work/$b/uniform.std"
  # The run is smaller: the portable binary runs it about 7 times slower.
  "${bins[$b]}" ic plummer --n 8000 --eps 0.01 --seed 5 -o "$work/$b/small.std"
done
check "ic plummer" "$work/native/plummer.std" "$work/portable/plummer.std"
check "ic uniform" "$work/native/uniform.std" "$work/portable/uniform.std"
check "ic plummer (small)" "$work/native/small.std" "$work/portable/small.std"

# name | input | options: the walk's kernels at each order, the Ewald sum
# and the relative criterion.
cases=(
  "order4|plummer|"
  "order1|plummer|--order 1 --theta 0.5"
  "order6|plummer|--order 6"
  "reltol|plummer|--theta 1.0 --rel-tol 0.001"
  "periodic6|uniform|--periodic 1 --order 6"
)
for entry in "${cases[@]}"; do
  IFS='|' read -r name input extra <<<"$entry"
  for b in native portable; do
    # shellcheck disable=SC2086
    "${bins[$b]}" forces "$work/$b/$input.std" $extra --threads 2 -o "$work/$b/$name" 2>/dev/null
  done
  check "forces $name (acc)" "$work/native/$name.acc" "$work/portable/$name.acc"
  check "forces $name (pot)" "$work/native/$name.pot" "$work/portable/$name.pot"
done

for b in native portable; do
  cat >"$work/$b/run.toml" <<TOML
[run]
input = "small.std"
output = "out"
n_steps = 4
dt = 0.0625
max_rung = 4
eta = 0.1
checkpoint_interval = 4
[gravity]
softening = 0.01
TOML
  (cd "$work/$b" && "${bins[$b]}" run run.toml --threads 2 | sed 's/ wall .*//' >log)
done
check "run: float64 checkpoint after 4 steps" "$work/native/out.chk" "$work/portable/out.chk"
check "run: snapshot after 4 steps" "$work/native/out.000004" "$work/portable/out.000004"
check "run: log lines (energies, momenta, rungs)" "$work/native/log" "$work/portable/log"

echo "vector width: $passed passed, $failed failed"
[ "$failed" = 0 ] || fail "the portable build's results differ from the native build's"
[ "$passed" -gt 0 ] || fail "nothing was compared"
