"""benzine.neighbours against a brute-force numpy answer."""

from __future__ import annotations

import numpy as np
import pytest

import benzine


def _w(r: np.ndarray, h: float) -> np.ndarray:
    """The M4 kernel of support 2h, normalised in 3-d."""
    q = r / h
    w = np.where(
        q < 1.0,
        1.0 - 1.5 * q**2 + 0.75 * q**3,
        np.where(q < 2.0, 0.25 * (2.0 - q) ** 3, 0.0),
    )
    return w / (np.pi * h**3)


def _brute(pos: np.ndarray, mass: np.ndarray, k: int, box: float | None):
    d = pos[:, None, :] - pos[None, :, :]
    if box is not None:
        d -= box * np.round(d / box)
    r2 = (d**2).sum(axis=2)
    h = np.empty(len(pos))
    rho = np.empty(len(pos))
    for i in range(len(pos)):
        # Ties broken by index, as benzine does (a stable sort).
        idx = np.argsort(r2[i], kind="stable")[:k]
        h[i] = 0.5 * np.sqrt(r2[i, idx[-1]])
        rho[i] = (mass[idx] * _w(np.sqrt(r2[i, idx]), h[i])).sum()
    return h, rho


@pytest.mark.parametrize("box", [None, 1.0])
def test_against_brute_force(box):
    rng = np.random.default_rng(5)
    pos = rng.random((600, 3))
    mass = 0.5 + rng.random(600)
    h, rho = benzine.neighbours(pos, mass, n_smooth=16, box=box)
    want_h, want_rho = _brute(pos, mass, 16, box)
    # h is one square root of the same r^2: exact; rho sums the same terms
    # in another order: round-off.
    np.testing.assert_array_equal(h, want_h)
    np.testing.assert_allclose(rho, want_rho, rtol=1e-13)


def test_threads_do_not_change_a_bit():
    p = benzine.plummer(5000, seed=3)
    a = benzine.neighbours(p.pos, p.mass, threads=1)
    b = benzine.neighbours(p.pos, p.mass, threads=2)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_bad_input_names_the_problem():
    pos = np.zeros((10, 3))
    pos[:, 0] = np.arange(10)
    mass = np.ones(10)
    with pytest.raises(benzine.ParameterError, match="n_smooth"):
        benzine.neighbours(pos, mass, n_smooth=1)
    with pytest.raises(benzine.ParameterError, match="n_smooth"):
        benzine.neighbours(pos, mass, n_smooth=11)
    with pytest.raises(benzine.ParameterError, match="box"):
        benzine.neighbours(pos, mass, n_smooth=4, box=-1.0)
    bad = mass.copy()
    bad[3] = 0.0
    with pytest.raises(benzine.InputError, match="3"):
        benzine.neighbours(pos, bad, n_smooth=4)
    nan = pos.copy()
    nan[7, 1] = np.nan
    with pytest.raises(benzine.InputError, match="7"):
        benzine.neighbours(nan, mass, n_smooth=4)
