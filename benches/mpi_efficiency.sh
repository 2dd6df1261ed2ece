#!/usr/bin/env bash
# Issue 15's parallel efficiency: 2 MPI ranks x 1 thread against 1 rank x
# 2 threads on the 10^6 Plummer force calculation (`mpi_scale`), run
# alternately so that a noisy shared machine slows both alike.
#
#   benches/mpi_efficiency.sh ROUNDS [BINARY] [REPS]
#
# BINARY defaults to target/release/examples/mpi_scale, built with
# `cargo build --release -p benzine-tree --features benzine-mdl/mpi --example mpi_scale`.
# Each run makes REPS (default 3) calculations per set of domains. Per
# round it prints the efficiency t(1 x 2) / t(2 x 1) of the first
# calculation (fresh pages for every array) and of the best later one
# (the arrays kept from the call before, as in a run's later steps), for
# 2 x 1 on domains cut by count and by the first call's interactions;
# then the medians. docs/parallel.md quotes its output.
set -euo pipefail
rounds=${1:?rounds}
bin=${2:-target/release/examples/mpi_scale}
reps=${3:-3}
for r in $(seq "$rounds"); do
    one=$(REPS=$reps RAYON_NUM_THREADS=2 "$bin" | grep -o 'gravity [0-9.]* s' | awk '{print $2}' | paste -sd,)
    two=$(mpirun --allow-run-as-root -np 2 --bind-to none -x REPS="$reps" -x RAYON_NUM_THREADS=1 "$bin" \
        | grep -o 'gravity [0-9.]* s' | awk '{print $2}' | paste -sd,)
    echo "$r 1x2 $one 2x1 $two"
done | REPS=$reps python3 -c '
import os, statistics, sys
reps = int(os.environ["REPS"])
cols = {k: [] for k in ("count first", "count later", "inter first", "inter later")}
for line in sys.stdin:
    f = line.split()
    one = [float(x) for x in f[2].split(",")]
    two = [float(x) for x in f[4].split(",")]
    count, inter = two[:reps], two[reps:]
    later = lambda t: min(t[1:]) if len(t) > 1 else float("nan")
    row = {
        "count first": one[0] / count[0],
        "count later": later(one) / later(count),
        "inter first": one[0] / inter[0],
        "inter later": later(one) / later(inter),
    }
    for k, v in row.items():
        cols[k].append(v)
    print(f"round {f[0]}: 1x2 {f[2]} s; 2x1 by count {f[4]} s; " +
          ", ".join(f"{k} {100 * v:.1f} %" for k, v in row.items()), flush=True)
print("medians: " + ", ".join(f"{k} {100 * statistics.median(v):.1f} %" for k, v in cols.items()))
'
