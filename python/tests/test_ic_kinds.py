"""benzine.hernquist, glass, evrard, sod, sedov: the sets of `benzine ic
KIND` (crates/ic), their invariants against analytic values, their
errors."""

from __future__ import annotations

import numpy as np
import pytest

import benzine


def test_hernquist_profile_and_virial_ratio():
    p = benzine.hernquist(4000, mass=2.0, a=0.5, seed=3)
    q = benzine.hernquist(4000, mass=2.0, a=0.5, seed=3)
    assert np.array_equal(p.pos, q.pos) and np.array_equal(p.vel, q.vel)
    assert np.all(p.kind == benzine.DARK)
    assert abs(p.mass.sum() - 2.0 * 0.99) < 1e-12
    # KS distance from the truncated M(r) = (r/(r+a))^2 / 0.99; 1.63/sqrt(N)
    # is the 1 percent critical value.
    r = np.sort(np.linalg.norm(p.pos, axis=1)) / 0.5
    cdf = (r / (1 + r)) ** 2 / 0.99
    n = len(r)
    ks = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert ks < 1.63 / np.sqrt(n)
    # 2T/|W| = 1 (truncated model: 1.00006); W by benzine's direct sum with
    # no softening; bound 3 sampling errors of N = 4000 (0.019 each,
    # measured at 10^4 in crates/ic scaled by sqrt(10/4)).
    _, pot = benzine.direct_gravity(p.pos, p.mass, eps=0.0)
    w = 0.5 * p.mass @ pot
    t = 0.5 * p.mass @ np.sum(p.vel**2, axis=1)
    assert abs(2 * t / -w - 1.0) < 3 * 0.019


def test_glass_relaxes_in_the_periodic_box():
    g, scatter = benzine.glass(512, seed=1)
    assert g.pos.shape == (512, 3) and np.all(g.kind == benzine.GAS)
    assert np.all((g.pos >= -0.5) & (g.pos < 0.5))
    assert abs(g.mass.sum() - 1.0) < 1e-12
    # Random start ~0.27, relaxed ~0.006 (crates/ic measures 0.00604 at
    # 4096); 0.01 bounds a 512 glass's.
    assert scatter[0] > 0.15 and scatter[-1] < 0.01
    t, _ = benzine.glass(512, seed=1, tiles=2)
    assert len(t.pos) == 8 * 512
    # The first copy is the glass shrunk into the corner cell.
    assert np.allclose(t.pos[:512], (g.pos + 0.5) / 2 - 0.5, atol=1e-15)


def test_evrard_sod_sedov():
    e = benzine.evrard(512, tiles=2)
    assert abs(e.mass.sum() - 1.0) < 1e-12 and np.all(e.u == 0.05)
    r = np.sort(np.linalg.norm(e.pos, axis=1))
    m_in = np.arange(1, len(r) + 1) / len(r)
    # M(<r) = r^2 within the KS bound of as many random points.
    assert np.max(np.abs(m_in - r**2)) < 1.63 / np.sqrt(len(r))
    s = benzine.sod(256)
    assert len(s.pos) == 60 * (256 + 64)
    left = s.pos[:, 0] < 0
    assert left.sum() == 60 * 256 and np.all(s.mass == s.mass[0])
    p = 0.4 * np.where(left, 1.0, 0.25) * s.u
    assert np.allclose(p, np.where(left, 1.0, 0.1795), rtol=1e-12)
    x = benzine.sedov(512, tiles=2, energy=2.0)
    assert abs(x.mass @ x.u - 2.0 - 1.5e-5) < 1e-10


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: benzine.hernquist(0), "n"),
        (lambda: benzine.hernquist(100, mass=-1.0), "mass"),
        (lambda: benzine.glass(10), "n"),
        (lambda: benzine.sedov(512, energy=-1.0), "energy"),
        (lambda: benzine.evrard(512, u=-1.0), "u"),
        (lambda: benzine.sod(100), "n"),
    ],
)
def test_bad_arguments_name_themselves(call, name):
    with pytest.raises(benzine.ParameterError, match=rf"\b{name} = "):
        call()
