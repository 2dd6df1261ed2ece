"""benzine.cosmological_ic, linear_power and growth_factor against colossus
(Diemer 2018; its own Eisenstein & Hu 1998 with baryons, sigma_8
normalisation and growth factor) and against their conventions."""

from __future__ import annotations

import numpy as np
import pytest

import benzine

colossus = pytest.importorskip("colossus.cosmology.cosmology")
ps = pytest.importorskip("colossus.cosmology.power_spectrum")

FLAT = {"flat": True, "H0": 68.0, "Om0": 0.31, "Ob0": 0.049, "sigma8": 0.81,
        "ns": 0.965, "relspecies": False, "Tcmb0": 2.7255}


def test_power_spectrum_against_colossus() -> None:
    c = colossus.setCosmology("benzine-flat", FLAT)
    k = np.logspace(-3, 1, 40)
    for z in (0.0, 1.0, 49.0):
        ours = benzine.linear_power(k, z)
        theirs = c.matterPowerSpectrum(k, z=z, model="eisenstein98")
        # The same fit and normalisation, independent code: 1 percent is
        # the brief's bound (measured below 1e-4 in the Rust test).
        assert np.max(np.abs(ours / theirs - 1)) < 0.01


def test_transfer_shape_against_colossus_eh98() -> None:
    # P / k^ns is T^2 up to a constant: compare the shape with colossus's
    # transfer function directly (normalised at the smallest k).
    k = np.logspace(-4, 1, 30)
    t = ps.modelEisenstein98(k, 0.68, 0.31, 0.049, 2.7255)
    p = benzine.linear_power(k, 0.0)
    shape = np.sqrt(p / k**0.965)
    assert np.max(np.abs(shape / shape[0] / (t / t[0]) - 1)) < 0.01


@pytest.mark.parametrize("om, ol", [(0.31, 0.69), (0.3, 0.5)])
def test_growth_against_colossus(om: float, ol: float) -> None:
    c = colossus.setCosmology(
        f"benzine-{om}-{ol}",
        {"flat": abs(om + ol - 1) < 1e-12, "H0": 70.0, "Om0": om, "Ode0": ol,
         "Ob0": 0.045, "sigma8": 0.8, "ns": 0.96, "relspecies": False},
    )
    a = np.array([0.01, 0.05, 0.2, 0.5, 0.9])
    d, f = benzine.growth_factor(a, om, ol)
    # colossus tabulates and interpolates D: 1e-4 (measured ~2e-5).
    assert np.max(np.abs(d / c.growthFactor(1 / a - 1) - 1)) < 1e-4
    # f against a centred difference of colossus's D in ln a (step 1e-3:
    # truncation ~1e-7, its interpolation ~1e-5).
    h = 1e-3
    dl = (np.log(c.growthFactor(1 / (a * np.exp(h)) - 1))
          - np.log(c.growthFactor(1 / (a * np.exp(-h)) - 1))) / (2 * h)
    assert np.max(np.abs(f / dl - 1)) < 1e-3


def test_box_conventions_and_code_units() -> None:
    b = benzine.cosmological_ic(8, 50.0, 30.0, seed=3, gas=True)
    assert len(b) == 2 * 8**3
    assert b.pos.min() >= 0 and b.pos.max() < 50.0
    assert np.isclose(b.a, 1 / 31)
    code = b.to_code_units()
    assert isinstance(code, benzine.Snapshot)
    assert code.time == b.a
    assert np.isclose(code.mass.sum(), 0.31, rtol=1e-12)
    assert code.pos.min() >= -0.5 and code.pos.max() < 0.5
    # dx/dt in code units = v_pec / (a * velocity unit).
    v_unit = b.units["velocity_km_s"]
    assert np.allclose(code.vel * b.a * v_unit, b.vel, rtol=1e-12, atol=0)
    assert np.isclose(b.units["hubble0"], np.sqrt(8 * np.pi / 3), rtol=1e-12)
    assert (b.kind[: 8**3] == benzine.GAS).all() and (b.kind[8**3 :] == benzine.DARK).all()
    assert "comoving = true" in b.params_toml


def test_same_seed_same_box_and_bad_input(tmp_path) -> None:
    a = benzine.cosmological_ic(8, 50.0, 30.0, seed=3)
    b = benzine.cosmological_ic(8, 50.0, 30.0, seed=3)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.vel, b.vel)
    with pytest.raises(benzine.ParameterError, match="box"):
        benzine.cosmological_ic(8, -1.0, 30.0)
    with pytest.raises(benzine.ParameterError, match="n_grid"):
        benzine.cosmological_ic(7, 50.0, 30.0)
    with pytest.raises(benzine.ParameterError, match="omega_b"):
        benzine.cosmological_ic(8, 50.0, 30.0, omega_b=0.5)
    with pytest.raises(benzine.FileError, match="missing.dat"):
        benzine.cosmological_ic(8, 50.0, 30.0, transfer_table=tmp_path / "missing.dat")
    bad = tmp_path / "bad.dat"
    bad.write_text("0.001 1.0\n0.01 x\n")
    with pytest.raises(benzine.FormatError, match="bad.dat"):
        benzine.cosmological_ic(8, 50.0, 30.0, transfer_table=bad)
