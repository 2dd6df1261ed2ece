"""benzine.plummer: the seeded test distribution."""

from __future__ import annotations

import numpy as np
import pytest

import benzine


def test_plummer_is_seeded_centred_and_scaled():
    a = benzine.plummer(5000, mass=3.0, a=2.0, eps=0.05, seed=9)
    b = benzine.plummer(5000, mass=3.0, a=2.0, eps=0.05, seed=9)
    c = benzine.plummer(5000, mass=3.0, a=2.0, eps=0.05, seed=10)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.vel, b.vel)
    assert not np.array_equal(a.pos, c.pos)
    assert a.pos.shape == (5000, 3) and a.pos.dtype == np.float64
    assert np.allclose(a.mass, 3.0 / 5000, rtol=1e-15)
    assert np.all(a.eps == 0.05) and np.all(a.kind == benzine.DARK)
    assert np.array_equal(a.id, np.arange(5000, dtype=np.uint64))
    # Centre of mass and its velocity at the origin (round-off only).
    assert np.abs(a.mass @ a.pos).max() < 1e-12
    assert np.abs(a.mass @ a.vel).max() < 1e-12
    # Half-mass radius of a Plummer sphere: a / sqrt(2^(2/3) - 1) = 1.305 a
    # (the 10 a truncation moves it by 1 percent); sampling noise on the
    # median of 5000 radii is about 2 percent.
    r = np.linalg.norm(a.pos, axis=1)
    assert abs(np.median(r) / (2.0 * 1.305) - 1) < 0.06
    assert r.max() <= 20.0 * (1 + 1e-12)


def test_plummer_bad_parameters():
    for kwargs, msg in [
        (dict(n=-1), "n = -1"),
        (dict(n=10, mass=0.0), "option mass = 0.0"),
        (dict(n=10, a=-1.0), "option a = -1.0"),
        (dict(n=10, eps=-0.1), "eps = -0.1"),
        (dict(n=10, seed=-1), "option seed = -1"),
        (dict(n=2.5), "option n = 2.5 must be an integer"),
    ]:
        with pytest.raises(benzine.ParameterError, match=msg):
            benzine.plummer(**kwargs)
