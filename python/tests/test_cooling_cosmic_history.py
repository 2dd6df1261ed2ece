"""GASOLINE's cosmic gas history (``cosmo16`` of N-BodyShop's
flatiron-tests): uniform gas from z = 99 at 30 K to z = 0 in a Planck
cosmology, no gravity, cooling and the HM2012 UV background on, run by
the ``benzine`` binary, against a Grackle parcel with the same density
history (issue 14), with benzine's ionisation in equilibrium and, in a
second run, out of equilibrium (``gas.cooling_ionisation =
"non_equilibrium"``).

The box is 4^3 particles, not 16^3. The gas is uniform and gravity is off,
so every particle has the same history and the box size changes nothing
but the cost. The run is a TOML file driving ``benzine run``. It starts
from a Tipsy file that this test writes: a lattice at rest at a = 0.01,
of mean baryon density, at 30 K. Base steps are equal in cosmic time,
and DensityStep subdivides them while the Hubble time is short (see
``N_STEPS``).

Grackle's side: ``primordial_chemistry = 1``, which is non-equilibrium
ionisation, with HM2012 from ``CloudyData_UVB=HM2012.h5`` and
``metal_cooling = 0``. It works in physical units with the density of
benzine's gas: its SPH density (the lattice's kernel estimate, 1.17 times
the mean baryon density, constant in comoving units) in place of
X Omega_b rho_crit / m_H a^-3. The adiabatic expansion is applied as
u a^2 = const between calls (operator split, in steps of 1e-3 in ln a),
and ``a_value`` sets the background's redshift. benzine's ionisation is
equilibrium at every (rho, T). Grackle has no equilibrium mode with
species (``primordial_chemistry = 0`` carries no HI), so a second parcel
is the like-with-like reference: the same, with its species taken to
ionisation equilibrium at fixed T after every step from z = 15.2 on
(``equilibrate``), so that the heat of ionising the gas is never
deposited.

Checks:

- before the background turns on (z > 15.1, the last redshift of
  HM2012's table), benzine's T falls as a^-2 from 30 K;
- after the background turns on, T rises past 1e4 K;
- at z = 3, 2 and 0 (the snapshots nearest to them, with Grackle at the
  same a), T and x_HI of the equilibrium run against Grackle's
  equilibrium parcel, and of the non-equilibrium run against its
  non-equilibrium parcel within 10 percent (issue 14's bound); the
  equilibrium run against the non-equilibrium parcel shows the gap the
  option closes (z = 3 xfail);
- the non-equilibrium run is uniform and follows the adiabat too.

Measured (2026-12-23, 4^3 box, 400 base steps, the benzine run 156 s on
a loaded machine):

- T / (30 K (a0/a)^2) = 1.0017 at z = 47, 33, 26, 22 and 19: the kick
  integrates the Hubble term exactly (u a^2 constant; the 0.17 percent is
  the initial T -> u, GASOLINE's m_H and k_B against the cooling's). It was
  0.63, 0.51 and 0.45 at z = 47, 33, 26 when each kick held -2 H u fixed.
- Against the equilibrium parcel: T -1.5, -0.7, +0.2 percent and x_HI
  +1.1, +0.5, +2.7 percent at z = 3, 2, 0.
- Against the non-equilibrium parcel: T -18.2, -8.1, -0.4 percent and x_HI
  +15.6, +6.3, +3.1 percent at z = 3, 2, 0; z = 3 is xfail. The two
  Grackle parcels themselves differ by as much: the non-equilibrium one is
  heated by HeII reionisation (T 7600 K at z = 6 to 12300 K at z = 3 at
  the mean density), whose heat equilibrium ionisation never deposits; it
  fades by z = 0. The gap is equilibrium against non-equilibrium, not an
  error of benzine's rates.

Measured (2026-12-24, the same box) with ``gas.cooling_ionisation =
"non_equilibrium"`` against the non-equilibrium parcel: T -0.78, -0.43,
+0.17 percent and x_HI +1.65, +0.70, +2.59 percent at z = 3, 2, 0; the
adiabat 1.0017 as above. That run takes 2.3 s of CPU against the
equilibrium run's 22.3 s (no nested root solves for T and n_e, and the
rates from a table in ln T); the whole test 25.5 s of CPU against 27.2 s
before the second run, within the loaded machine's noise (131 s against
102 s wall).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import REFERENCE
from test_cli import cli_binary, read_array

gracklepy = pytest.importorskip("gracklepy", reason="gracklepy is not installed")

CLOUDY = REFERENCE / "grackle" / "CloudyData_UVB=HM2012.h5"
X = 0.76
# Planck 2015 (TT+lowP+lensing+ext), as cosmo16 uses.
H = 0.6774
OMEGA_M, OMEGA_L, OMEGA_B = 0.3089, 0.6911, 0.0486
H0_S = H * 100e5 / 3.085678e24
# GASOLINE's constants (benzine_io::units).
KBOLTZ, MHYDR, MSOLG, GCGS, KPCCM = 1.38e-16, 1.67e-24, 1.99e33, 6.67e-8, 3.085678e21
M_H = 1.67262171e-24
RHO_CRIT0 = 3 * H0_S**2 / (8 * np.pi * 6.6743e-8)
A0, T0 = 0.01, 30.0
N = 4
#: Base steps of 34.5 Myr (equal in cosmic time, 13.8 Gyr in all): three
#: snapshots before T reaches the floor (z 50, 32, 25). The first steps,
#: when the Hubble time is shorter, are cut into rungs by DensityStep,
#: eta / sqrt(G rho) with eta = 0.05: a few tenths of 1/H for gas at the
#: mean baryon density.
N_STEPS = 400


def write_tipsy_gas(path: Path, a: float, pos, mass, temp, eps):
    """Standard (big-endian) Tipsy, gas only."""
    n = len(pos)
    header = np.zeros(1, dtype=[("time", ">f8"), ("n", ">i4"), ("dim", ">i4"),
                                ("nsph", ">i4"), ("ndark", ">i4"), ("nstar", ">i4"),
                                ("pad", ">i4")])
    header["time"], header["n"], header["dim"], header["nsph"] = a, n, 3, n
    gas = np.zeros(n, dtype=[(f, ">f4") for f in (
        "mass", "x", "y", "z", "vx", "vy", "vz", "rho", "temp", "hsmooth", "metals", "phi")])
    gas["mass"] = mass
    gas["x"], gas["y"], gas["z"] = pos.T
    gas["temp"] = temp
    gas["hsmooth"] = eps
    with open(path, "wb") as f:
        f.write(header.tobytes())
        f.write(gas.tobytes())


def read_tipsy_gas(path: Path):
    """(a, temperatures) of a standard Tipsy gas-only snapshot."""
    raw = path.read_bytes()
    a = np.frombuffer(raw[:8], ">f8")[0]
    nsph = np.frombuffer(raw[16:20], ">i4")[0]
    gas = np.frombuffer(raw[32:32 + 48 * nsph], ">f4").reshape(nsph, 12)
    return float(a), gas[:, 8].astype(float)


def read_tipsy_density(path: Path) -> float:
    """The mean gas density (code units) of a standard Tipsy gas-only
    snapshot."""
    raw = path.read_bytes()
    nsph = np.frombuffer(raw[16:20], ">i4")[0]
    gas = np.frombuffer(raw[32:32 + 48 * nsph], ">f4").reshape(nsph, 12)
    return float(gas[:, 7].astype(float).mean())


def benzine_history(tmp: Path, n_steps: int, non_equilibrium: bool = False):
    """Run the box; (a, T, x_HI, spread of T) of every snapshot, T and
    x_HI the means over the particles (which agree to round-off), and the
    ratio of the gas's SPH density to the mean baryon density (constant
    in comoving units: the lattice's kernel estimate, 1.17 here). With
    ``non_equilibrium``, ``gas.cooling_ionisation = "non_equilibrium"``."""
    ionisation = "non_equilibrium" if non_equilibrium else "equilibrium"
    kpc = 1000.0  # the box: 1 comoving Mpc
    msol = 1e12
    time_s = np.sqrt((kpc * KPCCM) ** 3 / (GCGS * msol * MSOLG))
    h0_code = H0_S * time_s
    rho_b_code = OMEGA_B * 3 * h0_code**2 / (8 * np.pi)
    gas_const = kpc * KPCCM * KBOLTZ / MHYDR / GCGS / msol / MSOLG
    g = (np.arange(N) + 0.5) / N - 0.5
    pos = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    ic = tmp / "cosmo.std"
    write_tipsy_gas(ic, A0, pos, rho_b_code / N**3, T0, 0.01)
    toml = f"""
[run]
input = "{ic}"
output = "{tmp / 'cosmo'}"
n_steps = {n_steps}
output_interval = 1
log_interval = {n_steps}
density_step = true
eta = 0.05
max_rung = 8
mass_unit_msun = {msol!r}
length_unit_kpc = {kpc!r}
threads = 1
[gravity]
enabled = false
periodic = 1.0
[cosmology]
comoving = true
hubble0 = {float(h0_code)!r}
omega_matter = {OMEGA_M!r}
omega_lambda = {OMEGA_L!r}
redshift_final = 0.0
[gas]
enabled = true
n_smooth = 16
gas_const = {float(gas_const)!r}
mean_molecular_weight = {float(1 / (X + (1 - X) / 4))!r}
analytic_hubble_cooling = true
cooling = true
uv_background = true
temperature_floor = 1.0
ion_output = true
cooling_ionisation = "{ionisation}"
"""
    (tmp / "cosmo.toml").write_text(toml)
    run = subprocess.run([str(cli_binary()), "run", str(tmp / "cosmo.toml")],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    out = []
    for k in range(1, n_steps + 1):
        snap = tmp / f"cosmo.{k:06d}"
        a, t = read_tipsy_gas(snap)
        _, hi = read_array(Path(f"{snap}.HI"))
        out.append((a, t.mean(), hi.mean(), np.ptp(t) / t.mean()))
    return np.array(out), read_tipsy_density(tmp / "cosmo.000001") / rho_b_code


def cosmic_time(a):
    """t(a) in s for the flat Planck cosmology (matter + Lambda)."""
    x = OMEGA_L / OMEGA_M * np.asarray(a) ** 3
    return 2 / (3 * H0_S * np.sqrt(OMEGA_L)) * np.arcsinh(np.sqrt(x))


def grackle_history(a_out, density_factor: float, equilibrium: bool = False):
    """Grackle's parcel (module doc) at ``density_factor`` times the mean
    baryon density: (T, x_HI) at each a of ``a_out``. With
    ``equilibrium``, after every step from z = 15.2 on the species are
    taken to ionisation equilibrium at the step's T (module doc)."""
    c = gracklepy.chemistry_data()
    c.use_grackle = 1
    c.with_radiative_cooling = 1
    c.primordial_chemistry = 1
    c.metal_cooling = 0
    c.UVbackground = 1
    c.grackle_data_file = str(CLOUDY)
    c.comoving_coordinates = 0
    c.a_units = 1.0
    c.a_value = A0
    c.density_units = M_H
    c.length_units = 1.0
    c.time_units = 1e12
    c.velocity_units = c.length_units / c.time_units
    c.HydrogenFractionByMass = X
    assert c.initialize() == 1
    fc = gracklepy.FluidContainer(c, 1)

    def density(a):
        return density_factor * OMEGA_B * RHO_CRIT0 / a**3 / M_H

    rho = density(A0)
    fc["density"][:] = rho
    # Neutral, as benzine's equilibrium at 30 K.
    fc["HI_density"][:] = X * rho * (1 - 1e-10)
    fc["HII_density"][:] = X * rho * 1e-10
    fc["HeI_density"][:] = (1 - X) * rho * (1 - 1e-10)
    fc["HeII_density"][:] = (1 - X) * rho * 1e-10
    fc["HeIII_density"][:] = 0.0
    fc["e_density"][:] = fc["HII_density"] + fc["HeII_density"] / 4
    for v in ("x_velocity", "y_velocity", "z_velocity"):
        fc[v][:] = 0.0
    fc.calculate_mean_molecular_weight()
    fc["internal_energy"][:] = T0 / c.temperature_units / fc["mean_molecular_weight"] / (c.Gamma - 1)
    out = []
    a = A0
    for a_next in a_out:
        while a < a_next:
            a_new = min(a * np.exp(1e-3), a_next)
            # Expansion: densities scale as a^-3, u as a^-2 (gamma 5/3).
            s = (a / a_new) ** 3
            for f in fc.density_fields:
                fc[f][:] *= s
            fc["internal_energy"][:] *= (a / a_new) ** 2
            c.a_value = 0.5 * (a + a_new)
            fc.solve_chemistry((cosmic_time(a_new) - cosmic_time(a)) / c.time_units)
            a = a_new
            if equilibrium and 1 / a - 1 < 15.2:
                equilibrate(c, fc)
        fc.calculate_temperature()
        out.append((fc["temperature"][0], fc["HI_density"][0] / (X * fc["density"][0])))
    return np.array(out)


def equilibrate(c, fc):
    """The species to ionisation equilibrium at the parcel's T: chemistry
    alone (cooling off) for three calls of 1e15 s, long against the
    photoionisation times after reionisation (1/Gamma_HI ~ 1e12-1e13 s,
    1/Gamma_HeII ~ 1e14 s), u reset to the same T after each (the new mu).
    The heat of ionising the gas at reionisation is therefore never
    deposited, as in benzine's equilibrium."""
    fc.calculate_temperature()
    t = fc["temperature"].copy()
    c.with_radiative_cooling = 0
    for _ in range(3):
        fc.solve_chemistry(1e15 / c.time_units)
        fc.calculate_mean_molecular_weight()
        fc["internal_energy"][:] = t / c.temperature_units / fc["mean_molecular_weight"] / (c.Gamma - 1)
    c.with_radiative_cooling = 1


@pytest.fixture(scope="module")
def histories(tmp_path_factory):
    if not CLOUDY.is_file():
        pytest.skip(f"Grackle's UVB table not found at {CLOUDY}")
    tmp = tmp_path_factory.mktemp("cosmo")
    b, f = benzine_history(tmp, N_STEPS)
    g = grackle_history(b[:, 0], f)
    ge = grackle_history(b[:, 0], f, equilibrium=True)
    bn, fn = benzine_history(tmp_path_factory.mktemp("cosmo_noneq"), N_STEPS, non_equilibrium=True)
    # The same lattice, so the same SPH density and snapshot times.
    assert fn == f and np.array_equal(bn[:, 0], b[:, 0])
    return b, g, ge, bn


def test_uniform_box_stays_uniform(histories):
    b = histories[0]
    # Every particle has the same history: T spread at round-off level.
    assert np.max(b[:, 3]) < 1e-6, np.max(b[:, 3])


def test_adiabatic_before_reionisation(histories):
    b = histories[0]
    a, t = b[:, 0], b[:, 1]
    pre = (1 / a - 1 > 16.0) & (t > 1.05)
    assert pre.sum() >= 3, "too few snapshots before the background turns on"
    adiabatic = T0 * (A0 / a[pre]) ** 2
    # The equilibrium gas is neutral below 1e3 K (no Compton coupling), so
    # only the Hubble expansion acts, which the kick integrates exactly:
    # u a^2 constant. Measured 1.7e-3 at every snapshot, a constant offset
    # from the initial T -> u (GASOLINE's m_H and k_B in the Tipsy reader's
    # gas_const, the cooling's own in T(u)); bound 1e-2 (the is 10
    # percent).
    dev = np.max(np.abs(t[pre] / adiabatic - 1))
    print(f"adiabatic phase: {pre.sum()} snapshots, largest deviation {dev:.3e}")
    assert dev < 1e-2, dev


def test_photoheated_past_1e4_kelvin(histories):
    b = histories[0]
    post = 1 / b[:, 0] - 1 < 6
    assert np.max(b[post, 1]) > 1e4, np.max(b[post, 1])


def compare(b, g, z):
    """(z of the snapshot nearest z, T and x_HI of benzine over Grackle's - 1)."""
    k = int(np.argmin(np.abs(1 / b[:, 0] - 1 - z)))
    zk = 1 / b[k, 0] - 1
    assert abs(zk - z) < 0.1
    return zk, b[k, 1] / g[k, 0] - 1, b[k, 2] / g[k, 1] - 1


@pytest.mark.parametrize("z", [3.0, 2.0, 0.0])
def test_temperature_and_hi_against_grackle_in_equilibrium(histories, z):
    """Like with like: Grackle's parcel with its species taken to
    ionisation equilibrium after every step (``equilibrate``)."""
    b, _, ge, _ = histories
    zk, dt, dhi = compare(b, ge, z)
    print(f"z = {zk:.3f}, against Grackle in equilibrium: T {dt:+.4f}, x_HI {dhi:+.4f}")
    # Measured (module doc): T -1.5, -0.7, +0.2 percent, x_HI +1.1, +0.5,
    # +2.7 percent at z = 3, 2, 0; bounds 2 and 3.5 percent (1.3 times the
    # largest; the bound is 10 percent).
    assert abs(dt) < 0.02, dt
    assert abs(dhi) < 0.035, dhi


@pytest.mark.parametrize("z", [
    pytest.param(3.0, marks=pytest.mark.xfail(
        strict=True, reason="measured T -18.2 %, x_HI +15.6 % at z = 3 against Grackle's "
        "non-equilibrium parcel: the HeII reionisation heat that equilibrium ionisation never "
        "deposits (module doc)")),
    2.0,
    0.0,
])
def test_equilibrium_against_grackle_out_of_equilibrium(histories, z):
    """benzine's equilibrium ionisation against Grackle's non-equilibrium
    parcel (the gap the non-equilibrium option closes)."""
    b, g, _, _ = histories
    zk, dt, dhi = compare(b, g, z)
    print(f"z = {zk:.3f}, against Grackle out of equilibrium: T {dt:+.4f}, x_HI {dhi:+.4f}")
    # The bound, 10 percent. Measured (module doc): T -8.1 and
    # -0.4 percent, x_HI +6.3 and +3.1 percent at z = 2 and 0.
    assert abs(dt) < 0.10, dt
    assert abs(dhi) < 0.10, dhi


@pytest.mark.parametrize("z", [3.0, 2.0, 0.0])
def test_temperature_and_hi_against_grackle(histories, z):
    """benzine's non-equilibrium ionisation (``gas.cooling_ionisation =
    "non_equilibrium"``) against Grackle's non-equilibrium parcel, the
    issue's comparison."""
    _, g, _, bn = histories
    zk, dt, dhi = compare(bn, g, z)
    print(f"z = {zk:.3f}, non-equilibrium against Grackle out of equilibrium: "
          f"T {dt:+.4f}, x_HI {dhi:+.4f}")
    # The bound, 10 percent. Measured (module doc): T -0.78, -0.43,
    # +0.17 percent, x_HI +1.65, +0.70, +2.59 percent at z = 3, 2, 0.
    assert abs(dt) < 0.10, dt
    assert abs(dhi) < 0.10, dhi


def test_non_equilibrium_run_stays_uniform_and_adiabatic(histories):
    """The non-equilibrium run: every particle the same history, and the
    adiabatic a^-2 before the background turns on, as the equilibrium run
    (same bounds)."""
    bn = histories[3]
    assert np.max(bn[:, 3]) < 1e-6, np.max(bn[:, 3])
    a, t = bn[:, 0], bn[:, 1]
    pre = (1 / a - 1 > 16.0) & (t > 1.05)
    assert pre.sum() >= 3
    dev = np.max(np.abs(t[pre] / (T0 * (A0 / a[pre]) ** 2) - 1))
    print(f"non-equilibrium adiabatic phase: largest deviation {dev:.3e}")
    assert dev < 1e-2, dev
