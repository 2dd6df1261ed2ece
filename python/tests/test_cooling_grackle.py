"""benzine's primordial cooling against Grackle (the ``gracklepy`` wheel),
for the same gas: issue 14's comparison of cooling times, ionisation
fractions and photo-heated equilibrium temperatures.

How Grackle's *equilibrium* is obtained: ``primordial_chemistry = 1``
(the six-species network, non-equilibrium in general) evolved at fixed
density and fixed temperature to chemical equilibrium: ``solve_chemistry``
with ``with_radiative_cooling = 0``, the internal energy reset to the
target T (with the new mean molecular weight) after every call, the call's
dt doubling up to a cap, until x_HI, x_HeII and x_e change by less than
1e-7 (relative) from one call of the capped dt to the next; then one more
call with ten times the cap must change them by less than 1e-6 (the check
that it is equilibrium, not a slow drift). Grackle's solver prints
"MULTI_COOL iter > 10000" for some calls (about 20 per density without a
background, up to 19 with it at n_H >= 1): a call that runs out of
subcycles stops early but keeps its progress, and a smaller cap makes more
of them (measured: 323 at a hundredth of it), so they are a cell whose
subcycles stay short, not too long a dt; the fixed point and the drift
check above hold regardless. The cooling time is then
Grackle's ``calculate_cooling_time`` for those fractions with cooling on.
The UV background is Grackle's HM2012 from ``CloudyData_UVB=HM2012.h5``
(``UVbackground = 1``; ``metal_cooling = 0``: Z = 0). benzine's side is
``benzine.cooling_equilibrium`` (ionisation equilibrium solved directly,
``benzine_sph::cooling``).

Both use the same UVB rates (the same table), Abel et al.'s (1997)
collisional ionisation and HII recombination, Cen's (1992) HeIII
recombination and Lenzuni et al.'s (1991) HI ionisation by atom impacts
(without which x_HII at 1e4 K is 11 percent low); they differ in the HeII radiative recombination (Hui &
Gnedin 1997 vs Grackle's 3.92e-13 T_eV^-0.6353: 2 percent at 1e4 K),
bremsstrahlung (1.42e-27 vs 1.43e-27) and Compton's coefficient (from
the constants vs 5.65e-36: 1 percent). Grackle evaluates its rates from
log-T tables; benzine evaluates the fits.

With metals: the same equilibrium species, Grackle's ``metal_cooling =
1`` with ``metal_density`` = Z rho at Grackle's solar Z = 0.01295 (the
HM2012 Cloudy table with the background, ``CloudyData_noUVB.h5``
without it, as benzine), against ``benzine.cooling_equilibrium(...,
metallicity=Z)``: cooling times within 1.2 percent (0.64 at z = 0, 1.17
and 0.71 at z = 3 without and with the background).

Measured (this file, gracklepy 1.2 / libgrackle 3.4.1): cooling times
within 1.9 percent with the background (4 and 5 of 153 cells, at z = 0
and 3, left out as near heating = cooling) and 3.7 percent without it
(at 1e4 K; 0.7 percent above); x_HI within 0.4 percent; equilibrium
temperatures within 0.13 percent.
"""

from __future__ import annotations

import numpy as np
import pytest

import benzine
from conftest import REFERENCE

gracklepy = pytest.importorskip("gracklepy", reason="gracklepy is not installed")

CLOUDY = REFERENCE / "grackle" / "CloudyData_UVB=HM2012.h5"
CLOUDY_NO_UVB = REFERENCE / "grackle" / "CloudyData_noUVB.h5"
#: Grackle's SolarMetalFractionByMass, the metallicity of the metal tests.
Z_SUN = 0.01295
X = 0.76
#: Grackle's mass_hydrogen_cgs: its density unit here, so code density is
#: n_H / X for either code.
M_H_GRACKLE = 1.67262171e-24
TIME_UNITS = 1e16


def _chemistry(z: float, uv: bool, cooling: bool, metals: bool = False):
    c = gracklepy.chemistry_data()
    c.use_grackle = 1
    c.with_radiative_cooling = int(cooling)
    c.primordial_chemistry = 1
    c.metal_cooling = int(metals)
    c.UVbackground = int(uv)
    # Metals without a background: the Cloudy table without radiation, as
    # benzine takes (the HM2012 one holds the background's ionisation).
    c.grackle_data_file = str(CLOUDY if uv or not metals else CLOUDY_NO_UVB)
    c.comoving_coordinates = 0
    c.a_units = 1.0
    c.a_value = 1.0 / (1.0 + z)
    c.density_units = M_H_GRACKLE
    c.length_units = 1.0
    c.time_units = TIME_UNITS
    c.velocity_units = c.length_units / c.time_units
    c.HydrogenFractionByMass = X
    assert c.initialize() == 1
    return c


def _fractions(fc, rho):
    return np.array(
        [
            fc["HI_density"] / (X * rho),
            fc["HeII_density"] / ((1 - X) * rho),
            fc["e_density"] / rho,
        ]
    )


def grackle_equilibrium(
    n_h: float, t: np.ndarray, z: float, uv: bool, metallicity: float | None = None
) -> dict:
    """Grackle's chemical equilibrium at fixed (n_H, T) (module doc):
    cooling time (s, Grackle's sign: negative when cooling) and x_HI; with
    ``metallicity`` (mass fraction) also the cooling time of the same gas
    with its metal lines (``metal_cooling = 1``, ``metal_density`` = Z
    rho), ``cooling_time_metals``."""
    c = _chemistry(z, uv, cooling=False)
    n = t.size
    fc = gracklepy.FluidContainer(c, n)
    rho = np.full(n, n_h / X)
    fc["density"][:] = rho
    # Start mostly ionised; the equilibrium does not depend on it.
    fc["HI_density"][:] = 1e-3 * X * rho
    fc["HII_density"][:] = (1 - 1e-3) * X * rho
    fc["HeI_density"][:] = 1e-3 * (1 - X) * rho
    fc["HeII_density"][:] = 1e-3 * (1 - X) * rho
    fc["HeIII_density"][:] = (1 - 2e-3) * (1 - X) * rho
    fc["e_density"][:] = (
        fc["HII_density"] + fc["HeII_density"] / 4 + fc["HeIII_density"] / 2
    )
    for v in ("x_velocity", "y_velocity", "z_velocity"):
        fc[v][:] = 0.0

    def reset_energy():
        fc.calculate_mean_molecular_weight()
        fc["internal_energy"][:] = (
            t / c.temperature_units / fc["mean_molecular_weight"] / (c.Gamma - 1)
        )

    reset_energy()
    # Grackle subcycles each call in at most 10000 steps, of at least its
    # chemistry time: collisional, ~1/n_H (6e11 s at n_H = 100, measured),
    # or with the background ~0.1/Gamma_HI (1e12-1e13 s at any n_H). The
    # cap keeps a call within that, and is > 100 relaxation times 1 / (n_e
    # alpha + Gamma) at every T here (2e13 s at n_H = 100 without UV; 5e13
    # s, 1 / Gamma_HI, with it).
    cap = 1e16 / n_h
    if uv:
        cap = min(cap, 5e15)
    cap /= TIME_UNITS
    dt = min(1e7 / TIME_UNITS, cap)
    last = None
    for _ in range(400):
        fc.solve_chemistry(dt)
        reset_energy()
        cur = _fractions(fc, rho)
        done = (
            last is not None
            and dt >= cap
            and np.all(np.abs(cur - last) <= 1e-7 * np.abs(cur))
        )
        if done:
            break
        last = cur
        dt = min(2 * dt, cap)
    else:
        raise AssertionError(f"Grackle did not reach equilibrium at n_H = {n_h}")
    # Really equilibrium: ten times longer changes nothing.
    fc.solve_chemistry(10 * cap)
    reset_energy()
    after = _fractions(fc, rho)
    drift = np.max(np.abs(after - cur) / np.abs(cur))
    assert drift < 1e-6, f"Grackle still drifts by {drift} at n_H = {n_h}"
    cc = _chemistry(z, uv, cooling=True)
    fc2 = gracklepy.FluidContainer(cc, n)
    for f in list(fc.density_fields) + [
        "internal_energy",
        "x_velocity",
        "y_velocity",
        "z_velocity",
    ]:
        fc2[f][:] = fc[f]
    fc2.calculate_cooling_time()
    fc2.calculate_temperature()
    assert np.allclose(fc2["temperature"], t, rtol=1e-6)
    out = {
        "cooling_time": fc2["cooling_time"] * TIME_UNITS,
        "x_HI": fc["HI_density"] / (X * rho),
    }
    if metallicity is not None:
        cm = _chemistry(z, uv, cooling=True, metals=True)
        fc3 = gracklepy.FluidContainer(cm, n)
        for f in list(fc.density_fields) + [
            "internal_energy",
            "x_velocity",
            "y_velocity",
            "z_velocity",
        ]:
            if f != "metal_density":
                fc3[f][:] = fc[f]
        fc3["metal_density"][:] = metallicity * rho
        fc3.calculate_cooling_time()
        out["cooling_time_metals"] = fc3["cooling_time"] * TIME_UNITS
    return out


def grackle_equilibrium_temperature(n_h: float, z: float) -> float:
    """Where Grackle's net rate in chemical equilibrium changes sign on a
    fine T grid (120 points from 3e3 to 2e5 K, 3.6 percent apart), linearly
    interpolated in 1/t_cool (the net rate per unit energy)."""
    t = np.logspace(np.log10(3e3), np.log10(2e5), 120)
    inv = 1.0 / grackle_equilibrium(n_h, t, z, uv=True)["cooling_time"]
    # Grackle: negative cooling time = cooling; heating below T_eq.
    k = np.nonzero((inv[:-1] > 0) & (inv[1:] <= 0))[0]
    assert k.size == 1, f"no single heating-to-cooling crossing at n_H = {n_h}"
    i = k[0]
    w = inv[i] / (inv[i] - inv[i + 1])
    return float(np.exp(np.log(t[i]) + w * (np.log(t[i + 1]) - np.log(t[i]))))


N_H = np.logspace(-6, 2, 9)
T = np.logspace(4, 8, 17)
CASES = [(z, uv) for z in (0.0, 3.0) for uv in (False, True)]


@pytest.fixture(scope="module")
def cloudy():
    for path in (CLOUDY, CLOUDY_NO_UVB):
        if not path.is_file():
            pytest.skip(f"Grackle's Cloudy table not found at {path}")
    return CLOUDY


@pytest.fixture(scope="module")
def grid(cloudy):
    """Both codes' cooling times and x_HI over the grid, per (z, uv)."""
    out = {}
    for z, uv in CASES:
        g = [grackle_equilibrium(n, T, z, uv, metallicity=Z_SUN) for n in N_H]
        uvb = "hm2012" if uv else None
        b = benzine.cooling_equilibrium(N_H[:, None], T[None, :], z, uvb)
        bz = benzine.cooling_equilibrium(N_H[:, None], T[None, :], z, uvb, metallicity=Z_SUN)
        out[z, uv] = (
            np.array([x["cooling_time"] for x in g]),
            np.array([x["x_HI"] for x in g]),
            b,
            np.array([x["cooling_time_metals"] for x in g]),
            bz,
        )
    return out


def _report(name, dev):
    i = np.unravel_index(np.argmax(dev), dev.shape)
    print(f"{name}: max deviation {dev.max():.3%} at n_H = {N_H[i[0]]:.0e}, T = {T[i[1]]:.2e}")
    return dev.max()


#: Cells where heating and cooling nearly cancel are left out of the
#: cooling-time comparison: there t_cool = u / (C - H) is the small
#: difference of two large rates, diverging at the thermal equilibrium, so
#: a 2 percent difference in C or H moves it by 2 / (1 - H/C) percent.
#: Kept: |C - H| >= 0.25 (C + H) (benzine's rates), where a 10 percent
#: figure tests the rates, not the cancellation. The equilibrium
#: temperature test covers the band.
NEAR_BALANCE = 0.25


@pytest.mark.parametrize("z,uv", CASES)
def test_cooling_time_matches_grackle(grid, z, uv):
    """Cooling times within 10 percent (issue 14's figure) over n_H
    1e-6..1e2 cm^-3, T 1e4..1e8 K, Z = 0."""
    t_g, _, b, _, _ = grid[z, uv]
    balanced = np.abs(b["cooling"] - b["heating"]) < NEAR_BALANCE * (b["cooling"] + b["heating"])
    keep = ~balanced
    # Grackle's sign: negative when cooling; benzine's: positive.
    dev = np.where(keep, np.abs(b["cooling_time"] / -t_g - 1), 0.0)
    print(f"{balanced.sum()} of {keep.size} cells near heating = cooling left out")
    worst = _report(f"cooling time z={z} uv={uv}", dev)
    assert worst < 0.10


@pytest.mark.parametrize("z,uv", CASES)
def test_cooling_time_with_metals_matches_grackle(grid, z, uv):
    """Solar metallicity (Grackle's Z_sun = 0.01295), the Cloudy metal
    lines on in both: cooling times within 10 percent (issue 14's figure)
    on the same grid, the cells near heating = cooling left out as above."""
    _, _, _, t_g, b = grid[z, uv]
    balanced = np.abs(b["cooling"] - b["heating"]) < NEAR_BALANCE * (b["cooling"] + b["heating"])
    keep = ~balanced
    dev = np.where(keep, np.abs(b["cooling_time"] / -t_g - 1), 0.0)
    print(f"{balanced.sum()} of {keep.size} cells near heating = cooling left out")
    worst = _report(f"cooling time with metals z={z} uv={uv}", dev)
    assert worst < 0.10


@pytest.mark.parametrize("z,uv", CASES)
def test_hi_fraction_matches_grackle(grid, z, uv):
    """x_HI within 10 percent (issue 14's figure) on the same grid."""
    _, x_g, b, _, _ = grid[z, uv]
    dev = np.abs(b["x_HI"] / x_g - 1)
    worst = _report(f"x_HI z={z} uv={uv}", dev)
    assert worst < 0.10


@pytest.mark.parametrize("z", [0.0, 3.0])
def test_equilibrium_temperature_matches_grackle(cloudy, z):
    """The temperature of photo-heated gas in thermal equilibrium within 5
    percent (issue 14's figure) at n_H 1e-4..1e-1 cm^-3."""
    n_h = np.array([1e-4, 1e-3, 1e-2, 1e-1])
    ours = benzine.equilibrium_temperature(n_h, z, "hm2012")
    theirs = np.array([grackle_equilibrium_temperature(n, z) for n in n_h])
    dev = np.abs(ours / theirs - 1)
    for n, a, b, d in zip(n_h, ours, theirs, dev):
        print(f"T_eq z={z} n_H={n:.0e}: benzine {a:.4g} K, Grackle {b:.4g} K ({d:.2%})")
    assert dev.max() < 0.05


def test_bad_input_is_an_error():
    with pytest.raises(benzine.InputError, match="n_H"):
        benzine.cooling_equilibrium(-1.0, 1e4, 0.0, None)
    with pytest.raises(benzine.InputError, match="temperature"):
        benzine.cooling_equilibrium(1.0, np.nan, 0.0, None)
    with pytest.raises(benzine.ParameterError, match="hm2012"):
        benzine.cooling_equilibrium(1.0, 1e4, 20.0, "hm2012")
    with pytest.raises(benzine.ParameterError, match="uvb"):
        benzine.cooling_equilibrium(1.0, 1e4, 0.0, "hm2013")  # type: ignore[arg-type]
    with pytest.raises(benzine.BenzineError, match="sign change"):
        benzine.equilibrium_temperature([1e-3], 0.0, None)
    with pytest.raises(benzine.InputError, match="metallicity"):
        benzine.cooling_equilibrium(1.0, 1e4, 0.0, None, metallicity=-0.01)
    with pytest.raises(benzine.InputError, match="FG2011"):
        benzine.cooling_equilibrium(1.0, 1e4, 0.0, "fg2011", metallicity=Z_SUN)
