"""benzine.fof and benzine.power_spectrum against independent answers:
scipy's cKDTree pairs with scipy's connected components for the groups, a
numpy re-implementation of the estimator and a plane wave's amplitude for
the spectrum."""

from __future__ import annotations

import numpy as np
import pytest

import benzine

scipy = pytest.importorskip("scipy")
from scipy.sparse import coo_matrix  # noqa: E402
from scipy.sparse.csgraph import connected_components  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402


def clumpy(seed: int, box: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    parts = [rng.uniform(0.0, box, size=(3000, 3))]
    for c in range(15):
        centre = rng.uniform(0.0, box, size=3)
        if c % 4 == 0:
            centre[0] = 0.002 * box  # across the face x = 0
        n = 40 + 30 * (c % 5)
        parts.append(centre + rng.normal(0.0, 0.01 * box, size=(n, 3)))
    return np.mod(np.concatenate(parts), box)


def scipy_groups(pos, box, ll, min_members, periodic):
    tree = cKDTree(pos, boxsize=box if periodic else None)
    pairs = tree.query_pairs(ll, output_type="ndarray")
    n = len(pos)
    graph = coo_matrix(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)
    )
    _, labels = connected_components(graph, directed=False)
    counts = np.bincount(labels)
    return np.where(counts[labels] >= min_members, labels, -1)


@pytest.mark.parametrize("periodic", [True, False])
def test_fof_matches_scipy_linking(periodic):
    box = 50.0
    pos = clumpy(1, box)
    n = len(pos)
    b = 0.2
    group = benzine.fof(pos, box, b, min_members=10, periodic=periodic)
    assert group.dtype == np.int64 and group.shape == (n,)
    ref = scipy_groups(pos, box, b * box / n ** (1 / 3), 10, periodic)
    # The same partition: a one-to-one map between the two labellings.
    assert np.array_equal(group >= 0, ref >= 0)
    pairs = set(zip(group[group >= 0].tolist(), ref[ref >= 0].tolist()))
    assert len(pairs) == len(set(group[group >= 0])) == len(set(ref[ref >= 0]))
    assert len(pairs) >= 10
    # Ids by decreasing size.
    sizes = np.bincount(group[group >= 0])
    assert np.all(np.diff(sizes) <= 0)


def test_fof_thread_count_and_bad_input():
    pos = clumpy(2, 1.0)
    a = benzine.fof(pos, 1.0, 0.2, threads=1)
    b = benzine.fof(pos, 1.0, 0.2, threads=2)
    assert np.array_equal(a, b)
    bad = pos.copy()
    bad[5, 2] = np.nan
    with pytest.raises(benzine.InputError, match="particle 5"):
        benzine.fof(bad, 1.0, 0.2)
    for box, ll, mm, word in [
        (0.0, 0.2, 20, "box"),
        (-1.0, 0.2, 20, "box"),
        (1.0, 0.0, 20, "linking_length"),
        (1.0, -0.2, 20, "linking_length"),
        (1.0, 0.2, 0, "min_members"),
    ]:
        with pytest.raises(benzine.ParameterError, match=word):
            benzine.fof(pos, box, ll, min_members=mm)


def numpy_cic(pos, mass, box, n):
    """Cloud-in-cell mass on a periodic ``n^3`` grid of the box, with numpy."""
    u = np.mod(pos / box * n, n)
    i0 = np.floor(u).astype(int) % n
    w1 = u - np.floor(u)
    rho = np.zeros((n, n, n))
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (
                    np.where(dx, w1[:, 0], 1 - w1[:, 0])
                    * np.where(dy, w1[:, 1], 1 - w1[:, 1])
                    * np.where(dz, w1[:, 2], 1 - w1[:, 2])
                )
                np.add.at(
                    rho,
                    ((i0[:, 0] + dx) % n, (i0[:, 1] + dy) % n, (i0[:, 2] + dz) % n),
                    mass * w,
                )
    return rho


def numpy_power(pos, mass, box, n):
    """The estimator of benzine.power_spectrum written again with numpy."""
    rho = numpy_cic(pos, mass, box, n)
    delta = rho / rho.mean() - 1.0
    dk = np.fft.fftn(delta)
    m = np.fft.fftfreq(n, 1.0 / n)
    mx, my, mz = np.meshgrid(m, m, m, indexing="ij")
    w = (np.sinc(mx / n) * np.sinc(my / n) * np.sinc(mz / n)) ** 2
    p = np.abs(dk) ** 2 * box**3 / n**6 / w**2
    mag = np.sqrt(mx**2 + my**2 + mz**2)
    j = np.floor(mag + 0.5).astype(int)
    keep = (mag > 0) & (j <= n // 2)
    counts = np.bincount(j[keep], minlength=n // 2 + 1)
    psum = np.bincount(j[keep], weights=p[keep], minlength=n // 2 + 1)
    ksum = np.bincount(j[keep], weights=mag[keep], minlength=n // 2 + 1)
    ok = counts > 0
    kf = 2 * np.pi / box
    return ksum[ok] / counts[ok] * kf, psum[ok] / counts[ok], counts[ok]


def test_power_spectrum_matches_numpy():
    box = 200.0
    pos = clumpy(3, box)
    mass = np.random.default_rng(4).uniform(0.5, 2.0, len(pos))
    k, p, n_modes = benzine.power_spectrum(pos, mass, box, 16)
    k_ref, p_ref, n_ref = numpy_power(pos, mass, box, 16)
    assert np.array_equal(n_modes, n_ref)
    # Both in double precision over different FFTs: rounding of sums of
    # 16^3 terms, relative 1e-10 is far above it and far below any
    # modelling error.
    np.testing.assert_allclose(k, k_ref, rtol=1e-12)
    np.testing.assert_allclose(p, p_ref, rtol=1e-10)


def numpy_power_interlaced(pos, mass, box, n):
    """The interlaced estimator written again with numpy: a half spectrum
    (``rfftn``), frequencies ``-n/2 + 1 .. n/2`` per axis, the second grid
    of the points moved by ``-H/2`` phase-shifted by ``exp(-i pi sum m / n)``
    and averaged with the first before the window is divided out."""

    def grid(p):
        rho = numpy_cic(p, mass, box, n)
        return np.fft.rfftn(rho / rho.mean() - 1.0)

    a = grid(pos)
    b = grid(pos - 0.5 * box / n)
    i = np.arange(n)
    m = np.where(i <= n // 2, i, i - n)
    mz = np.arange(n // 2 + 1)
    mx, my, mzz = np.meshgrid(m, m, mz, indexing="ij")
    dk = 0.5 * (a + b * np.exp(-1j * np.pi * (mx + my + mzz) / n))
    w = (np.sinc(mx / n) * np.sinc(my / n) * np.sinc(mzz / n)) ** 2
    p = np.abs(dk) ** 2 * box**3 / n**6 / w**2
    weight = np.where((mzz == 0) | (mzz == n // 2), 1, 2)
    mag = np.sqrt(mx**2 + my**2 + mzz**2)
    j = np.floor(mag + 0.5).astype(int)
    keep = (mag > 0) & (j <= n // 2)
    counts = np.bincount(j[keep], weights=weight[keep], minlength=n // 2 + 1)
    psum = np.bincount(j[keep], weights=(weight * p)[keep], minlength=n // 2 + 1)
    ksum = np.bincount(j[keep], weights=(weight * mag)[keep], minlength=n // 2 + 1)
    ok = counts > 0
    kf = 2 * np.pi / box
    return ksum[ok] / counts[ok] * kf, psum[ok] / counts[ok], counts[ok].astype(np.uint64)


def test_interlaced_power_spectrum_matches_numpy_and_reduces_aliasing():
    box = 200.0
    pos = clumpy(3, box)
    mass = np.random.default_rng(4).uniform(0.5, 2.0, len(pos))
    k, p, n_modes = benzine.power_spectrum(pos, mass, box, 16, interlace=True)
    k_ref, p_ref, n_ref = numpy_power_interlaced(pos, mass, box, 16)
    assert np.array_equal(n_modes, n_ref)
    # As the plain test: double-precision rounding over different FFTs.
    np.testing.assert_allclose(k, k_ref, rtol=1e-12)
    np.testing.assert_allclose(p, p_ref, rtol=1e-10)
    # The default is the plain estimator, and it differs.
    _, p_plain, _ = benzine.power_spectrum(pos, mass, box, 16)
    _, p_false, _ = benzine.power_spectrum(pos, mass, box, 16, interlace=False)
    assert np.array_equal(p_plain, p_false)
    assert not np.allclose(p_plain, p)
    # Poisson points: interlacing brings the upper half of the k range
    # (k_N / 2 to k_N) closer to the shot noise V / N (the Rust test
    # checks it per shell against the predicted aliasing sums).
    rng = np.random.default_rng(9)
    pts = rng.uniform(0.0, box, size=(40000, 3))
    ones = np.ones(len(pts))
    shot = box**3 / len(pts)
    kn = np.pi * 32 / box
    kk, pp, _ = benzine.power_spectrum(pts, ones, box, 32)
    _, pi, _ = benzine.power_spectrum(pts, ones, box, 32, interlace=True)
    upper = kk > kn / 2
    excess_plain = np.mean(pp[upper]) / shot - 1
    excess_inter = np.mean(pi[upper]) / shot - 1
    print(f"excess over V/N, k_N/2..k_N: plain {excess_plain:.4f}, interlaced {excess_inter:.4f}")
    # Measured (seed 9): excess 0.118 plain, 0.0099 interlaced (Jing's
    # aliasing sum predicts ~0.11 plain, docs/analysis.md). Bounds: plain
    # above 0.05, interlaced below half of plain's and below 0.04 (the
    # mean over ~15,000 modes scatters by ~0.01).
    assert excess_plain > 0.05
    assert abs(excess_inter) < min(0.5 * excess_plain, 0.04)
    with pytest.raises(benzine.ParameterError, match="interlace"):
        benzine.power_spectrum(pos, mass, box, 16, interlace="yes")


def test_power_spectrum_plane_wave_and_shot_noise():
    # A 16^3 lattice at the cell centres of a 16^3 grid, displaced by
    # A sin(k x), k = 2 pi 2 / L: P n_modes = V (A k)^2 / 2 in the shell
    # of |m| = 2, recovered exactly up to the factor 1 / sinc(k H / 2)
    # (the CIC window of a continuous field divided out of a lattice's;
    # see crates/analysis/src/power.rs).
    box, n = 64.0, 16
    h = box / n
    q = (np.indices((n, n, n)).reshape(3, -1).T + 0.5) * h
    amp, kw = 0.01 * h, 2 * np.pi * 2 / box
    pos = q.copy()
    pos[:, 0] += amp * np.sin(kw * q[:, 0])
    k, p, n_modes = benzine.power_spectrum(pos, np.ones(len(pos)), box, n)
    i = int(np.argmin(np.abs(k - kw)))
    a_est = np.sqrt(2 * p[i] * n_modes[i] / box**3) / kw
    expect = amp / np.sinc(kw * h / 2 / np.pi)
    assert abs(a_est / expect - 1) < 1e-9
    # Poisson points: the shells below a quarter of the Nyquist hold the
    # shot noise V / N times the CIC aliasing factor, which is below 1.08
    # there; the mean over those shells' modes is within 3 sigma of it.
    rng = np.random.default_rng(5)
    pts = rng.uniform(0.0, 1.0, size=(40000, 3))
    k, p, n_modes = benzine.power_spectrum(pts, np.ones(len(pts)), 1.0, 32)
    low = k < 0.25 * np.pi * 32
    mean = np.sum(p[low] * n_modes[low]) / np.sum(n_modes[low])
    sigma = np.sqrt(2.0 / np.sum(n_modes[low]))
    ratio = mean * len(pts)
    assert 1 - 3 * sigma < ratio < 1.08 + 3 * sigma, ratio


def test_power_spectrum_bad_input():
    pos = np.zeros((4, 3))
    m = np.ones(4)
    for box, n, word in [(0.0, 8, "box"), (1.0, 0, "n_grid"), (1.0, 2000, "n_grid")]:
        with pytest.raises(benzine.ParameterError, match=word):
            benzine.power_spectrum(pos, m, box, n)
    bad = pos.copy()
    bad[1, 0] = np.nan
    with pytest.raises(benzine.InputError, match="particle 1"):
        benzine.power_spectrum(bad, m, 1.0, 8)
    with pytest.raises(benzine.InputError, match="particle 2"):
        benzine.power_spectrum(pos, np.array([1.0, 1.0, -1.0, 1.0]), 1.0, 8)
    pts = clumpy(6, 1.0)
    ones = np.ones(len(pts))
    a = benzine.power_spectrum(pts, ones, 1.0, 16, threads=1)
    b = benzine.power_spectrum(pts, ones, 1.0, 16, threads=2)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
