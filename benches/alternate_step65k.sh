#!/usr/bin/env bash
# Time two builds of the `step65k` example alternately, so that a noisy
# shared machine slows both alike, and print each one's minimum and median
# wall time of build + moments + walk.
#
#   benches/alternate_step65k.sh ROUNDS BINARY_A BINARY_B [VAR=VALUE ...]
#
# The VAR=VALUE pairs go to both runs (THETA, N, NG, ...; see the example's
# docs); each run takes REPS=3 force calculations. Build a binary with
# `cargo build --release -p benzine-tree --example step65k` and copy
# `target/release/examples/step65k` aside before changing the code.
# docs/gravity.md, "The pair kernels", quotes its output.
set -euo pipefail
if [ $# -lt 3 ]; then
    sed -n '2,12p' "$0" >&2
    exit 2
fi
rounds=$1
a=$2
b=$3
shift 3
for _ in $(seq "$rounds"); do
    for bin in "$a" "$b"; do
        t=$(env "$@" REPS=3 "$bin" | grep -o 'walk [0-9.]* s' | awk '{print $2}')
        echo "$bin $t"
    done
done | python3 -c '
import statistics, sys
times = {}
for line in sys.stdin:
    name, t = line.split()
    times.setdefault(name, []).append(float(t))
for name, v in times.items():
    print(f"{name}: min {min(v):.4f} s, median {statistics.median(v):.4f} s over {len(v)} runs")
'
