#!/usr/bin/env bash
# The time of each force calculation of a run, split into the tree build,
# gravity and the SPH phases (neighbours, density, forces), with the
# active particles, the active gas and the gas given a new density.
# The timers are not in the program: force_timings.patch (beside this
# script) adds them to a copy of HEAD in a scratch worktree, which is
# built there (a few minutes), then `benzine run ARGS...` runs in the
# current directory and one line per force calculation is printed:
#
#   active tree_s gravity_s gas_active gas_new_density nb_s density_s forces_s sph_s
#
#   benches/force_timings.sh p.toml --set run.eta=0.2
#
# docs/analysis.md, "The default run, timed", quotes it (p.toml: the
# default run's cosmo.toml from its step-96 snapshot, 4 base steps,
# `[analysis]` off).
set -euo pipefail
if [ $# -lt 1 ]; then
    sed -n '2,17p' "$0" >&2
    exit 2
fi
repo=$(git -C "$(dirname "$0")" rev-parse --show-toplevel)
wt=$(mktemp -d)
trap 'git -C "$repo" worktree remove --force "$wt" > /dev/null 2>&1 || true' EXIT
git -C "$repo" worktree add --detach "$wt" HEAD > /dev/null
git -C "$wt" apply "$repo/benches/force_timings.patch"
(cd "$wt" && cargo build --release -p benzine-cli >&2)
log=$(mktemp)
BZ_T=1 "$wt/target/release/benzine" run "$@" > /dev/null 2> "$log"
# Three stderr lines per calculation: CALC, SPH, HYDRO.
grep -E '^(CALC|SPH|HYDRO) ' "$log" | paste -d' ' - - - |
    awk '{print $3, $5, $7, $10, $12, $14, $16, $18, $20}'
rm -f "$log"
