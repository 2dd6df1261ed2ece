#!/usr/bin/env bash
# Samples of the walk's parts per sample of the particle-cell kernel
# (`eval_pc_mixed_wide`, the same work in every layout), so that runs on a
# host whose speed drifts compare within themselves (docs/parallel.md,
# "Sums in registers").
#
#   benches/kernel_ratios.sh one BINARY    # 1 rank x 2 threads
#   benches/kernel_ratios.sh two BINARY    # 2 MPI ranks x 1 thread (both ranks summed)
#
# BINARY is `mpi_scale` (`cargo build --release -p benzine-tree --features
# benzine-mdl/mpi --example mpi_scale`); needs `perf`.
set -euo pipefail
mode=${1:?one or two}
bin=$(realpath "${2:?binary}")
dir=$(mktemp -d)
if [ "$mode" = one ]; then
    REPS=3 RAYON_NUM_THREADS=2 perf record -q -F 1999 -o "$dir/perf.0.data" "$bin" > /dev/null
else
    mpirun --allow-run-as-root -np 2 --bind-to none -x REPS=3 -x RAYON_NUM_THREADS=1 \
        bash -c "exec perf record -q -F 1999 -o $dir/perf.\$OMPI_COMM_WORLD_RANK.data $bin" > /dev/null
fi
for f in "$dir"/perf.*.data; do
    perf report -i "$f" --no-children --show-nr-samples --sort sym 2> /dev/null \
        | grep -v '^#' | grep -v '^$' | awk '{n=$2; $1=""; $2=""; print n"\t"$0}'
done | python3 -c '
import collections, sys
d = collections.Counter()
for line in sys.stdin:
    n, s = line.split("\t", 1)
    d[s.strip().split("] ", 1)[-1]] += int(n)
pc = d["benzine_tree::walk::eval_pc_mixed_wide"]
parts = [("traverse", "benzine_tree::walk::GroupWalk::traverse"),
         ("eval_pp", "benzine_tree::walk::eval_pp"),
         ("eval_pp_far", "benzine_tree::walk::eval_pp_far"),
         ("eval_pc_mixed", "benzine_tree::walk::eval_pc_mixed"),
         ("memmove", "__memmove_avx512_unaligned_erms"),
         ("slot_of", "benzine_mdl::mpi::MpiReadCache<T>::slot_of")]
out = ["all %.3f" % (sum(d.values()) / pc)] + ["%s %.3f" % (k, d[s] / pc) for k, s in parts]
print(" ".join(out) + " (samples per pc-kernel sample)")
'
rm -rf "$dir"
