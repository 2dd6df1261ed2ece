"""benzine.read_tipsy / write_tipsy: round trips and errors."""

from __future__ import annotations

import errno
import struct

import numpy as np
import pytest

import benzine


def f32(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def mixed(n: int = 40, seed: int = 1) -> dict[str, np.ndarray]:
    """Gas, dark and stars interleaved (not in file order)."""
    rng = np.random.default_rng(seed)
    kind = rng.integers(0, 3, n).astype(np.uint8)
    return dict(
        pos=rng.normal(size=(n, 3)),
        vel=rng.normal(size=(n, 3)),
        mass=rng.uniform(0.5, 2.0, n),
        eps=rng.uniform(0.01, 0.02, n),
        pot=-rng.uniform(1, 2, n),
        kind=kind,
        rho=rng.uniform(0, 5, n),
        u=rng.uniform(0.1, 3, n),
        h=rng.uniform(0.05, 0.1, n),
        metals=rng.uniform(0, 0.02, n),
        tform=rng.uniform(0, 1, n),
    )


@pytest.mark.parametrize("endian", ["big", "little"])
def test_round_trip_of_every_kind(tmp_path, endian):
    d = mixed()
    path = tmp_path / "mixed.tipsy"
    benzine.write_tipsy(path, d["pos"], d["mass"], time=0.5, endian=endian,
                        **{k: v for k, v in d.items() if k not in ("pos", "mass")})
    s = benzine.read_tipsy(path)
    assert s.endian == endian and s.time == 0.5 and len(s) == len(d["mass"])
    # The file groups gas, dark, stars, each in input order.
    order = np.concatenate([np.flatnonzero(d["kind"] == k)
                            for k in (benzine.GAS, benzine.DARK, benzine.STAR)])
    assert np.array_equal(s.kind, d["kind"][order])
    assert np.array_equal(s.id, np.arange(len(order), dtype=np.uint64))
    gas = s.kind == benzine.GAS
    star = s.kind == benzine.STAR
    # Everything is stored as float32, rounded to nearest.
    for name in ("pos", "vel", "mass", "pot"):
        assert np.array_equal(getattr(s, name), f32(d[name][order])), name
    # Gas softening comes back from hsmooth, where GASOLINE writes it.
    assert np.array_equal(s.eps, f32(d["eps"][order]))
    assert np.array_equal(s.rho[gas], f32(d["rho"][order][gas]))
    assert np.array_equal(s.h[gas], f32(d["eps"][order][gas]))
    assert np.all(s.rho[~gas] == 0) and np.all(s.tform[~star] == 0)
    # u -> temperature (u / 1.5) in float32 -> u: a float32 rounding.
    np.testing.assert_allclose(s.u[gas], d["u"][order][gas], rtol=1.2e-7)
    keep = gas | star
    assert np.array_equal(s.metals[keep], f32(d["metals"][order][keep]))
    assert np.all(s.metals[~keep] == 0)
    assert np.array_equal(s.tform[star], f32(d["tform"][order][star]))
    # Writing what was read gives the same bytes.
    again = tmp_path / "again.tipsy"
    s.write_tipsy(again)
    assert again.read_bytes() == path.read_bytes()


def test_header_layout_is_standard_tipsy(tmp_path):
    d = mixed(10)
    path = tmp_path / "h.tipsy"
    benzine.write_tipsy(path, d["pos"], d["mass"], kind=d["kind"], time=0.25)
    b = path.read_bytes()
    t, nb, ndim, nsph, ndark, nstar, pad = struct.unpack(">diiiiii", b[:32])
    counts = np.bincount(d["kind"], minlength=3)
    assert (t, nb, ndim, pad) == (0.25, 10, 3, 0)
    assert (nsph, ndark, nstar) == (counts[benzine.GAS], counts[benzine.DARK],
                                    counts[benzine.STAR])
    assert len(b) == 32 + 48 * nsph + 36 * ndark + 44 * nstar


def test_reference_file_rewrites_byte_for_byte(tmp_path, lambs_path):
    s = benzine.read_tipsy(lambs_path)
    assert len(s) == 30000 and s.endian == "big" and set(s.kind) == {benzine.DARK}
    assert s.rho is None and s.metals is None and s.tform is None
    out = tmp_path / "lambs"
    s.write_tipsy(out)
    assert out.read_bytes() == lambs_path.read_bytes()


def test_snapshot_mapping_access():
    s = benzine.plummer(10, seed=1)
    assert s["pos"] is s.pos
    assert "rho" not in s.keys() and "mass" in s.keys()
    with pytest.raises(KeyError):
        s["rho"]


def test_missing_file_is_a_file_error(tmp_path):
    path = tmp_path / "nope.tipsy"
    with pytest.raises(benzine.FileError) as info:
        benzine.read_tipsy(path)
    assert isinstance(info.value, OSError) and not isinstance(info.value, benzine.FormatError)
    assert info.value.errno == errno.ENOENT
    assert info.value.filename == str(path)
    assert str(path) in str(info.value)


def test_truncated_and_bad_files_are_format_errors(tmp_path):
    p = benzine.plummer(20, seed=2)
    good = tmp_path / "good.tipsy"
    p.write_tipsy(good)
    raw = good.read_bytes()

    cut = tmp_path / "cut.tipsy"
    cut.write_bytes(raw[:-5])
    with pytest.raises(benzine.FormatError, match="truncated.*particle 19 \\(dark 19\\)") as info:
        benzine.read_tipsy(cut)
    assert info.value.filename == str(cut) and isinstance(info.value, OSError)

    long = tmp_path / "long.tipsy"
    long.write_bytes(raw + b"\0" * 4)
    with pytest.raises(benzine.FormatError, match="4 unexplained bytes"):
        benzine.read_tipsy(long)

    # A NaN in particle 7's y position: byte 32 + 36 * 7 + 8.
    nan = bytearray(raw)
    off = 32 + 36 * 7 + 8
    nan[off:off + 4] = struct.pack(">f", float("nan"))
    bad = tmp_path / "nan.tipsy"
    bad.write_bytes(bytes(nan))
    with pytest.raises(benzine.FormatError,
                       match=f"particle 7 \\(dark 7\\), position y at byte offset {off}"):
        benzine.read_tipsy(bad)

    text = tmp_path / "text.tipsy"
    text.write_text("not a snapshot at all, just some text\n")
    with pytest.raises(benzine.FormatError, match="not a Tipsy file"):
        benzine.read_tipsy(text)


def test_write_errors(tmp_path):
    d = mixed(5)
    path = tmp_path / "w.tipsy"
    pos = d["pos"].copy()
    pos[2, 0] = np.nan
    with pytest.raises(benzine.InputError, match="particle 2 .*position x is not finite"):
        benzine.write_tipsy(path, pos, d["mass"])
    with pytest.raises(benzine.InputError, match="mass must be positive"):
        benzine.write_tipsy(path, d["pos"], -d["mass"])
    big = d["pos"].copy()
    big[1, 2] = 1e39
    with pytest.raises(benzine.InputError, match="particle 1"):
        benzine.write_tipsy(path, big, d["mass"])
    with pytest.raises(benzine.InputError, match="particle 3: kind = 7"):
        benzine.write_tipsy(path, d["pos"], d["mass"], kind=[0, 1, 2, 7, 0])
    with pytest.raises(benzine.InputError, match=r"vel has 4 rows"):
        benzine.write_tipsy(path, d["pos"], d["mass"], vel=d["vel"][:4])
    with pytest.raises(benzine.ParameterError, match="endian"):
        benzine.write_tipsy(path, d["pos"], d["mass"], endian="middle")
    assert not path.exists()
    with pytest.raises(benzine.FileError) as info:
        benzine.write_tipsy(tmp_path / "no/such/dir/w.tipsy", d["pos"], d["mass"])
    assert info.value.errno == errno.ENOENT


def test_gas_softening_option(tmp_path):
    d = mixed(30)
    path = tmp_path / "g.tipsy"
    benzine.write_tipsy(path, d["pos"], d["mass"], kind=d["kind"], eps=d["eps"])
    s = benzine.read_tipsy(path, gas_softening=0.125)
    gas = s.kind == benzine.GAS
    assert gas.any() and np.all(s.eps[gas] == 0.125)
    order = np.concatenate([np.flatnonzero(d["kind"] == k)
                            for k in (benzine.GAS, benzine.DARK, benzine.STAR)])
    assert np.array_equal(s.eps[~gas], f32(d["eps"][order][~gas]))
    with pytest.raises(benzine.ParameterError, match="gas_softening"):
        benzine.read_tipsy(path, gas_softening=-1.0)
    with pytest.raises(benzine.ParameterError, match="gamma"):
        benzine.read_tipsy(path, gamma=1.0)
