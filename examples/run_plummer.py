"""A whole N-body run from Python: a Plummer sphere for a few crossing times.

    python examples/run_plummer.py [N] [CROSSING_TIMES] [OUT.png]

Samples a Plummer sphere of N equal-mass particles (default 5000; G = M =
a = 1, softening 0.05), integrates it with ``benzine.Simulation`` (the
``benzine run`` driver: KDK leapfrog, base step 1/16 with EpsAccStep
rungs below it, tree gravity at theta 0.7) for CROSSING_TIMES crossing
times (default 3), and records after every few base steps the relative
energy error and the Lagrangian radii (the radii about the centre of
mass enclosing 10, 25, 50, 75 and 90 percent of the mass).

The crossing time is the virial one, ``t_cr = G M^(5/2) / (-2 E)^(3/2)``
with the Plummer sphere's energy ``E = -3 pi G M^2 / (64 a)``: about 6.3
time units. A sphere in equilibrium keeps its Lagrangian radii (up to
sampling noise, and slow two-body relaxation over many more crossing
times), and the integrator keeps the energy error small (1e-4 or so).

It prints a table, and saves a plot of both against time to OUT.png
(default plummer_run.png) if matplotlib is installed; without matplotlib
it prints the table and says so.
"""

from __future__ import annotations

import importlib
import math
import sys
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

import benzine

EPS = 0.05  # softening, code length
DT = 1.0 / 16.0  # base step, code time
FRACTIONS = (0.1, 0.25, 0.5, 0.75, 0.9)  # mass fractions of the Lagrangian radii
SAMPLES = 60  # records of the Lagrangian radii over the run


def crossing_time(mass: float = 1.0, a: float = 1.0) -> float:
    """The virial crossing time of a Plummer sphere (G = 1)."""
    energy = -3.0 * math.pi * mass**2 / (64.0 * a)
    return math.pow(mass, 2.5) / math.pow(-2.0 * energy, 1.5)


def lagrangian_radii(pos: NDArray[np.float64], mass: NDArray[np.float64]) -> NDArray[np.float64]:
    """Radii about the centre of mass enclosing each of FRACTIONS of the mass."""
    centre = mass @ pos / mass.sum()
    r = np.linalg.norm(pos - centre, axis=1)
    order = np.argsort(r)
    enclosed = np.cumsum(mass[order]) / mass.sum()
    at = np.searchsorted(enclosed, FRACTIONS)
    out: NDArray[np.float64] = r[order][np.minimum(at, len(r) - 1)]
    return out


def main(argv: list[str]) -> int:
    n = int(argv[1]) if len(argv) > 1 else 5000
    crossings = float(argv[2]) if len(argv) > 2 else 3.0
    png = argv[3] if len(argv) > 3 else "plummer_run.png"

    t_cr = crossing_time()
    n_steps = math.ceil(crossings * t_cr / DT)
    sim = benzine.Simulation(
        benzine.plummer(n, eps=EPS, seed=1),
        {"run": {"n_steps": n_steps, "dt": DT}, "gravity": {"theta": 0.7}},
    )
    print(
        f"{n} particles, {n_steps} base steps of {DT} ({crossings:g} crossing "
        f"times of {t_cr:.2f}) on {sim.threads} threads"
    )

    every = max(n_steps // SAMPLES, 1)
    times = [sim.time]
    radii = [lagrangian_radii(sim.particles["pos"], sim.particles["mass"])]
    start = time.perf_counter()
    print(f"{'t':>7} {'dE/E':>10}  " + " ".join(f"r_{f:.2f}".rjust(7) for f in FRACTIONS))
    print(f"{0.0:7.2f} {0.0:10.2e}  " + " ".join(f"{x:7.3f}" for x in radii[0]))
    while sim.step_number < n_steps:
        sim.run(until=min(sim.step_number + every, n_steps), progress=False)
        q = sim.particles
        times.append(sim.time)
        radii.append(lagrangian_radii(q["pos"], q["mass"]))
        e = sim.log["total"]
        if len(times) % 10 == 1 or sim.step_number == n_steps:
            print(
                f"{sim.time:7.2f} {(e[-1] - e[0]) / abs(e[0]):10.2e}  "
                + " ".join(f"{x:7.3f}" for x in radii[-1])
            )
    seconds = time.perf_counter() - start

    log = sim.log
    e = log["total"]
    de = (e - e[0]) / abs(e[0])
    r = np.array(radii)
    print(
        f"{seconds:.1f} s, {seconds / n_steps * 1e3:.1f} ms per base step; "
        f"max |dE/E| {np.abs(de).max():.2e}; deepest rung "
        f"{int(np.flatnonzero(log['rung_counts'].sum(axis=0))[-1])}; half-mass "
        f"radius {r[0, 2]:.3f} -> {r[-1, 2]:.3f}"
    )

    try:
        mpl: Any = importlib.import_module("matplotlib")
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return 0
    mpl.use("Agg")
    plt: Any = importlib.import_module("matplotlib.pyplot")
    fig, (ax_e, ax_r) = plt.subplots(2, 1, figsize=(6.5, 7), sharex=True)
    ax_e.plot(log["time"] / t_cr, de, "C0-")
    ax_e.axhline(0.0, color="0.7", lw=0.8)
    ax_e.set_ylabel("(E - E0) / |E0|")
    ax_e.set_title(f"Plummer sphere, N = {n}, dt = 1/16 with rungs")
    for k, f in enumerate(FRACTIONS):
        ax_r.plot(np.array(times) / t_cr, r[:, k], label=f"{f:.0%} of the mass")
    ax_r.set_yscale("log")
    ax_r.set_ylim(0.8 * float(r.min()), 2.5 * float(r.max()))  # room for the legend
    ax_r.set_xlabel(f"t / t_cross  (t_cross = {t_cr:.2f})")
    ax_r.set_ylabel("Lagrangian radius / a")
    ax_r.legend(loc="upper center", fontsize="small", ncol=3)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
