"""benzine.sph_density against a brute-force numpy implementation of
GASOLINE's symmetric rule and against GASOLINE's own ``bench.den``."""

from __future__ import annotations

import doctest
from collections.abc import Callable

import numpy as np
import pytest

import benzine
import benzine._sph
from conftest import LAMBS, REFERENCE

BENCH_DEN = REFERENCE / "gasoline-tests/density/bench.den"

#: ``bench.den`` holds the symmetric GASOLINE density divided by this
#: constant, a unit choice of the reference ``smooth`` program (measured:
#: ../shared/reference/README.md).
BENCH_DEN_FACTOR = 99.5328

Kernel = Callable[[np.ndarray, np.ndarray], np.ndarray]


# ---------------------------------------------------------------------------
# The kernels, written here from their formulas (support 2h, 3-d norm)
# ---------------------------------------------------------------------------


def w_m4(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """M4 cubic spline: 1/(pi h^3) {1 - 1.5 q^2 + 0.75 q^3 (q < 1);
    0.25 (2 - q)^3 (q < 2)}, q = r/h."""
    q = r / h
    s = np.where(
        q < 1.0,
        1.0 - 1.5 * q**2 + 0.75 * q**3,
        np.where(q < 2.0, 0.25 * (2.0 - q) ** 3, 0.0),
    )
    return s / (np.pi * h**3)


def w_c2(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Wendland C2 (Dehnen & Aly 2012, table 1), support H = 2h, u = r/H:
    21/(2 pi H^3) (1 - u)^4 (1 + 4u)."""
    big_h = 2.0 * h
    u = r / big_h
    s = np.where(u < 1.0, (1.0 - u) ** 4 * (1.0 + 4.0 * u), 0.0)
    return 21.0 / (2.0 * np.pi * big_h**3) * s


def w_c4(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Wendland C4 (Dehnen & Aly 2012, table 1), support H = 2h, u = r/H:
    495/(32 pi H^3) (1 - u)^6 (1 + 6u + 35/3 u^2)."""
    big_h = 2.0 * h
    u = r / big_h
    s = np.where(u < 1.0, (1.0 - u) ** 6 * (1.0 + 6.0 * u + 35.0 / 3.0 * u**2), 0.0)
    return 495.0 / (32.0 * np.pi * big_h**3) * s


KERNELS: dict[str, Kernel] = {"m4": w_m4, "wendland_c2": w_c2, "wendland_c4": w_c4}


@pytest.mark.parametrize("name", list(KERNELS))
def test_test_kernels_are_normalised_with_support_2h(name):
    # The oracle's own kernels: 4 pi int_0^2h r^2 W dr = 1 (Simpson's rule
    # on 2001 points: error ~1e-13 for these piecewise polynomials, whose
    # M4 joint at r = h falls on a node), and zero from 2h on.
    w = KERNELS[name]
    h = 0.37
    r = np.linspace(0.0, 2.0 * h, 2001)
    f = 4.0 * np.pi * r**2 * w(r, np.full_like(r, h))
    dr = r[1] - r[0]
    simpson = dr / 3.0 * (f[0] + f[-1] + 4.0 * f[1:-1:2].sum() + 2.0 * f[2:-1:2].sum())
    assert abs(simpson - 1.0) < 1e-10, simpson
    assert np.all(w(np.array([2 * h, 2.5 * h]), np.array([h, h])) == 0.0)


def brute_force(
    pos: np.ndarray,
    mass: np.ndarray,
    n_smooth: int,
    box: tuple[float, float, float] | None,
    w: Kernel,
) -> tuple[np.ndarray, np.ndarray]:
    """GASOLINE's symmetric density, O(N^2): h_i half the distance to the
    n_smooth-th nearest (itself counted), rho_i = 1/2 sum_j m_j [W(r_ij,
    h_i) + W(r_ij, h_j)] over r_ij < 2 max(h_i, h_j)."""
    d = pos[:, None, :] - pos[None, :, :]
    if box is not None:
        side = np.asarray(box)
        d -= side * np.round(d / side)
    r = np.sqrt((d**2).sum(axis=2))
    h = 0.5 * np.sort(r, axis=1)[:, n_smooth - 1]
    hi, hj = h[:, None], h[None, :]
    pair = r < 2.0 * np.maximum(hi, hj)
    terms = np.where(pair, 0.5 * mass[None, :] * (w(r, hi) + w(r, hj)), 0.0)
    return terms.sum(axis=1), h


def gather(pos, mass, h, box, w):
    """The one-sided density sum_j m_j W(r_ij, h_i): what the symmetric
    rule is not."""
    d = pos[:, None, :] - pos[None, :, :]
    if box is not None:
        d -= np.asarray(box) * np.round(d / np.asarray(box))
    r = np.sqrt((d**2).sum(axis=2))
    return (mass[None, :] * w(r, h[:, None])).sum(axis=1)


CASES = [
    # (box, N, n_smooth): 2h must stay below half the shortest side, so the
    # periodic cases have enough particles for their neighbour spheres
    # (2h about 0.27 in the cube, 0.3 in the 3 x 1 x 1 box).
    (None, 400, 32),
    ((1.0, 1.0, 1.0), 400, 32),
    ((3.0, 1.0, 1.0), 900, 32),
]


@pytest.mark.parametrize("name", list(KERNELS))
@pytest.mark.parametrize("box, n, n_smooth", CASES)
def test_against_brute_force(name, box, n, n_smooth):
    rng = np.random.default_rng(11)
    side = np.ones(3) if box is None else np.asarray(box)
    pos = rng.random((n, 3)) * side
    mass = 0.5 + rng.random(n)
    arg = None if box is None else (box[0] if len(set(box)) == 1 else box)
    rho, h = benzine.sph_density(pos, mass, n_smooth=n_smooth, box=arg, kernel=name)
    want_rho, want_h = brute_force(pos, mass, n_smooth, box, KERNELS[name])
    assert rho.dtype == np.float64 and rho.shape == h.shape == (n,)
    # h: one square root of the same squared distance, up to the round-off
    # of the tree's periodic wrapping (a few ulps); rho: the same terms
    # summed in another order, each kernel written in another way (1e-15
    # per term, ~200 terms).
    np.testing.assert_allclose(h, want_h, rtol=1e-14, atol=0)
    np.testing.assert_allclose(rho, want_rho, rtol=1e-12, atol=0)
    # The test can fail: the one-sided gather density with the same h
    # differs from the symmetric one by percents.
    one_sided = gather(pos, mass, want_h, box, KERNELS[name])
    assert np.abs(one_sided / want_rho - 1).max() > 1e-2


#: Dehnen & Aly's (2012, table 1) self-term fractions at ``n`` neighbours,
#: written here from the paper: (coefficient, exponent) of ``c (n/100)^e``.
SELF_CORRECTION = {"m4": (0.0, 0.0), "wendland_c2": (0.0294, -0.977), "wendland_c4": (0.01342, -1.579)}


@pytest.mark.parametrize("name", list(KERNELS))
@pytest.mark.parametrize("box, n, n_smooth", CASES)
def test_gather_form_against_brute_force(name, box, n, n_smooth):
    """density_form="gather": ChaNGa's one-sided sum over each particle's
    own sphere, its self term lowered by Dehnen & Aly's fraction."""
    rng = np.random.default_rng(12)
    side = np.ones(3) if box is None else np.asarray(box)
    pos = rng.random((n, 3)) * side
    mass = 0.5 + rng.random(n)
    arg = None if box is None else (box[0] if len(set(box)) == 1 else box)
    rho, h = benzine.sph_density(
        pos, mass, n_smooth=n_smooth, box=arg, kernel=name, density_form="gather"
    )
    want_rho_sym, want_h = brute_force(pos, mass, n_smooth, box, KERNELS[name])
    w = KERNELS[name]
    c, e = SELF_CORRECTION[name]
    self_term = mass * w(np.zeros(n), want_h)
    want = gather(pos, mass, want_h, box, w) - c * (n_smooth / 100.0) ** e * self_term
    np.testing.assert_allclose(h, want_h, rtol=1e-14, atol=0)
    # The same terms as the symmetric case's bound (1e-15 per term, ~n_smooth
    # terms, another order of summation).
    np.testing.assert_allclose(rho, want, rtol=1e-12, atol=0)
    # and it is not the symmetric density
    assert np.abs(rho / want_rho_sym - 1).max() > 1e-2


def test_box_forms_are_one_box():
    rng = np.random.default_rng(16)
    pos = rng.random((500, 3))
    mass = np.ones(500)
    want = benzine.sph_density(pos, mass, n_smooth=16, box=1.0)
    for box in (1, np.float32(1.0), np.array(1.0), [1.0, 1.0, 1.0], np.ones(3), (1, 1, 1)):
        got = benzine.sph_density(pos, mass, n_smooth=16, box=box)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])


def test_positions_in_any_periodic_image():
    rng = np.random.default_rng(12)
    box = (3.0, 1.0, 1.5)
    pos = rng.random((800, 3)) * box
    mass = np.full(800, 1 / 800)
    rho, h = benzine.sph_density(pos, mass, n_smooth=24, box=box)
    shifted = pos + rng.integers(-2, 3, size=(800, 3)) * np.asarray(box)
    rho2, h2 = benzine.sph_density(shifted, mass, n_smooth=24, box=list(box))
    # Wrapping into the box rounds positions (3 * 2^-52 relative at most
    # for shifts of 2 boxes), so distances and sums differ in the last bits.
    np.testing.assert_allclose(h2, h, rtol=1e-12)
    np.testing.assert_allclose(rho2, rho, rtol=1e-12)
    want_rho, _ = brute_force(pos, mass, 24, box, w_m4)
    np.testing.assert_allclose(rho, want_rho, rtol=1e-12)


def test_gasoline_bench_den():
    if not (BENCH_DEN.is_file() and LAMBS.is_file()):
        pytest.skip(f"GASOLINE's density test not found under {REFERENCE}")
    s = benzine.read_tipsy(LAMBS)
    lines = BENCH_DEN.read_text().split()
    assert int(lines[0]) == len(s) == 30000
    want = np.array(lines[1:], dtype=np.float64)
    # density.param: nSmooth 32, periodic with period 1.
    rho, h = benzine.sph_density(s.pos, s.mass, n_smooth=32, box=1.0, kernel="m4")
    err = np.abs(rho / BENCH_DEN_FACTOR / want - 1)
    # The bound: every density within 1e-5 relative (measured:
    # max 6.6e-7, mean 1.0e-7; bench.den holds 7 digits and the factor 6).
    # The one-sided gather density misses by about 5 percent.
    assert err.max() < 1e-5, err.max()
    assert np.all(h > 0)


def test_threads_do_not_change_a_bit():
    rng = np.random.default_rng(13)
    pos = rng.random((20000, 3))
    mass = 0.5 + rng.random(20000)
    for box in (None, 1.0, (1.0, 1.0, 1.0)):
        a = benzine.sph_density(pos, mass, n_smooth=40, box=box, kernel="wendland_c4", threads=1)
        b = benzine.sph_density(pos, mass, n_smooth=40, box=box, kernel="wendland_c4", threads=2)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    g1 = benzine.sph_density(pos, mass, n_smooth=40, box=1.0, kernel="wendland_c4", density_form="gather", threads=1)
    g2 = benzine.sph_density(pos, mass, n_smooth=40, box=1.0, kernel="wendland_c4", density_form="gather", threads=2)
    np.testing.assert_array_equal(g1[0], g2[0])


def test_layouts_and_dtypes_give_the_same_numbers():
    rng = np.random.default_rng(14)
    pos = rng.random((300, 3))
    mass = np.ones(300)
    rho, h = benzine.sph_density(pos, mass, n_smooth=20)
    f = np.asfortranarray(pos)
    rho2, h2 = benzine.sph_density(f, mass.astype(np.int64), n_smooth=np.int32(20))
    np.testing.assert_array_equal(rho, rho2)
    np.testing.assert_array_equal(h, h2)


def test_bad_input_names_the_problem():
    rng = np.random.default_rng(15)
    pos = rng.random((50, 3))
    mass = np.ones(50)
    with pytest.raises(benzine.ParameterError, match='kernel = "gaussian"'):
        benzine.sph_density(pos, mass, n_smooth=8, kernel="gaussian")  # type: ignore[arg-type]
    with pytest.raises(benzine.ParameterError, match="kernel"):
        benzine.sph_density(pos, mass, n_smooth=8, kernel=4)  # type: ignore[arg-type]
    with pytest.raises(benzine.ParameterError, match='density_form = "scatter"'):
        benzine.sph_density(pos, mass, n_smooth=8, density_form="scatter")  # type: ignore[arg-type]
    with pytest.raises(benzine.ParameterError, match="density_form"):
        benzine.sph_density(pos, mass, n_smooth=8, density_form=None)  # type: ignore[arg-type]
    with pytest.raises(benzine.ParameterError, match="n_smooth = 51"):
        benzine.sph_density(pos, mass, n_smooth=51)
    with pytest.raises(benzine.ParameterError, match="n_smooth"):
        benzine.sph_density(pos, mass, n_smooth=1)
    with pytest.raises(benzine.ParameterError, match="n_smooth"):
        benzine.sph_density(pos, mass, n_smooth=-3)
    with pytest.raises(benzine.ParameterError, match="n_smooth"):
        benzine.sph_density(pos, mass, n_smooth=8.0)  # type: ignore[arg-type]
    for box in (-1.0, 0.0, float("nan"), (1.0, 2.0), (1.0, 1.0, -1.0), "big", True):
        with pytest.raises(benzine.ParameterError, match="box"):
            benzine.sph_density(pos, mass, n_smooth=8, box=box)  # type: ignore[arg-type]
    # A box too small for the neighbour spheres: named by the particle.
    with pytest.raises(benzine.ParameterError, match="particle"):
        benzine.sph_density(pos, mass, n_smooth=40, box=1.0)
    nan = pos.copy()
    nan[7, 1] = np.nan
    with pytest.raises(benzine.InputError, match="particle 7"):
        benzine.sph_density(nan, mass, n_smooth=8)
    bad = mass.copy()
    bad[3] = 0.0
    with pytest.raises(benzine.InputError, match="particle 3"):
        benzine.sph_density(pos, bad, n_smooth=8)
    with pytest.raises(benzine.InputError, match="mass"):
        benzine.sph_density(pos, mass[:49], n_smooth=8)
    with pytest.raises(benzine.InputError, match="shape"):
        benzine.sph_density(pos[:, :2], mass, n_smooth=8)
    with pytest.raises(benzine.ParameterError, match="threads"):
        benzine.sph_density(pos, mass, n_smooth=8, threads=0)


def test_docstring_example():
    r = doctest.testmod(benzine._sph, verbose=False)
    assert r.attempted >= 3 and r.failed == 0, r
