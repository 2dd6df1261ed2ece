"""benzine.read_snapshot / write_snapshot for HDF5 (issue 12): bit-exact
round trips, format detection by signature, the error of a build without
HDF5, and every dataset's unit attributes read back by h5py against
factors computed here from G, the kiloparsec and the solar mass."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import benzine
from benzine import _snapshot

needs_hdf5 = pytest.mark.skipif(
    not benzine.HDF5_ENABLED,
    reason='benzine built without HDF5 (MATURIN_PEP517_ARGS="--features hdf5")',
)

# GASOLINE's rounded cgs constants (master.c), which dMsolUnit and dKpcUnit
# are defined with; checked against CODATA 2018 / IAU 2015 below.
G_CGS = 6.67e-8
MSUN_G = 1.99e33
KPC_CM = 3.085678e21


def mixed_snapshot(seed: int = 3) -> benzine.Snapshot:
    """Gas, dark matter and stars with every field set, ids shuffled (not
    0..N), values with full float64 mantissas."""
    rng = np.random.default_rng(seed)
    ng, nd, ns = 6, 9, 4
    n = ng + nd + ns
    kind = np.array(
        [benzine.GAS] * ng + [benzine.DARK] * nd + [benzine.STAR] * ns, dtype=np.uint8
    )

    def gas_only(x: np.ndarray) -> np.ndarray:
        x[ng:] = 0.0
        return x

    metals = np.zeros(n)
    metals[:ng] = 0.02 * rng.random(ng)
    metals[ng + nd :] = 0.03 * rng.random(ns)
    tform = np.zeros(n)
    tform[ng + nd :] = rng.random(ns)
    return benzine.Snapshot(
        time=0.5,
        pos=rng.random((n, 3)) - 0.5,
        vel=rng.random((n, 3)) - 0.5,
        mass=0.1 + rng.random(n),
        eps=0.01 + 0.01 * rng.random(n),
        pot=-rng.random(n),
        id=rng.permutation(np.arange(1000, 1000 + n, dtype=np.uint64)),
        kind=kind,
        rho=gas_only(rng.random(n)),
        u=gas_only(1.0 + rng.random(n)),
        h=gas_only(0.02 + 0.01 * rng.random(n)),
        metals=metals,
        tform=tform,
    )


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@needs_hdf5
@pytest.mark.parametrize("compression", [0, 4])
def test_hdf5_round_trip_is_bit_exact(tmp_path: Path, compression: int) -> None:
    s = mixed_snapshot()
    path = tmp_path / "snap.hdf5"
    benzine.write_snapshot(
        path,
        s,
        comoving=True,
        box_size=2.0,
        omega0=0.3,
        omega_lambda=0.7,
        hubble_param=0.7,
        mass_unit_msun=1e10,
        length_unit_kpc=1.0,
        compression=compression,
        parameters={"run.dt": 0.01},
    )
    r = benzine.read_snapshot(path)
    assert r.endian is None and r.header is not None
    assert r.time == s.time
    for name in ("pos", "vel", "mass", "eps", "pot", "id", "kind", "rho", "u", "h",
                 "metals", "tform"):
        assert same_bits(np.asarray(r[name]), np.asarray(s[name])), name
    h = r.header
    assert (h["comoving"], h["box_size"], h["omega0"], h["omega_lambda"]) == (
        True, 2.0, 0.3, 0.7
    )
    assert h["hubble_param"] == 0.7
    assert h["units"] == benzine._benzine.gasoline_units(1e10, 1.0)
    assert h["parameters"] == [("run.dt", "0.01")]
    # Written again from what was read (header and units from r.header):
    # the same file contents, value for value.
    again = tmp_path / "again.hdf5"
    benzine.write_snapshot(again, r, compression=compression)
    r2 = benzine.read_snapshot(again)
    for name in r.keys():
        if name != "header":
            assert same_bits(np.asarray(r2[name]), np.asarray(r[name])), name
    assert r2.header == r.header


@needs_hdf5
def test_tipsy_to_hdf5_to_tipsy_is_the_same_file(tmp_path: Path) -> None:
    s = mixed_snapshot(5)
    tipsy = tmp_path / "a.std"
    opts = dict(gas_const=2.5, mean_molecular_weight=1.2)
    benzine.write_snapshot(tipsy, s, **opts)  # by name: Tipsy
    t = benzine.read_snapshot(tipsy, gas_const=2.5, mean_molecular_weight=1.2)
    assert t.endian == "big"
    hdf = tmp_path / "a.hdf5"
    benzine.write_snapshot(hdf, t, format="hdf5", **opts)
    back = tmp_path / "b.std"
    benzine.write_snapshot(back, benzine.read_snapshot(hdf), format="tipsy", **opts)
    assert tipsy.read_bytes() == back.read_bytes()


@needs_hdf5
def test_format_is_told_by_the_signature_not_the_name(tmp_path: Path) -> None:
    s = mixed_snapshot()
    # HDF5 under a Tipsy-like name, Tipsy under an HDF5 name.
    h = tmp_path / "snap.std"
    benzine.write_snapshot(h, s, format="hdf5")
    t = tmp_path / "snap.hdf5"
    benzine.write_snapshot(t, s, format="tipsy")
    rh = benzine.read_snapshot(h)
    rt = benzine.read_snapshot(t)
    assert rh.header is not None and rh.endian is None
    assert rt.header is None and rt.endian == "big"
    assert same_bits(rh.pos, s.pos)
    # Tipsy is float32: the values come back rounded, not bit for bit.
    np.testing.assert_array_equal(rt.pos, s.pos.astype(np.float32).astype(np.float64))
    # An HDF5 file behind a 512-byte user block (the signature at byte
    # 512, where the library looks next): detected and read as HDF5.
    ub = tmp_path / "userblock.dat"
    ub.write_bytes(b"\0" * 512 + h.read_bytes())
    ru = benzine.read_snapshot(ub)
    assert ru.header is not None and same_bits(ru.vel, s.vel)


@needs_hdf5
def test_bad_hdf5_files_name_file_and_object(tmp_path: Path) -> None:
    h5py = pytest.importorskip("h5py")
    s = mixed_snapshot()
    path = tmp_path / "snap.hdf5"
    benzine.write_snapshot(path, s, compression=0)
    with h5py.File(path, "r+") as f:
        del f["PartType1/Masses"]
    with pytest.raises(benzine.FormatError, match=r"snap\.hdf5.*PartType1/Masses"):
        benzine.read_snapshot(path)
    cut = tmp_path / "cut.hdf5"
    benzine.write_snapshot(cut, s, compression=0)
    data = cut.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(benzine.FormatError, match=r"cut\.hdf5") as e:
        benzine.read_snapshot(cut)
    assert e.value.filename == str(cut)
    with pytest.raises(benzine.ParameterError, match="compression"):
        benzine.write_snapshot(tmp_path / "x.hdf5", s, compression=10)
    with pytest.raises(benzine.ParameterError, match="Tipsy's"):
        benzine.read_snapshot(path, gas_const=2.0)
    bad = mixed_snapshot()
    bad.mass[3] = -1.0
    with pytest.raises(benzine.InputError, match="3"):
        benzine.write_snapshot(tmp_path / "neg.hdf5", bad)
    assert not (tmp_path / "neg.hdf5").exists()


def test_without_hdf5_the_error_says_how_to_build(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The Python side of a build without the feature (the flag the
    # compiled module exports, forced off here so the test runs in every
    # build): the message names the file and the build command.
    monkeypatch.setattr(_snapshot, "HDF5_ENABLED", False)
    with pytest.raises(benzine.BenzineError) as e:
        benzine.write_snapshot(tmp_path / "x.hdf5", mixed_snapshot())
    msg = str(e.value)
    assert "x.hdf5" in msg
    assert 'MATURIN_PEP517_ARGS="--features hdf5" pip install ./python' in msg
    assert not (tmp_path / "x.hdf5").exists()


@pytest.mark.skipif(benzine.HDF5_ENABLED, reason="this build has HDF5")
def test_a_build_without_hdf5_refuses_hdf5(tmp_path: Path) -> None:
    with pytest.raises(benzine.BenzineError, match="--features hdf5"):
        benzine.write_snapshot(tmp_path / "x.hdf5", mixed_snapshot())


def test_gasoline_constants_are_the_physical_ones() -> None:
    # GASOLINE's rounded constants against CODATA 2018 G, the IAU 2015
    # solar mass parameter over G, and the IAU 2012 au-defined parsec: the
    # rounding is 1e-3 at most (G: 6.67 vs 6.6743, 6e-4).
    assert math.isclose(G_CGS, 6.67430e-8, rel_tol=1e-3)
    assert math.isclose(MSUN_G, 1.98841e33, rel_tol=1e-3)
    assert math.isclose(KPC_CM, 3.0856775814913673e21, rel_tol=1e-6)


# Every dataset benzine writes: exponents of (mass, length, time,
# temperature, a) of its unit. The test fails on a dataset missing here.
DIMS = {
    "Coordinates": (0, 1, 0, 0, 1),
    "Velocities": (0, 1, -1, 0, 1),
    "Masses": (1, 0, 0, 0, 0),
    "ParticleIDs": (0, 0, 0, 0, 0),
    "Potential": (0, 2, -2, 0, -1),
    "Acceleration": (0, 1, -2, 0, -2),
    "Softenings": (0, 1, 0, 0, 1),
    "InternalEnergy": (0, 2, -2, 0, 0),
    "Density": (1, -3, 0, 0, -3),
    "SmoothingLength": (0, 1, 0, 0, 1),
    "Metallicity": (0, 0, 0, 0, 0),
    "Temperature": (0, 0, 0, 1, 0),
    "Pressure": (1, -1, -2, 0, -3),
    "StellarFormationTime": (0, 0, 1, 0, 0),
}


@needs_hdf5
@pytest.mark.parametrize("comoving", [False, True])
def test_h5py_reads_every_unit_attribute(tmp_path: Path, comoving: bool) -> None:
    h5py = pytest.importorskip("h5py")
    msol, kpc = 2.325e5, 3.0  # not 1: each unit's power is seen
    # By hand: M, L, and T from G = 1, T = sqrt(L^3 / (G M)).
    m_g = msol * MSUN_G
    l_cm = kpc * KPC_CM
    t_s = math.sqrt(l_cm**3 / (G_CGS * m_g))
    a = 0.25 if comoving else 1.0
    s = mixed_snapshot()
    s.time = a if comoving else 3.5
    path = tmp_path / "units.hdf5"
    benzine.write_snapshot(
        path, s, comoving=comoving, omega_lambda=0.7 if comoving else 0.0,
        mass_unit_msun=msol, length_unit_kpc=kpc,
    )
    seen = set()
    with h5py.File(path, "r") as f:
        u = f["Units"].attrs
        for swift, gadget, want in (
            ("Unit mass in cgs (U_M)", "UnitMass_in_g", m_g),
            ("Unit length in cgs (U_L)", "UnitLength_in_cm", l_cm),
            ("Unit time in cgs (U_t)", "UnitTime_in_s", t_s),
        ):
            # One multiplication or square root of rounding apart.
            assert math.isclose(float(u[swift]), want, rel_tol=1e-15), swift
            assert float(u[gadget]) == float(u[swift]), gadget
        assert math.isclose(float(u["UnitVelocity_in_cm_per_s"]), l_cm / t_s, rel_tol=1e-15)
        assert f["Header"].attrs["Code"] == b"benzine"
        for group in ("PartType0", "PartType1", "PartType4"):
            for name, ds in f[group].items():
                m, l, t, temp, ae = DIMS[name]  # KeyError: a dataset untested
                at = ds.attrs
                got = tuple(
                    float(at[k])
                    for k in ("U_M exponent", "U_L exponent", "U_t exponent",
                              "U_T exponent", "a-scale exponent")
                )
                a_exp = ae if comoving else 0
                assert got == (m, l, t, temp, a_exp), f"{group}/{name}"
                assert float(at["h-scale exponent"]) == 0.0
                factor = m_g**m * l_cm**l * t_s**t
                # Products of up to four rounded powers, formed here as the
                # writer forms them: measured equal (0); 1e-14 allows for
                # another order of the products (a few ulps).
                f0 = float(at["Conversion factor to CGS (not including cosmological corrections)"])
                f1 = float(at["Conversion factor to physical CGS (including cosmological corrections)"])
                assert math.isclose(f0, factor, rel_tol=1e-14), f"{group}/{name}"
                assert math.isclose(f1, factor * a**a_exp, rel_tol=1e-14), f"{group}/{name}"
                # EAGLE's names of the same (pynbody reads these).
                assert float(at["CGSConversionFactor"]) == f0
                assert float(at["aexp-scale-exponent"]) == a_exp
                assert float(at["h-scale-exponent"]) == 0.0
                assert isinstance(at["Description"], str) and at["Description"]
                seen.add(name)
    assert seen == set(DIMS)


@needs_hdf5
def test_a_run_from_an_hdf5_snapshot_equals_the_run_from_memory(tmp_path: Path) -> None:
    p = benzine.plummer(200, seed=1, eps=0.01)
    path = tmp_path / "p.hdf5"
    benzine.write_snapshot(path, p)
    s = benzine.read_snapshot(path)
    params = {"run": {"n_steps": 2, "dt": 0.05}}
    a = benzine.Simulation(p, params)
    b = benzine.Simulation(s, params)
    a.run(progress=False)
    b.run(progress=False)
    pa, pb = a.particles, b.particles
    for name in ("pos", "vel", "id"):
        assert same_bits(np.asarray(pa[name]), np.asarray(pb[name])), name
