"""What calling ``benzine.gravity`` from Python costs beyond the compute.

    python benches/python_overhead.py [--threads T] [--seconds S]

For each N, calls ``benzine.gravity(pos, mass, eps, return_stats=True)``
repeatedly on a Plummer sphere and reports medians of

- ``wall``: the whole Python call (perf_counter around it);
- ``rust``: ``GravityStats.seconds``, the Rust-side time of the tree
  build, moments and walk, measured inside the section where the GIL is
  released;
- ``overhead = wall - rust`` (median, and its minimum over the calls,
  the least disturbed by other processes): argument checks and conversions in Python,
  borrowing the numpy buffers, the pool hand-off, releasing and
  re-taking the GIL, signal checks, and wrapping the results as numpy
  arrays (no copies: the outputs are Rust vectors handed to numpy).

Also the wall time without ``return_stats`` (what users call), and the
cost of an empty call into the extension for scale. With N = 1 the compute
is nearly nothing, so its wall time is the fixed cost of a call; the row
for N = 1000 shows how that compares to a small real computation.

This is a benchmark, not a test: numbers depend on the machine and its
load; nothing is asserted.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

import benzine
import benzine._benzine as ext


def timed(f: Callable[[], object], seconds: float) -> list[float]:
    """Wall times of repeated calls of ``f`` for about ``seconds``."""
    f()  # warm up (pools, caches)
    out: list[float] = []
    stop = time.perf_counter() + seconds
    while time.perf_counter() < stop or len(out) < 5:
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=None, help="threads (default: all cores)")
    ap.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    args = ap.parse_args()
    t = args.threads
    print(
        f"benzine {benzine.__version__}; threads: "
        f"{t if t is not None else f'default ({benzine.default_threads()})'}"
    )
    empty = statistics.median(timed(ext.default_threads, args.seconds))
    print(f"empty call into the extension (default_threads()): {empty * 1e6:.2f} us\n")
    print(
        f"{'N':>6} {'calls':>6} {'wall us':>10} {'rust us':>10} {'overhead us':>12}"
        f" {'min overhead':>13} {'overhead %':>11} {'wall, no stats us':>18}"
    )
    for n in (1, 10, 100, 1000, 10000):
        p = benzine.plummer(n, eps=0.01, seed=1)
        rust: list[float] = []
        walls: list[float] = []

        def call() -> None:
            t0 = time.perf_counter()
            out = benzine.gravity(p.pos, p.mass, p.eps, threads=t, return_stats=True)
            walls.append(time.perf_counter() - t0)
            # Freeing the outputs happens after the clock stops.
            rust.append(out[2].seconds)

        timed(call, args.seconds)
        plain = timed(lambda: benzine.gravity(p.pos, p.mass, p.eps, threads=t), args.seconds)
        over = [w - r for w, r in zip(walls, rust)]
        w, r, o = (statistics.median(x) for x in (walls, rust, over))
        print(
            f"{n:6d} {len(walls):6d} {w * 1e6:10.1f} {r * 1e6:10.1f} {o * 1e6:12.1f}"
            f" {min(over) * 1e6:13.1f} {100 * o / w:10.1f}%"
            f" {statistics.median(plain) * 1e6:18.1f}"
        )
    # The Python-side checks alone (dtype, shape, contiguity: no copies).
    p = benzine.plummer(1000, seed=1)
    from benzine._convert import as_rows3, as_values

    checks = statistics.median(
        timed(lambda: (as_rows3("pos", p.pos), as_values("mass", p.mass, 1000)), args.seconds)
    )
    print(f"\nPython argument checks for N = 1000 (part of the overhead): {checks * 1e6:.1f} us")
    # Non-contiguous input: the one copy it costs.
    strided = np.asfortranarray(p.pos)
    fortran = statistics.median(
        timed(lambda: benzine.gravity(strided, p.mass, 0.01, threads=t), args.seconds)
    )
    contiguous = statistics.median(
        timed(lambda: benzine.gravity(p.pos, p.mass, 0.01, threads=t), args.seconds)
    )
    print(
        f"N = 1000, Fortran-ordered pos (copied) vs C-contiguous (in place): "
        f"{fortran * 1e6:.1f} us vs {contiguous * 1e6:.1f} us"
    )


if __name__ == "__main__":
    main()
