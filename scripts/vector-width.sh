#!/usr/bin/env bash
# "The same bits for any vector width" (README, docs/gravity.md), tested:
# the program crates/integrate/examples/vector_bits.rs built for this CPU
# (-C target-cpu=native, from .cargo/config.toml) and built portable (no
# target-cpu: baseline x86-64, SSE2) must write byte-identical files: the
# float64 forces of the tree walk at orders 1, 4 and 6, with the relative
# criterion, periodic (Ewald), in double precision and by the cell-cell
# walk; the float64 state after every step of a gravity run on rungs; and
# the float64 gas state (u, rho, du/dt, metals too) after every step of two
# short SPH runs. The interaction loops are written as independent
# per-lane arithmetic with no fused multiply-adds or reassociated sums, so
# the vector width must not change a bit; this is what catches a change
# that breaks that.
#
#   scripts/vector-width.sh
#   scripts/vector-width.sh --build-portable   the portable build alone
#                                              (scripts/test.sh runs it in
#                                              the background, early)
#
# Both sides are built with the same profile settings (the dev profile's,
# which the test profile inherits: Cargo.toml), so that they differ in
# target-cpu alone; the script checks that from cargo's JSON messages. The
# portable build goes to $CARGO_TARGET_DIR/portable (default
# target/portable), so it does not disturb the native one; it needs
# benzine-integrate and its dependencies only (not the CLI with HDF5:
# docs/ci.md, stop 26). The native side is the example named in
# $VECTOR_BITS_JSON when set (cargo's JSON messages of a build that made
# it: scripts/test.sh passes its `cargo build --example vector_bits`'s), else a dev
# build of the example for this CPU. VECTOR_BITS_BIN=PROGRAM overrides the
# native side with no profile check (to try the check on a changed
# program).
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
example=(-p benzine-integrate --example vector_bits)
messages=$(mktemp)
trap 'rm -f "$messages"' EXIT
# The example's artifact in cargo's JSON messages (file $1): its path and,
# on the next line, its profile's settings (opt-level, debug info,
# assertions).
artifact() {
  python3 -c '
import json, sys
for line in open(sys.argv[1]):
    m = json.loads(line)
    t = m.get("target", {})
    if m.get("reason") == "compiler-artifact" and t.get("name") == "vector_bits" \
            and "example" in t.get("kind", []) and m.get("executable"):
        print(m["executable"])
        print(json.dumps(m["profile"], sort_keys=True))
        break' "$1"
}

if [ "$build_only" = 1 ]; then
  : # the native side is not needed yet
elif [ -n "${VECTOR_BITS_BIN:-}" ]; then
  native=$VECTOR_BITS_BIN
  native_profile=
else
  if [ -z "${VECTOR_BITS_JSON:-}" ]; then
    step "dev build of vector_bits for this CPU (target-cpu=native)"
    cargo build --profile dev "${example[@]}" --message-format=json-render-diagnostics >"$messages"
    VECTOR_BITS_JSON=$messages
  fi
  { read -r native && read -r native_profile; } < <(artifact "$VECTOR_BITS_JSON") ||
    fail "$VECTOR_BITS_JSON names no vector_bits example"
fi
if [ "$build_only" = 0 ] && [ ! -x "$native" ]; then
  fail "the native side $native is no program"
fi

step "portable dev build of vector_bits (no target-cpu) into $target/portable"
start=$(date +%s)
CARGO_ENCODED_RUSTFLAGS="" CARGO_TARGET_DIR="$target/portable" \
  cargo build --profile dev "${example[@]}" --message-format=json-render-diagnostics >"$messages"
echo "portable build: $(($(date +%s) - start)) s"
{ read -r portable && read -r portable_profile; } < <(artifact "$messages") ||
  fail "the portable build made no vector_bits example"
[ "$build_only" = 0 ] || exit 0
if [ -n "$native_profile" ] && [ "$native_profile" != "$portable_profile" ]; then
  fail "the native side was built with $native_profile, the portable side with $portable_profile: they must differ in target-cpu alone"
fi

if cmp -s "$native" "$portable"; then
  # Nothing to compare: this CPU's native target is the baseline.
  echo "vector-width: the two builds are the same binary on this CPU; nothing to compare"
  exit 0
fi

work=$(mktemp -d)
trap 'rm -rf "$work" "$messages"' EXIT

step "forces, a gravity run and two SPH runs, native against portable"
# The two run side by side (2 rayon threads each; the portable one takes
# the longer, its kernels being scalar).
declare -A bins=([native]="$native" [portable]="$portable") pids
for b in native portable; do
  mkdir "$work/$b"
  "${bins[$b]}" "$work/$b" >"$work/$b.log" 2>&1 &
  pids[$b]=$!
done
for b in native portable; do
  wait "${pids[$b]}" || { cat "$work/$b.log"; fail "the $b vector_bits failed"; }
  echo "$b: $(grep -v '^wrote ' "$work/$b.log" | paste -sd ';' | sed 's/;/; /g')"
done

passed=0
failed=0
# Every file either side wrote; one missing on a side is a failure.
while read -r name; do
  a=$work/native/$name
  b=$work/portable/$name
  if [ ! -e "$a" ] || [ ! -e "$b" ]; then
    failed=$((failed + 1)); echo "FAILED: $name written by one side only"
  elif cmp -s "$a" "$b"; then
    passed=$((passed + 1))
  else
    failed=$((failed + 1))
    echo "FAILED: $name differs ($(cmp "$a" "$b" 2>&1 | head -1 | sed "s|$work/||g"))"
  fi
done < <( (cd "$work/native" && ls; cd "$work/portable" && ls) | sort -u)

echo "vector width: $passed files identical, $failed differ"
[ "$failed" = 0 ] || fail "the portable build's results differ from the native build's"
[ "$passed" -gt 0 ] || fail "nothing was compared"
