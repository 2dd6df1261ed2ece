"""Tree gravity of a Plummer sphere from Python, against the analytic field.

    python examples/plot_plummer.py [N] [OUT.png]

Samples a Plummer sphere of N particles (default 20000; G = M = a = 1),
computes its tree forces with ``benzine.gravity``, and compares the
acceleration with the analytic Plummer field
``|a|(r) = G M(<r) / r^2 = G M r / (r^2 + a^2)^(3/2)``, corrected for the
sampler's truncation at 10 a (the sphere holds all of its mass M inside
10 a, the untruncated profile a fraction (100/101)^(3/2) of it).

It prints, per radial bin, the mean radial acceleration of the particles
(an unbiased estimate of the smooth field; the mean of |a| is biased high
by discreteness noise) against the analytic value, and saves a plot of
|a|(r) to OUT.png (default plummer_acc.png) if matplotlib is installed;
without matplotlib it prints the table and says so.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

import numpy as np
from numpy.typing import NDArray

import benzine

SCALE = 1.0  # Plummer scale radius a, code length
MASS = 1.0  # total mass, code mass
R_MAX = 10.0 * SCALE  # benzine.plummer resamples radii beyond 10 a
EPS = 0.005  # softening, code length: well below the bins used below


def plummer_acceleration(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """|a|(r) of the truncated Plummer sphere benzine.plummer samples (G = 1)."""
    inside_r_max = R_MAX**3 / (R_MAX**2 + SCALE**2) ** 1.5
    enclosed = MASS * r**3 / (r**2 + SCALE**2) ** 1.5 / inside_r_max
    out: NDArray[np.float64] = enclosed / r**2
    return out


def main(argv: list[str]) -> int:
    n = int(argv[1]) if len(argv) > 1 else 20000
    png = argv[2] if len(argv) > 2 else "plummer_acc.png"

    p = benzine.plummer(n, mass=MASS, a=SCALE, eps=EPS, seed=1)
    acc, pot, stats = benzine.gravity(p.pos, p.mass, p.eps, return_stats=True)
    print(
        f"{n} particles: tree gravity in {stats.seconds:.3f} s on "
        f"{stats.threads} threads, {(stats.pp + stats.pc) / n:.0f} interactions "
        "per particle"
    )

    r = np.linalg.norm(p.pos, axis=1)
    a_mag = np.linalg.norm(acc, axis=1)
    a_radial = -np.einsum("ij,ij->i", acc, p.pos) / r

    edges = np.logspace(-1.5, 1.0, 16) * SCALE
    centre = np.sqrt(edges[:-1] * edges[1:])
    which = np.digitize(r, edges) - 1
    # The sphere is a random sample: the mass inside r fluctuates by about
    # 1/sqrt(N(<r)) of itself, and so does the field; that, not the tree's
    # 1e-3 error, dominates the differences at small r.
    print(
        f"{'r':>8} {'N':>6} {'<a_r>':>11} {'analytic':>11} {'rel. diff':>10}"
        f" {'1/sqrt(N(<r))':>14}"
    )
    rel: list[float] = []
    mean_radial = np.full(len(centre), np.nan)
    for k, rc in enumerate(centre):
        sel = which == k
        count = int(sel.sum())
        if count < 20:
            continue
        mean_radial[k] = float(a_radial[sel].mean())
        # The bin mean of the field is not the field at the bin's centre:
        # average the analytic field over the bin's particles instead.
        want = float(plummer_acceleration(r[sel]).mean())
        d = mean_radial[k] / want - 1.0
        noise = 1.0 / np.sqrt(max(int((r < rc).sum()), 1))
        rel.append(d / noise)
        print(
            f"{rc:8.3f} {count:6d} {mean_radial[k]:11.4e} {want:11.4e} {d:10.2e}"
            f" {noise:14.2e}"
        )
    print(
        f"rms of (relative difference / sampling noise) over {len(rel)} bins: "
        f"{np.sqrt(np.mean(np.square(rel))):.2f} (1 or less expected)"
    )

    try:
        mpl: Any = importlib.import_module("matplotlib")
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return 0
    mpl.use("Agg")
    plt: Any = importlib.import_module("matplotlib.pyplot")
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.loglog(r, a_mag, ",", color="0.6", label="|a| of each particle")
    ax.loglog(centre, mean_radial, "o", color="C0", label="bin mean of radial a")
    rr = np.logspace(-2, 1, 200) * SCALE
    ax.loglog(rr, plummer_acceleration(rr), "k-", label="Plummer, analytic")
    ax.set_xlabel("r / a")
    ax.set_ylabel("|a|  (G M / a^2)")
    ax.set_title(f"benzine.gravity, Plummer sphere of {n} particles")
    ax.legend(loc="lower center")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
