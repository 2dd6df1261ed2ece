"""yt reads benzine's HDF5 snapshots (issue 12): ``yt.load`` gives them
to its GADGET-HDF5 frontend (the GIZMO variant of it), and with ``benzine.yt_unit_base`` the
positions, masses, velocities (peculiar), densities, internal energies
and temperatures come back in physical cgs, for a run in GASOLINE's
units, open or comoving. The expected values are computed here from G,
the kiloparsec and the solar mass, and the expansion factor."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

import benzine

yt = pytest.importorskip("yt")
pytestmark = pytest.mark.skipif(
    not benzine.HDF5_ENABLED, reason="benzine built without HDF5"
)
logging.getLogger("yt").setLevel(logging.WARNING)

# GASOLINE's cgs constants, which dMsolUnit and dKpcUnit are defined with
# (test_hdf5.py checks them against CODATA/IAU values).
G_CGS, MSUN_G, KPC_CM = 6.67e-8, 1.99e33, 3.085678e21
MSOL, KPC = 2.325e5, 3.0


def snapshot(seed: int = 1) -> benzine.Snapshot:
    rng = np.random.default_rng(seed)
    ng, nd = 40, 30
    n = ng + nd
    kind = np.array([benzine.GAS] * ng + [benzine.DARK] * nd, dtype=np.uint8)
    gas = kind == benzine.GAS
    return benzine.Snapshot(
        time=0.0,
        pos=rng.random((n, 3)) * 10.0,  # inside the box [0, 10)^3
        vel=rng.random((n, 3)) - 0.5,
        mass=0.5 + rng.random(n),
        eps=np.full(n, 0.05),
        pot=-rng.random(n),
        id=np.arange(n, dtype=np.uint64)[::-1].copy(),
        kind=kind,
        rho=np.where(gas, 0.5 + rng.random(n), 0.0),
        u=np.where(gas, 1.0 + rng.random(n), 0.0),
        h=np.where(gas, 0.3 + 0.1 * rng.random(n), 0.0),
        metals=np.where(gas, 0.01, 0.0),
    )


def by_id(ad, ptype: str, field: str, unit: str) -> np.ndarray:
    order = np.argsort(np.asarray(ad[ptype, "ParticleIDs"]))
    return np.asarray(ad[ptype, field].to(unit))[order]


@pytest.mark.parametrize(
    "case",
    [
        # (comoving, a, OmegaLambda): an open-cosmology-free run; a comoving
        # one yt treats as cosmological (OmegaLambda != 0); a comoving
        # Einstein-de Sitter one, which yt reads at a = 1, so that the
        # unit_base is physical at the file's a.
        (False, 1.0, 0.0),
        (True, 0.25, 0.7),
        (True, 0.5, 0.0),
    ],
)
def test_yt_reads_physical_values(tmp_path: Path, case: tuple[bool, float, float]) -> None:
    comoving, a, omega_lambda = case
    s = snapshot()
    s.time = a if comoving else 2.0
    gas_const, mu = 0.7, 1.2
    path = tmp_path / "snap.hdf5"
    benzine.write_snapshot(
        path, s, comoving=comoving, box_size=10.0,
        omega0=1.0 - omega_lambda if comoving else 0.0, omega_lambda=omega_lambda,
        hubble_param=0.7 if comoving else 0.0,
        mass_unit_msun=MSOL, length_unit_kpc=KPC,
        gas_const=gas_const, mean_molecular_weight=mu,
    )
    ds = yt.load(str(path), unit_base=benzine.yt_unit_base(path))
    # Which frontend: GADGET-HDF5's, as its GIZMO subclass (GIZMO's test
    # takes any GADGET-HDF5 file with a 1-D PartType0/Metallicity; yt
    # prefers the subclass), and that it agrees about cosmology.
    from yt.frontends.gadget.api import GadgetHDF5Dataset

    assert isinstance(ds, GadgetHDF5Dataset)
    assert type(ds).__name__ == "GizmoDataset"
    assert bool(ds.cosmological_simulation) == (comoving and omega_lambda != 0.0)
    ad = ds.all_data()
    gas = s.kind == benzine.GAS
    dark = ~gas
    assert len(ad["PartType0", "Masses"]) == gas.sum()
    assert len(ad["PartType1", "Masses"]) == dark.sum()

    m_g = MSOL * MSUN_G
    l_cm = KPC * KPC_CM
    t_s = math.sqrt(l_cm**3 / (G_CGS * m_g))
    v_cms = l_cm / t_s
    # The file's ids are reversed: sort the expectations the same way.
    for ptype, sel in (("PartType0", gas), ("PartType1", dark)):
        order = np.argsort(s.id[sel])
        pos = s.pos[sel][order]
        vel = s.vel[sel][order]
        # Physical position a x L; peculiar velocity a (dx/dt) L/T.
        # yt's unit conversions are float64 products: measured worst
        # 2.2e-16 relative (one ulp) over every field and case here;
        # 1e-12 allows for the a and h factors' rounding in other builds.
        tol = dict(rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(by_id(ad, ptype, "Coordinates", "cm"), pos * a * l_cm, **tol)
        np.testing.assert_allclose(by_id(ad, ptype, "Velocities", "cm/s"), vel * a * v_cms, **tol)
        np.testing.assert_allclose(
            by_id(ad, ptype, "Masses", "g"), s.mass[sel][order] * m_g, **tol
        )
    order = np.argsort(s.id[gas])
    np.testing.assert_allclose(
        by_id(ad, "PartType0", "Density", "g/cm**3"),
        s.rho[gas][order] * m_g / (a * l_cm) ** 3, rtol=1e-12,
    )
    np.testing.assert_allclose(
        by_id(ad, "PartType0", "InternalEnergy", "cm**2/s**2"),
        s.u[gas][order] * v_cms**2, rtol=1e-12,
    )
    np.testing.assert_allclose(
        by_id(ad, "PartType0", "SmoothingLength", "cm"),
        s.h[gas][order] * a * l_cm, rtol=1e-12,
    )
    # The temperature benzine writes, T = u (gamma - 1) mu / gas_const,
    # in K; GIZMO's field list gives the on-disk Temperature no unit
    # (dimensionless), so the values are compared as they are.
    t_order = np.argsort(np.asarray(ad["PartType0", "ParticleIDs"]))
    np.testing.assert_allclose(
        np.asarray(ad["PartType0", "Temperature"])[t_order],
        s.u[gas][order] * (2.0 / 3.0) * mu / gas_const, rtol=1e-12,
    )
    # The box: BoxSize code lengths, comoving where yt knows of a.
    np.testing.assert_allclose(
        float(ds.domain_width[0].to("cm")), 10.0 * a * l_cm, rtol=1e-12
    )
    # The gas density field yt's SPH machinery builds on: ("gas",
    # "density") is the particles' own.
    np.testing.assert_allclose(
        np.sort(np.asarray(ad["gas", "density"].to("g/cm**3"))),
        np.sort(s.rho[gas] * m_g / (a * l_cm) ** 3), rtol=1e-12,
    )


def test_without_unit_base_yt_assumes_gadget_units(tmp_path: Path) -> None:
    # What yt_unit_base is for: on its own, yt reads a benzine file in
    # GADGET's default units (kpc, 1e10 Msun), whatever the file declares.
    s = snapshot()
    s.time = 2.0
    path = tmp_path / "snap.hdf5"
    benzine.write_snapshot(path, s, box_size=10.0, mass_unit_msun=MSOL, length_unit_kpc=KPC)
    ds = yt.load(str(path))
    ad = ds.all_data()
    got = np.sort(np.asarray(ad["PartType1", "Masses"].to("Msun")))
    dark = s.kind == benzine.DARK
    np.testing.assert_allclose(got, np.sort(s.mass[dark]) * 1e10, rtol=1e-12)


def test_yt_unit_base_needs_units(tmp_path: Path) -> None:
    path = tmp_path / "nounits.hdf5"
    benzine.write_snapshot(path, snapshot())
    with pytest.raises(benzine.BenzineError, match="no unit system"):
        benzine.yt_unit_base(path)
