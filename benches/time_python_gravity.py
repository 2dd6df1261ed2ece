"""Time `benzine.gravity` as `compare_pytreegrav.py` calls it, for an A/B of
two builds of the wheel (each installed in its own venv, run in turn).

Prints the best and the median of `--calls` calls in one process, and a
checksum of the accelerations (the same digits from two builds means the
same bits, to the precision printed):

    python -m venv /tmp/venv-a && /tmp/venv-a/bin/pip install numpy ./python   # one build
    python -m venv /tmp/venv-b && /tmp/venv-b/bin/pip install numpy ./python   # the other
    for r in 1 2 3 4 5; do for v in a b; do
      echo "$v $(/tmp/venv-$v/bin/python benches/time_python_gravity.py)"; done; done

The processes take turns, so a shared machine's slow spells fall on both.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import benzine


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--eps", type=float, default=0.005)
    ap.add_argument("--theta", type=float, default=0.95)
    ap.add_argument("--order", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--calls", type=int, default=3)
    args = ap.parse_args()

    ic = benzine.plummer(args.n, eps=args.eps, seed=1)
    pos = np.ascontiguousarray(ic["pos"])
    mass = np.ascontiguousarray(ic["mass"])
    eps = np.full(args.n, args.eps)
    times = []
    for _ in range(args.calls):
        t = time.perf_counter()
        acc, _ = benzine.gravity(pos, mass, eps=eps, theta=args.theta, order=args.order, threads=args.threads)
        times.append(time.perf_counter() - t)
    print(f"best {min(times):.4f} s, median {statistics.median(times):.4f} s, checksum {float(acc.sum()):.17g}")


if __name__ == "__main__":
    main()
