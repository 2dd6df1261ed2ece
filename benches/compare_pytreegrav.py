"""benzine against pytreegrav at equal accuracy, side by side in one run.

For a Plummer sphere (G = M = a = 1), each code's opening angle is chosen
from a scan so that its RMS relative force error is as close as possible to
the target (1e-3 by default) without exceeding it, measured against a
direct sum (pytreegrav's brute force, independent of benzine) on a sample
of particles. Then both are timed on 1 and 2 threads, in turn, for
`--repeat` rounds (a shared machine's slow spells then fall on both), and
the best time per particle, the best-against-best ratio and each round's
ratio are printed.

    python -m venv /tmp/venv-bench && /tmp/venv-bench/bin/pip install pytreegrav numpy ./python
    /tmp/venv-bench/bin/python benches/compare_pytreegrav.py --n 1000000

Softening: benzine's eps is the Plummer-equivalent softening of GASOLINE's
cubic spline with support 2 eps; pytreegrav's h is the support radius of
the same M4 spline, so h = 2 eps gives both codes the same kernel.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import benzine

try:
    import numba
    import pytreegrav
except ImportError as e:  # pragma: no cover - a benchmark, not a test
    raise SystemExit(f"this comparison needs pytreegrav (pip install pytreegrav): {e}")


def rms_error(acc: np.ndarray, ref: np.ndarray) -> float:
    err = np.linalg.norm(acc - ref, axis=1) / np.linalg.norm(ref, axis=1)
    return float(np.sqrt(np.mean(err**2)))


def best_time(f, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--eps", type=float, default=0.005)
    ap.add_argument("--target", type=float, default=1e-3, help="RMS relative force error to match")
    ap.add_argument("--sample", type=int, default=1000, help="particles checked against the direct sum")
    ap.add_argument("--repeat", type=int, default=3, help="timing rounds (each times both codes in turn)")
    ap.add_argument("--order", type=int, default=4, help="benzine's multipole order")
    args = ap.parse_args()

    ic = benzine.plummer(args.n, eps=args.eps, seed=1)
    pos = np.ascontiguousarray(ic["pos"])
    mass = np.ascontiguousarray(ic["mass"])
    eps = np.full(args.n, args.eps)
    h = 2.0 * eps

    rng = np.random.default_rng(2)
    rows = rng.choice(args.n, size=min(args.sample, args.n), replace=False)
    ref = pytreegrav.AccelTarget(
        pos[rows], pos, mass, softening_target=h[rows], softening_source=h, method="bruteforce", G=1.0
    )
    # The brute-force target sum includes no self term for a softened
    # particle at zero distance (the kernel force vanishes there).

    def benzine_acc(theta: float, threads: int) -> np.ndarray:
        acc, _ = benzine.gravity(pos, mass, eps=eps, theta=theta, order=args.order, threads=threads)
        return acc

    def ptg_acc(theta: float, threads: int) -> np.ndarray:
        numba.set_num_threads(threads)
        return pytreegrav.Accel(pos, mass, softening=h, theta=theta, G=1.0, method="tree", parallel=threads > 1)

    chosen = {}
    for name, f, thetas in [
        ("benzine", benzine_acc, [1.0, 0.95, 0.9, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6, 0.55, 0.5, 0.45, 0.4, 0.35, 0.3]),
        ("pytreegrav", ptg_acc, [1.0, 0.9, 0.8, 0.7, 0.65, 0.6, 0.55, 0.5, 0.45, 0.4, 0.35, 0.3, 0.25, 0.2]),
    ]:
        for theta in thetas:
            e = rms_error(f(theta, 2)[rows], ref)
            print(f"  {name:10s} theta {theta:4.2f}: RMS {e:.3e}")
            if e <= args.target:
                chosen[name] = (f, theta, e)
                break
        else:
            raise SystemExit(f"{name} did not reach RMS {args.target} in the scan")
        f, theta, _ = chosen[name]
        f(theta, 1)  # warm up (numba compiles on first call)

    # The codes are timed in turn, round after round, so that a shared
    # machine's slow spells fall on both alike; each round's ratio is kept.
    times = {(name, th): [] for name in chosen for th in (1, 2)}
    for _ in range(args.repeat):
        for threads in (1, 2):
            for name, (f, theta, _) in chosen.items():
                times[(name, threads)].append(best_time(lambda: f(theta, threads), 1))

    print()
    print(f"Plummer N = {args.n}, eps = {args.eps}, target RMS {args.target:g}, benzine order {args.order}")
    print(f"best of {args.repeat} rounds, the codes in turn in each round")
    print("| code | theta | RMS | 1 thread: s (us/particle) | 2 threads: s (us/particle) |")
    print("| --- | --- | --- | --- | --- |")
    for name, (_, theta, e) in chosen.items():
        t1, t2 = min(times[(name, 1)]), min(times[(name, 2)])
        print(
            f"| {name} | {theta} | {e:.2e} | {t1:.3f} ({1e6 * t1 / args.n:.2f}) | {t2:.3f} ({1e6 * t2 / args.n:.2f}) |"
        )
    for threads in (1, 2):
        b, p = times[("benzine", threads)], times[("pytreegrav", threads)]
        ratios = sorted(pb / bb for bb, pb in zip(b, p))
        print(
            f"speed-up of benzine over pytreegrav on {threads} thread{'s' if threads > 1 else ''}: "
            f"{min(p) / min(b):.1f}x best against best; rounds, sorted: "
            + ", ".join(f"{r:.1f}x" for r in ratios)
            + f" (median {statistics.median(ratios):.1f}x)"
        )


if __name__ == "__main__":
    main()
