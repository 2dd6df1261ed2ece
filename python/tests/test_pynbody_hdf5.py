"""pynbody reads benzine's HDF5 snapshots (issue 12) through its
GADGET-HDF5 loader, with each array's units from the EAGLE-style
attributes benzine writes: positions, velocities (peculiar), masses, gas
density, internal energy and temperature in physical cgs, open and
comoving, for a run in GASOLINE's units. Expected values are computed
here from G, the kiloparsec, the solar mass and a."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import benzine

pynbody = pytest.importorskip("pynbody")
pytest.importorskip("h5py")
pytestmark = pytest.mark.skipif(
    not benzine.HDF5_ENABLED, reason="benzine built without HDF5"
)

G_CGS, MSUN_G, KPC_CM = 6.67e-8, 1.99e33, 3.085678e21
MSOL, KPC = 1e10, 2.0


def snapshot(seed: int = 2) -> benzine.Snapshot:
    rng = np.random.default_rng(seed)
    ng, nd, ns = 20, 25, 5
    n = ng + nd + ns
    kind = np.array(
        [benzine.GAS] * ng + [benzine.DARK] * nd + [benzine.STAR] * ns, dtype=np.uint8
    )
    gas = kind == benzine.GAS
    return benzine.Snapshot(
        time=0.0,
        pos=rng.random((n, 3)) * 5.0,
        vel=rng.random((n, 3)) - 0.5,
        mass=0.5 + rng.random(n),
        eps=np.full(n, 0.02),
        pot=-rng.random(n),
        id=np.arange(n, dtype=np.uint64),
        kind=kind,
        rho=np.where(gas, 0.5 + rng.random(n), 0.0),
        u=np.where(gas, 1.0 + rng.random(n), 0.0),
        h=np.where(gas, 0.3, 0.0),
        metals=np.where(kind != benzine.DARK, 0.02, 0.0),
        tform=np.where(kind == benzine.STAR, 0.1, 0.0),
    )


@pytest.mark.parametrize(
    "comoving, a, parameters",
    [(False, 1.0, None), (True, 0.5, None), (True, 0.25, {"run.dt": 0.01})],
)
def test_pynbody_reads_physical_values(
    tmp_path: Path, comoving: bool, a: float, parameters: dict | None
) -> None:
    s = snapshot()
    s.time = a if comoving else 3.0
    gas_const, mu = 0.7, 1.2
    path = tmp_path / "snap.hdf5"
    benzine.write_snapshot(
        path, s, comoving=comoving, box_size=5.0,
        omega0=0.3 if comoving else 0.0, omega_lambda=0.7 if comoving else 0.0,
        hubble_param=0.7 if comoving else 0.0,
        mass_unit_msun=MSOL, length_unit_kpc=KPC,
        gas_const=gas_const, mean_molecular_weight=mu, parameters=parameters,
    )
    m_g = MSOL * MSUN_G
    l_cm = KPC * KPC_CM
    t_s = math.sqrt(l_cm**3 / (G_CGS * m_g))
    v_cms = l_cm / t_s
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pynbody's notes on missing fields
        f = pynbody.load(str(path))
        assert type(f).__name__ == "GadgetHDFSnap"
        gas = s.kind == benzine.GAS
        dark = s.kind == benzine.DARK
        star = s.kind == benzine.STAR
        assert (len(f.gas), len(f.dm), len(f.star)) == (gas.sum(), dark.sum(), star.sum())
        assert math.isclose(float(f.properties["a"]), a, rel_tol=1e-14)
        # pynbody's unit arithmetic goes through fractions and float64
        # products: measured worst 3.3e-16 relative (pos, vel, mass, rho,
        # u; open and a = 0.5); 1e-12 leaves room for its a factors.
        tol = dict(rtol=1e-12, atol=0.0)
        for fam, sel in ((f.gas, gas), (f.dm, dark), (f.star, star)):
            np.testing.assert_array_equal(np.asarray(fam["iord"]), s.id[sel])
            np.testing.assert_allclose(
                np.asarray(fam["pos"].in_units("cm")), s.pos[sel] * a * l_cm, **tol
            )
            # The peculiar velocity a dx/dt (benzine's Velocities carry
            # a-exponent 1, which pynbody reads from aexp-scale-exponent).
            np.testing.assert_allclose(
                np.asarray(fam["vel"].in_units("cm s**-1")), s.vel[sel] * a * v_cms, **tol
            )
            np.testing.assert_allclose(
                np.asarray(fam["mass"].in_units("g")), s.mass[sel] * m_g, **tol
            )
        np.testing.assert_allclose(
            np.asarray(f.gas["rho"].in_units("g cm**-3")),
            s.rho[gas] * m_g / (a * l_cm) ** 3, **tol,
        )
        # The specific internal energy is physical (a-exponent 0).
        np.testing.assert_allclose(
            np.asarray(f.gas["u"].in_units("cm**2 s**-2")), s.u[gas] * v_cms**2, **tol
        )
        np.testing.assert_allclose(
            np.asarray(f.gas["temp"].in_units("K")),
            s.u[gas] * (2.0 / 3.0) * mu / gas_const, **tol,
        )
