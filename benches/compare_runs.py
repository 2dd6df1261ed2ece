#!/usr/bin/env python3
"""Compare cosmological runs of one box against a reference run at z_end.

Each argument is an output folder of `benzine demo cosmo` or of `benzine
run` of its `cosmo.toml` (the log is `cosmo.log`, or the saved stdout
`run.txt`). The last `cosmo.NNNNNN.halos.csv` and `.pk.csv` of each are
read; halos of at least `--min-n` particles of the reference are matched
to the nearest halo centre of the other run within `--match` Mpc/h
(periodic). Printed per run: halo counts, the RMS and mean of ln(M /
M_ref) over the matched halos, the largest |dP/P| in bands of k, the
final thermal energy against the reference's, and both energy checks
(the log's conserved total and the one with the gas's work, each as its
change over the run over the final |W|).

  benches/compare_runs.py REF RUN [RUN ...] [--box 64] [--min-n 50] [--match 1.0]

docs/analysis.md, "The default run's time steps", quotes it.
"""

import argparse
import glob
import os

import numpy as np


def last_tables(folder):
    halos = sorted(glob.glob(os.path.join(folder, "cosmo.*.halos.csv")))
    if not halos:
        raise SystemExit(f"{folder}: no cosmo.*.halos.csv")
    stem = halos[-1][: -len(".halos.csv")]
    h = np.loadtxt(stem + ".halos.csv", delimiter=",", skiprows=2, ndmin=2)
    with open(stem + ".pk.csv") as f:
        rows = [line for line in f if not line.startswith("#")]
    pk = np.loadtxt(rows[1:], delimiter=",", ndmin=2)
    return h, pk


def log_energies(folder):
    for name in ("cosmo.log", "run.txt"):
        path = os.path.join(folder, name)
        if os.path.exists(path):
            with open(path) as f:
                steps = [line.split() for line in f if line.startswith("step")]
            if steps:
                break
    else:
        raise SystemExit(f"{folder}: no log (cosmo.log or run.txt)")

    def field(words, key):
        return float(words[words.index(key) + 1])

    first, last = steps[0], steps[-1]
    w = abs(field(last, "W"))
    return {
        "Eth": field(last, "Eth"),
        "check": (field(last, "E") - field(first, "E")) / w,
        "check_work": (field(last, "Ew") - field(first, "Ew")) / w,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("reference")
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--box", type=float, default=64.0, help="box side, Mpc/h")
    ap.add_argument("--min-n", type=int, default=50, help="least particles of a matched halo")
    ap.add_argument("--match", type=float, default=1.0, help="matching radius, Mpc/h")
    a = ap.parse_args()
    ref_h, ref_pk = last_tables(a.reference)
    ref_e = log_energies(a.reference)
    print(f"reference {a.reference}: {len(ref_h)} halos, energy check {ref_e['check']:.3e}, "
          f"with the work {ref_e['check_work']:.3e}")
    bands = [(0.0, 1.0), (1.0, 2.0), (2.0, np.inf)]
    for run in a.runs:
        h, pk = last_tables(run)
        e = log_energies(run)
        dlnm, unmatched = [], 0
        for row in ref_h[ref_h[:, 1] >= a.min_n]:
            dx = h[:, 3:6] - row[3:6]
            dx -= a.box * np.round(dx / a.box)
            r = np.sqrt((dx * dx).sum(axis=1))
            j = int(np.argmin(r))
            if r[j] < a.match:
                dlnm.append(np.log(h[j, 2] / row[2]))
            else:
                unmatched += 1
        dlnm = np.array(dlnm)
        if not np.array_equal(pk[:, 0], ref_pk[:, 0]):
            raise SystemExit(f"{run}: P(k) bins differ from the reference's")
        dev = np.abs(pk[:, 1] / ref_pk[:, 1] - 1.0)
        band = ", ".join(
            f"k {lo:g}-{hi:g}: {100 * dev[(pk[:, 0] >= lo) & (pk[:, 0] < hi)].max():.2f} %"
            for lo, hi in bands
            if ((pk[:, 0] >= lo) & (pk[:, 0] < hi)).any()
        )
        print(f"{run}: {len(h)} halos ({(h[:, 1] >= a.min_n).sum()} of >= {a.min_n}, "
              f"reference {(ref_h[:, 1] >= a.min_n).sum()}); matched {len(dlnm)}, unmatched {unmatched}; "
              f"ln(M/M_ref) RMS {np.sqrt((dlnm ** 2).mean()):.4f}, mean {dlnm.mean():+.4f}")
        print(f"    max |dP/P|: {band}")
        print(f"    Eth / Eth_ref - 1 = {e['Eth'] / ref_e['Eth'] - 1:+.4f}; energy check "
              f"{e['check']:.3e}, with the work {e['check_work']:.3e}")


if __name__ == "__main__":
    main()
