"""Gas in benzine.Simulation: ``sim.gas`` against benzine.sph_density,
the ideal-gas relations and the log; energy and momentum conservation of
SPH runs; thread independence; Tipsy files with gas; bad gas input."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

import benzine
from conftest import REFERENCE


def gas_box(
    cells: tuple[int, int, int], seed: int, mach: float = 0.2
) -> tuple[dict[str, np.ndarray], tuple[float, float, float]]:
    """A jittered lattice of gas of unit mean density, spacing 1/8, in the
    box ``cells / 8``, with u = 1 and random velocities of rms ``mach``
    times the sound speed (gamma 5/3): gas that moves, compresses and
    heats, not a lattice at rest whose forces vanish by symmetry. Ids are
    shuffled, so id order is not input order."""
    rng = np.random.default_rng(seed)
    spacing = 1.0 / 8.0
    axes = [(np.arange(c) + 0.5) * spacing for c in cells]
    pos = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    n = len(pos)
    pos += rng.uniform(-0.1, 0.1, size=(n, 3)) * spacing
    box = tuple(c * spacing for c in cells)
    c_s = np.sqrt(5 / 3 * 2 / 3)
    vel = rng.normal(size=(n, 3)) * mach * c_s / np.sqrt(3)
    vel -= vel.mean(axis=0)
    particles = {
        "pos": pos,
        "vel": vel,
        "mass": np.full(n, np.prod(box) / n),
        "kind": np.full(n, benzine.GAS, dtype=np.uint8),
        "id": rng.permutation(n) + 100,
        "u": np.ones(n),
    }
    return particles, (float(box[0]), float(box[1]), float(box[2]))


def gas_params(box: tuple[float, float, float], n_steps: int) -> dict[str, dict[str, object]]:
    return {
        "run": {"n_steps": n_steps, "dt": 0.02, "max_rung": 4},
        "gravity": {"enabled": False},
        "gas": {
            "enabled": True,
            "n_smooth": 32,
            "kernel": "wendland_c4",
            "periodic_box": box,
            "gas_const": 2.0,
            "mean_molecular_weight": 0.6,
        },
    }


@pytest.fixture(scope="module", params=[(8, 8, 8), (16, 8, 8)], ids=["cube", "rect"])
def gas_run(request):
    particles, box = gas_box(request.param, seed=21)
    sim = benzine.Simulation(particles, gas_params(box, 6))
    start = sim.gas
    sim.run(progress=False)
    return sim, particles, box, start


def test_gas_arrays_in_id_order(gas_run):
    sim, particles, box, start = gas_run
    g = sim.gas
    n = len(particles["pos"])
    keys = {"pos", "vel", "acc", "mass", "eps", "pot", "id", "kind", "rung", "u", "rho",
            "h", "pressure", "sound_speed", "du_dt", "metals", "temperature", "dt_gas"}
    assert set(g) == keys
    assert np.array_equal(g["id"], np.arange(n, dtype=np.uint64) + 100)
    assert np.all(g["kind"] == benzine.GAS) and sim.dark["id"].size == 0
    # The starting state is the input, in id order.
    order = np.argsort(particles["id"])
    assert np.array_equal(start["pos"], particles["pos"][order])
    assert np.array_equal(start["vel"], particles["vel"][order])
    assert np.array_equal(start["u"], particles["u"][order])
    for k in ("rho", "h", "pressure", "sound_speed", "temperature"):
        assert np.all(g[k] > 0) and np.all(np.isfinite(g[k])), k
    assert np.all(np.isfinite(g["dt_gas"])) and np.all(g["dt_gas"] > 0)
    # GASOLINE's temperature, T = (gamma - 1) mu u / gas_const, from the
    # same u: a product and a quotient apart (2 ulps).
    np.testing.assert_allclose(g["temperature"], (2 / 3) * 0.6 * g["u"] / 2.0, rtol=1e-15)
    # Pressure and sound speed of the ideal gas from the same (predicted)
    # u: P = (gamma - 1) rho u, c^2 = gamma (gamma - 1) u, so P = rho c^2 /
    # gamma to round-off (a square root and four products).
    np.testing.assert_allclose(g["pressure"], g["rho"] * g["sound_speed"] ** 2 / (5 / 3),
                               rtol=1e-14)
    # The gas moved and heated or cooled: du/dt is not zero.
    assert np.abs(g["du_dt"]).max() > 1e-3
    assert not np.array_equal(g["u"], start["u"])


def test_gas_density_is_sph_density(gas_run):
    # Every particle ends its step at the base step, so the last force
    # calculation saw all of them where they are now: its densities are
    # benzine.sph_density's for these positions (another tree, so another
    # order of summation: round-off).
    sim, _, box, _ = gas_run
    g = sim.gas
    rho, h = benzine.sph_density(g["pos"], g["mass"], n_smooth=32, box=box,
                                 kernel="wendland_c4")
    np.testing.assert_allclose(g["h"], h, rtol=1e-13)
    np.testing.assert_allclose(g["rho"], rho, rtol=1e-12)
    # The mean density is the unit mean density as this kernel sees it:
    # Wendland C4 at 32 neighbours overestimates by 6.7 percent on the
    # perfect lattice (its large central value; Dehnen & Aly 2012, sec.
    # 2.3), and the gas, jittered by a tenth of the spacing and moving
    # subsonically, stays within 1 percent of that (measured 0.1).
    spacing = 1.0 / 8.0
    axes = [(np.arange(round(s / spacing)) + 0.5) * spacing for s in box]
    lattice = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    rho_lattice, _ = benzine.sph_density(lattice, g["mass"], n_smooth=32, box=box,
                                         kernel="wendland_c4")
    assert abs(rho_lattice.mean() - 1.0667) < 1e-3
    assert abs(g["rho"].mean() / rho_lattice.mean() - 1.0) < 0.01


def test_gas_energy_in_the_log_and_conserved(gas_run):
    sim, particles, _, _ = gas_run
    log, g = sim.log, sim.gas
    assert sim.step_number == 6 and np.array_equal(log["step"], np.arange(7))
    # The log's thermal energy is sum m u (summation order only).
    np.testing.assert_allclose(log["thermal"][-1], (g["mass"] * g["u"]).sum(), rtol=1e-13)
    np.testing.assert_allclose(log["thermal"][0], (particles["mass"] * particles["u"]).sum(),
                               rtol=1e-13)
    assert np.all(log["potential"] == 0.0)  # gravity off
    k = 0.5 * (g["mass"] * (g["vel"] ** 2).sum(axis=1)).sum()
    np.testing.assert_allclose(log["kinetic"][-1], k, rtol=1e-13)
    # Viscosity turned kinetic energy into heat (a third of it in 6 steps)...
    heat = log["kinetic"][0] - log["kinetic"].min()
    assert heat > 0.2 * log["kinetic"][0]
    # ...conserving the total: KDK on rungs 0 and 1 (Courant steps near
    # the base step 0.02). Measured max |dE/E| 3.6e-5 (cube) and 3.0e-5
    # (rect), 0.5 percent of the heat made; dropping du/dt from the energy
    # would miss by the whole heat (0.8 percent of E). Bounds: a factor ~5.
    e = log["total"]
    de = np.abs(e - e[0]).max()
    assert de / e[0] < 2e-4, de / e[0]
    assert de < 0.02 * heat, de / heat
    assert log["rung_counts"][1:, 1].min() > 0  # rungs were used
    # Momentum: pair forces are antisymmetric, but an active particle's
    # kick from an inactive neighbour is returned only at the neighbour's
    # own force calculation, half a step later: |dP| measured 4.6e-6
    # against sum m |v| = 0.2 (2e-5 of it); the bound leaves a factor 5.
    scale = (g["mass"] * np.linalg.norm(g["vel"], axis=1)).sum()
    dp = np.abs(log["momentum"] - log["momentum"][0]).max()
    assert dp / scale < 1e-4, dp / scale


def test_gas_on_one_rung_conserves_momentum_to_round_off():
    particles, box = gas_box((8, 8, 8), seed=21)
    params = gas_params(box, 6)
    params["run"]["dt"] = 0.01  # below every Courant step: all on rung 0
    sim = benzine.Simulation(particles, params)
    sim.run(progress=False)
    log = sim.log
    assert np.all(log["rung_counts"][:, 0] == len(particles["pos"]))
    # Every force calculation sees every pair from both sides: sum m v
    # (zero at the start) stays zero to round-off (measured 1.5e-17; the
    # terms are ~4e-4 each, 512 of them).
    assert np.abs(log["momentum"]).max() < 1e-15


def test_gas_run_does_not_depend_on_threads():
    particles, box = gas_box((8, 8, 8), seed=22)
    runs = []
    for threads in (1, 2):
        sim = benzine.Simulation(particles, gas_params(box, 4), threads=threads)
        sim.run(progress=False)
        runs.append(sim)
    a, b = runs[0].particles, runs[1].particles
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert np.array_equal(runs[0].log["total"], runs[1].log["total"])


def test_tipsy_gas_runs_like_the_arrays(tmp_path: Path):
    """A Tipsy file with gas (written here) runs from read_tipsy and from a
    parameter file naming it alike; the run's snapshot holds the gas
    density."""
    particles, box = gas_box((8, 8, 8), seed=23)
    n = len(particles["pos"])
    # Half dark matter, to check that kinds stay apart.
    kind = np.where(np.arange(n) % 2 == 0, benzine.GAS, benzine.DARK).astype(np.uint8)
    benzine.write_tipsy(tmp_path / "ic.tipsy", particles["pos"], particles["mass"],
                        vel=particles["vel"], kind=kind, u=particles["u"])
    snap = benzine.read_tipsy(tmp_path / "ic.tipsy")
    assert snap.u is not None and np.all(snap.u[snap.kind == benzine.GAS] > 0)
    params = gas_params(box, 2)
    params["gas"] = dict(params["gas"], n_smooth=16, gas_const=1.0, mean_molecular_weight=1.0)
    a = benzine.Simulation(snap, params)
    a.run(progress=False)
    text = benzine.params_toml({**params, "run": {**params["run"], "input": "ic.tipsy"}})
    (tmp_path / "run.toml").write_text(text)
    b = benzine.Simulation.from_file(tmp_path / "run.toml", output=False)
    b.run(progress=False)
    for k, v in a.gas.items():
        assert np.array_equal(v, b.gas[k]), k
    assert a.gas["id"].size == n // 2 and a.dark["id"].size == n // 2
    # Tipsy files hold the gas first; ids are the file order.
    assert np.array_equal(a.gas["id"], np.arange(n // 2, dtype=np.uint64))
    assert np.array_equal(a.dark["id"], np.arange(n // 2, n, dtype=np.uint64))
    assert np.all(a.dark["u"] == 0) and np.all(a.dark["rho"] == 0)
    assert np.all(a.gas["rho"] > 0)
    a.write_snapshot(tmp_path / "out")
    back = benzine.read_tipsy(tmp_path / "out")
    assert back.rho is not None and back.u is not None
    gas = back.kind == benzine.GAS
    # Tipsy stores float32: the density comes back rounded to 24 bits.
    np.testing.assert_array_equal(back.rho[gas], a.gas["rho"].astype(np.float32))
    np.testing.assert_allclose(back.u[gas], a.gas["u"], rtol=2e-7)


def test_bad_gas_parameters_and_particles():
    particles, box = gas_box((4, 4, 4), seed=24)
    params = gas_params(box, 1)
    params["gas"] = dict(params["gas"], n_smooth=16)
    for gas, msg in [
        ({"kernel": "gaussian"}, r"gas\.kernel"),
        ({"model": "cooling"}, r"gas\.model"),
        ({"periodic_box": [1.0, 1.0]}, r"gas\.periodic_box"),
        ({"gamma": 1.0}, r"gas\.gamma"),
        ({"n_smooth": 200}, r"n_smooth = 200 \(with 64 sources in all\)"),
    ]:
        with pytest.raises(benzine.ParameterError, match=msg):
            benzine.Simulation(particles, {**params, "gas": {**params["gas"], **gas}})
    u = particles["u"].copy()
    i = 5
    u[i] = 0.0
    with pytest.raises(benzine.InputError, match=f"gas particle id {particles['id'][i]}: internal energy = 0"):
        benzine.Simulation({**particles, "u": u}, params)
    u[i] = -1.0
    with pytest.raises(benzine.InputError, match=f"id {particles['id'][i]}.*internal energy"):
        benzine.Simulation({**particles, "u": u}, params)


def test_gas_arrays_pass_back_as_particles(gas_run):
    # sim.gas (with its computed fields, ignored on input) starts a new run
    # from the state it describes: the same positions, velocities and u.
    sim, _, box, _ = gas_run
    g = sim.gas
    again = benzine.Simulation(g, gas_params(box, 0))
    h = again.gas
    for k in ("pos", "vel", "mass", "id", "u"):
        assert np.array_equal(h[k], g[k]), k
    # Its starting force calculation: the densities of the same positions.
    np.testing.assert_allclose(h["rho"], g["rho"], rtol=1e-12)


SOD = REFERENCE / "flatiron-tests/sod_shocktube"


def test_gasoline_sod_tube_from_its_param_file(tmp_path: Path):
    """GASOLINE's 3-D Sod tube (25,764 gas particles, periodic 30 x 2 x 2,
    gravity off, gamma 1.4, dGasConst 0.4) from its own .param file: the
    starting densities are sph_density's in the rectangular box, and the
    temperatures are the file's."""
    if not (SOD / "shocktube.param").is_file():
        pytest.skip(f"GASOLINE's Sod tube not found under {REFERENCE}")
    for name in ("shocktube.param", "shocktube.std"):
        shutil.copy(SOD / name, tmp_path / name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", benzine.ParameterWarning)
        sim = benzine.Simulation.from_file(tmp_path / "shocktube.param", output=False)
    g = sim.gas
    n = len(g["id"])
    assert n == len(sim) == 25764
    # nSmooth 64, M4 (benzine's default kernel), dxPeriod 30, dyPeriod 2,
    # dzPeriod 2: the same density by another tree (round-off).
    rho, h = benzine.sph_density(g["pos"], g["mass"], n_smooth=64, box=(30.0, 2.0, 2.0))
    np.testing.assert_allclose(g["h"], h, rtol=1e-13)
    np.testing.assert_allclose(g["rho"], rho, rtol=1e-12)
    # Tipsy gas records (big-endian float32 after the 32-byte header):
    # mass, pos, vel, rho, temp, hsmooth, metals, phi. The file's T comes
    # back through u = T gas_const / ((gamma - 1) mu) and the inverse: a
    # few ulps.
    raw = np.fromfile(tmp_path / "shocktube.std", dtype=">f4", offset=32, count=12 * n)
    t_file = raw.reshape(n, 12)[:, 8].astype(np.float64)
    np.testing.assert_allclose(g["temperature"], t_file, rtol=1e-15)
    np.testing.assert_allclose(g["u"], t_file * 0.4 / (0.4 * 1.0), rtol=1e-15)
    # Left state rho 1, P 1 and right rho 0.25, P 0.1795 (GASOLINE's set-up)
    # away from the interfaces at x = 0 and +-15: the glass's density
    # scatter leaves the medians off by 7.5e-4 and 2.1e-4 relative
    # (measured); the bounds are 1 percent.
    x = g["pos"][:, 0]
    left, right = (x > -12) & (x < -3), (x > 3) & (x < 12)
    assert abs(np.median(g["pressure"][left]) - 1.0) < 0.01
    assert abs(np.median(g["pressure"][right]) / 0.1795 - 1.0) < 0.01
    sim.run(until=2, progress=False)
    log = sim.log
    # Two steps of dDelta = 0.01, every particle on rung 0: energy
    # conserved to 5.0e-9 relative (measured); the bound leaves a factor 20.
    assert np.all(log["rung_counts"][:, 0] == n)
    assert np.abs(log["total"] - log["total"][0]).max() / log["total"][0] < 1e-7
    assert log["thermal"][-1] > 0 and log["potential"][-1] == 0.0
