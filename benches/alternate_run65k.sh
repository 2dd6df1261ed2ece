#!/usr/bin/env bash
# Issue 15's measure as the peers were timed: 16 all-active steps of the
# 65,536-particle Plummer sphere (G = M = a = 1, eps 0.005) with
# `benzine run`, read from the log's per-step wall time (steps 2-16; the
# first force calculation, before the loop, is not a step). Each setting
# is a string of `--set` options; the settings run in turn ROUNDS times,
# so a noisy machine slows all alike, and each run prints the minimum and
# median step.
#
#   benches/alternate_run65k.sh ROUNDS BENZINE "SETTING" ["SETTING" ...]
#   benches/alternate_run65k.sh 2 target/release/benzine \
#       "--set gravity.theta=0.8" \
#       "--set gravity.theta=1.0 --set gravity.rel_tol=0.02"
#
# docs/gravity.md, "The relative criterion with walk groups", quotes it.
set -euo pipefail
if [ $# -lt 3 ]; then
    sed -n '2,15p' "$0" >&2
    exit 2
fi
rounds=$1
benzine=$(realpath "$2")
shift 2
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cd "$dir"
"$benzine" ic plummer --n 65536 --eps 0.005 -o p65.std > /dev/null
cat > p65.toml <<'EOF'
[run]
input = "p65.std"
output = "p65"
n_steps = 16
dt = 0.001
max_rung = 0
eps_acc_step = false
output_interval = 0
log_interval = 1
EOF
for _ in $(seq "$rounds"); do
    for setting in "$@"; do
        # shellcheck disable=SC2086 # the setting is a list of options
        "$benzine" run p65.toml $setting > run.log 2>&1
        grep -o 'wall [0-9.]*s' run.log | tail -n 15 | tr -d 'wals ' | sort -n |
            awk -v s="$setting" '{t[NR] = $1} END {printf "%s: min %s s, median %s s\n", s, t[1], t[8]}'
    done
done
