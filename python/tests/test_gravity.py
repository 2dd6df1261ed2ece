"""benzine.gravity and benzine.direct_gravity against independent answers."""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import numpy as np
import pytest

import benzine
from benzine._convert import as_float64


def rel_errors(acc: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.linalg.norm(acc - ref, axis=1) / np.linalg.norm(ref, axis=1)


def test_tree_against_direct_sum_every_order(sphere, sphere_direct):
    acc_d, pot_d = sphere_direct
    last = math.inf
    for order in (1, 2, 3, 4, 5, 6):
        acc, pot = benzine.gravity(sphere.pos, sphere.mass, sphere.eps, order=order)
        e = rel_errors(acc, acc_d)
        rms = float(np.sqrt(np.mean(e**2)))
        # Each order must be more accurate than the last (pytreegrav once
        # shipped a quadrupole worse than its monopole).
        assert rms < last, f"order {order}: rms {rms} not below {last}"
        last = rms
        if order == 4:
            # theta 0.7, hexadecapole, 2000 particles, eps 0.01, seed 0,
            # walk groups of 64 (the default): measured rms 1.54e-4 (seeds
            # 0-5: 1.46e-4 to 1.80e-4), max 1.39e-3, potential max relative
            # error 5.97e-5 (per bucket, n_group 8: 4.74e-4, 6.27e-3,
            # 1.26e-4). Bounds 1.2 times those; the issue asks rms < 3e-3.
            pot_err = float(np.max(np.abs((pot - pot_d) / pot_d)))
            assert rms < 1.85e-4, rms
            assert float(e.max()) < 1.67e-3, e.max()
            assert pot_err < 7.2e-5, pot_err


def test_walk_groups(sphere, sphere_direct):
    acc_d, _ = sphere_direct
    rms = {}
    for n_group in (1, 8, 64):
        acc, _ = benzine.gravity(sphere.pos, sphere.mass, sphere.eps, n_group=n_group)
        rms[n_group] = float(np.sqrt(np.mean(rel_errors(acc, acc_d) ** 2)))
        if n_group == 1:
            acc_one = acc
        if n_group == 8:
            # Groups no larger than a bucket are the walk per bucket, bit
            # for bit.
            np.testing.assert_array_equal(acc, acc_one)
    # A group's lists hold for each of its buckets, so they are at least
    # as accurate: measured RMS 1.54e-4 with groups of 64 against 4.74e-4
    # per bucket; bounds 1.2 times each.
    assert rms[64] < rms[8], rms
    assert rms[64] < 1.85e-4 and rms[8] < 5.7e-4, rms


def test_relative_opening_criterion(sphere, sphere_direct):
    acc_d, _ = sphere_direct
    acc7, _ = benzine.gravity(sphere.pos, sphere.mass, sphere.eps)
    acc, _, st = benzine.gravity(
        sphere.pos, sphere.mass, sphere.eps, theta=1.0, rel_tol=0.001, return_stats=True
    )
    rms7 = float(np.sqrt(np.mean(rel_errors(acc7, acc_d) ** 2)))
    rms = float(np.sqrt(np.mean(rel_errors(acc, acc_d) ** 2)))
    # The same criterion as the Rust tests' (lambs: 5 times theta 0.7's
    # accuracy): here it must at least halve theta 0.7's error.
    assert rms < 0.5 * rms7, (rms, rms7)
    assert st.pp + st.pc > 0
    # Given the first pass's accelerations, the same forces in one pass.
    acc7_t1, _ = benzine.gravity(sphere.pos, sphere.mass, sphere.eps, theta=1.0)
    acc2, _ = benzine.gravity(
        sphere.pos, sphere.mass, sphere.eps, theta=1.0, rel_tol=0.001, acc_old=acc7_t1
    )
    np.testing.assert_array_equal(acc2, acc)
    with pytest.raises(benzine.InputError, match="acc_old"):
        benzine.gravity(sphere.pos, sphere.mass, sphere.eps, rel_tol=0.001, acc_old=acc[:5])
    with pytest.raises(benzine.ParameterError, match="rel_tol"):
        benzine.gravity(sphere.pos, sphere.mass, sphere.eps, rel_tol=-1.0)


def test_direct_sum_by_hand_with_pairwise_softening():
    # Two particles 0.1 apart with softenings 0.2 and 0.4: the pair uses
    # eps = 0.3, u = r / eps = 1/3 < 1, the spline's inner branch.
    pos = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    mass = np.array([1.0, 2.0])
    eps = np.array([0.2, 0.4])
    acc, pot = benzine.direct_gravity(pos, mass, eps, G=2.0)
    e, r = 0.3, 0.1
    u = r / e
    phi = -(1.0 / e) * (7 / 5 - 2 / 3 * u**2 + 3 / 10 * u**4 - 1 / 10 * u**5)
    g = (1.0 / e**3) * (4 / 3 - 6 / 5 * u**2 + 1 / 2 * u**3)
    # Particle 0 feels mass 2 at +x, particle 1 mass 1 at -x; G = 2.
    np.testing.assert_allclose(pot, [2 * 2 * phi, 2 * 1 * phi], rtol=1e-14)
    np.testing.assert_allclose(acc[:, 0], [2 * 2 * g * r, -2 * 1 * g * r], rtol=1e-14)
    assert np.all(acc[:, 1:] == 0.0)
    # Far apart (r >= eps_i + eps_j) the pair is exactly Newtonian.
    pos[1, 0] = 0.6
    acc, pot = benzine.gravity(pos, mass, eps)
    np.testing.assert_allclose(pot, [-2 / 0.6, -1 / 0.6], rtol=1e-15)
    np.testing.assert_allclose(acc[:, 0], [2 / 0.36, -1 / 0.36], rtol=1e-15)


def test_g_scales_every_value_exactly(sphere):
    a1, p1 = benzine.gravity(sphere.pos, sphere.mass, sphere.eps)
    a2, p2 = benzine.gravity(sphere.pos, sphere.mass, sphere.eps, G=2.0)
    # G multiplies once at the end; a factor 2 is exact in binary.
    assert np.array_equal(a2, 2 * a1) and np.array_equal(p2, 2 * p1)


def test_results_are_in_input_order(sphere):
    perm = np.random.default_rng(5).permutation(len(sphere))
    a, p = benzine.gravity(sphere.pos, sphere.mass, sphere.eps)
    ap, pp = benzine.gravity(sphere.pos[perm], sphere.mass[perm], sphere.eps[perm])
    # A permuted input builds a different tree only if ties are split by
    # input order; the values may differ by round-off of the walk
    # (summation order), far below the 1e-3 tree error.
    np.testing.assert_allclose(ap, a[perm], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pp, p[perm], rtol=1e-9)


def test_eps_scalar_equals_eps_array(sphere):
    n = len(sphere)
    a1, p1 = benzine.gravity(sphere.pos, sphere.mass, 0.01)
    a2, p2 = benzine.gravity(sphere.pos, sphere.mass, np.full(n, 0.01))
    assert np.array_equal(a1, a2) and np.array_equal(p1, p2)
    d1 = benzine.direct_gravity(sphere.pos, sphere.mass, 0.01)
    d2 = benzine.direct_gravity(sphere.pos, sphere.mass, np.full(n, 0.01))
    assert np.array_equal(d1[0], d2[0]) and np.array_equal(d1[1], d2[1])


def test_threads_do_not_change_a_bit():
    p = benzine.plummer(20000, eps=0.005, seed=7)
    a1, p1 = benzine.gravity(p.pos, p.mass, p.eps, threads=1)
    a2, p2 = benzine.gravity(p.pos, p.mass, p.eps, threads=2)
    a3, p3 = benzine.gravity(p.pos, p.mass, p.eps, threads=3)
    a0, p0 = benzine.gravity(p.pos, p.mass, p.eps)
    for a, pt in ((a2, p2), (a3, p3), (a0, p0)):
        assert np.array_equal(a1, a) and np.array_equal(p1, pt)
    q = benzine.plummer(3000, eps=0.005, seed=8)
    d1 = benzine.direct_gravity(q.pos, q.mass, q.eps, threads=1)
    d2 = benzine.direct_gravity(q.pos, q.mass, q.eps, threads=2)
    assert np.array_equal(d1[0], d2[0]) and np.array_equal(d1[1], d2[1])


def test_stats(sphere):
    acc, pot, st = benzine.gravity(
        sphere.pos, sphere.mass, sphere.eps, threads=1, return_stats=True
    )
    assert st.threads == 1 and st.targets == len(sphere)
    assert st.interactions.shape == (len(sphere),)
    assert st.interactions.sum() == st.pp + st.pc
    assert 0.0 < st.seconds < 10.0
    assert np.array_equal(acc, benzine.gravity(sphere.pos, sphere.mass, sphere.eps)[0])


# --- array layouts and dtypes ---------------------------------------------


def test_contiguous_float64_is_not_copied(sphere):
    assert as_float64("pos", sphere.pos) is sphere.pos
    assert as_float64("mass", sphere.mass) is sphere.mass


def test_non_contiguous_arrays_equal_contiguous(sphere):
    a, p = benzine.gravity(sphere.pos, sphere.mass, sphere.eps)
    n = len(sphere)
    # Every second row of a twice-as-long array: strided rows.
    big = np.zeros((2 * n, 3))
    big[::2] = sphere.pos
    mbig = np.zeros(2 * n)
    mbig[::2] = sphere.mass
    # A Fortran-ordered copy, and the transpose of a (3, N) array.
    fortran = np.asfortranarray(sphere.pos)
    transposed = np.ascontiguousarray(sphere.pos.T).T
    assert not big[::2].flags.c_contiguous and not fortran.flags.c_contiguous
    for pos, mass in (
        (big[::2], mbig[::2]),
        (fortran, sphere.mass),
        (transposed, sphere.mass),
        (sphere.pos[::-1][::-1], sphere.mass[::-1][::-1]),
    ):
        a2, p2 = benzine.gravity(pos, mass, sphere.eps)
        assert np.array_equal(a, a2) and np.array_equal(p, p2)
    d = benzine.direct_gravity(sphere.pos[:500], sphere.mass[:500])
    d2 = benzine.direct_gravity(fortran[:500], mbig[: 1000 : 2])
    assert np.array_equal(d[0], d2[0]) and np.array_equal(d[1], d2[1])


def test_float32_and_integer_inputs_are_converted(sphere):
    pos32 = sphere.pos.astype(np.float32)
    m32 = sphere.mass.astype(np.float32)
    a, p = benzine.gravity(pos32, m32, np.float32(0.01))
    a64, p64 = benzine.gravity(
        pos32.astype(np.float64), m32.astype(np.float64), float(np.float32(0.01))
    )
    assert a.dtype == np.float64 and np.array_equal(a, a64) and np.array_equal(p, p64)
    # Integers (and lists of them) are exact in float64.
    pos = [[0, 0, 0], [3, 0, 0], [0, 4, 0]]
    ai, pi = benzine.direct_gravity(pos, [1, 2, 3])
    af, pf = benzine.direct_gravity(np.array(pos, float), np.array([1.0, 2.0, 3.0]))
    assert np.array_equal(ai, af) and np.array_equal(pi, pf)


@pytest.mark.parametrize(
    "dtype", [np.complex128, np.bool_, np.str_, object, np.longdouble]
)
def test_other_dtypes_are_rejected(sphere, dtype):
    if dtype is np.longdouble and np.finfo(np.longdouble).bits == 64:
        pytest.skip("longdouble is float64 on this platform")
    pos = sphere.pos.astype(dtype)
    with pytest.raises(benzine.InputError, match="pos has dtype"):
        benzine.gravity(pos, sphere.mass)
    with pytest.raises(benzine.InputError, match="mass has dtype"):
        benzine.direct_gravity(sphere.pos, sphere.mass.astype(dtype))


def test_wrong_shapes_are_input_errors(sphere):
    pos, m = sphere.pos, sphere.mass
    cases = [
        ((pos[:, :2], m), r"pos must have shape \(N, 3\), got \(2000, 2\)"),
        ((pos.ravel(), m), r"pos must have shape \(N, 3\)"),
        ((pos[None], m), r"pos must have shape \(N, 3\)"),
        ((pos, m[:-1]), r"mass must have shape \(2000,\)"),
        ((pos, m[:, None]), r"mass must have shape \(2000,\)"),
        ((pos, m, np.ones(3)), r"eps must have shape \(2000,\)"),
        ((pos, m, np.ones((2000, 1))), r"eps must have shape \(2000,\)"),
        (([[1, 2], [3]], [1, 1]), "pos is not an array of numbers"),
    ]
    for args, msg in cases:
        for f in (benzine.gravity, benzine.direct_gravity):
            with pytest.raises(benzine.InputError, match=msg):
                f(*args)
            with pytest.raises(ValueError):
                f(*args)


@pytest.mark.parametrize(
    "field,index,value,msg",
    [
        ("pos", (17, 1), np.nan, "particle 17: position y is not finite"),
        ("pos", (3, 2), np.inf, "particle 3: position z is not finite"),
        ("mass", 5, np.nan, "particle 5: mass is not finite"),
        ("mass", 9, -1.0, "particle 9: mass must be positive"),
        ("mass", 0, 0.0, "particle 0: mass must be positive"),
        ("eps", 11, -0.1, "particle 11: softening must not be negative"),
        ("eps", 12, np.nan, "particle 12: softening is not finite"),
    ],
)
def test_bad_values_name_the_particle(sphere, field, index, value, msg):
    arrays = {
        "pos": sphere.pos.copy(),
        "mass": sphere.mass.copy(),
        "eps": sphere.eps.copy(),
    }
    arrays[field][index] = value
    for f in (benzine.gravity, benzine.direct_gravity):
        with pytest.raises(benzine.InputError, match=msg):
            f(arrays["pos"], arrays["mass"], arrays["eps"])


def test_bad_scalar_softening(sphere):
    for e in (-0.5, np.nan, np.inf):
        with pytest.raises(benzine.InputError, match="softening must be finite"):
            benzine.gravity(sphere.pos, sphere.mass, e)


@pytest.mark.parametrize(
    "option,value,msg",
    [
        ("theta", 0.0, "option theta = 0 is out of range"),
        ("theta", 1.6, "option theta = 1.6 is out of range"),
        ("theta", "0.5", "option theta = '0.5' must be a real number"),
        ("order", 0, "option order = 0 is out of range"),
        ("order", 7, "option order = 7 is out of range"),
        ("order", 300, "option order = 300 is out of range"),
        ("order", 2.0, "option order = 2.0 must be an integer"),
        ("G", 0.0, "option G = 0 is out of range"),
        ("G", np.nan, "option G = NaN is out of range"),
        ("n_bucket", 0, "option n_bucket = 0 is out of range"),
        ("n_bucket", 1000, "option n_bucket = 1000 is out of range"),
        ("n_group", 0, "option n_group = 0 is out of range"),
        ("n_group", 5000, "option n_group = 5000 is out of range"),
        ("threads", 0, "option threads = 0 is out of range"),
        ("threads", -2, "option threads = -2 is out of range"),
        ("threads", True, "option threads = True must be an integer"),
    ],
)
def test_options_out_of_range(sphere, option, value, msg):
    with pytest.raises(benzine.ParameterError, match=msg):
        benzine.gravity(sphere.pos, sphere.mass, **{option: value})


def test_direct_gravity_options(sphere):
    with pytest.raises(benzine.ParameterError, match="option G = -1"):
        benzine.direct_gravity(sphere.pos, sphere.mass, G=-1.0)
    with pytest.raises(benzine.ParameterError, match="option threads = 0"):
        benzine.direct_gravity(sphere.pos, sphere.mass, threads=0)


def read_tipsy_array(path) -> np.ndarray:
    """A Tipsy ASCII array (count, then values; vectors blocked x, y, z)."""
    tokens = path.read_text().split()
    n = int(tokens[0])
    values = np.array([float(t) for t in tokens[1:]])
    return values if values.size == n else values.reshape(3, n).T


def test_periodic_against_gasoline_ewald_direct_sum(lambs_path):
    ref = lambs_path.parent / "periodic"
    if not (ref / "direct.acc").is_file():
        pytest.skip(f"no periodic reference in {ref}")
    s = benzine.read_tipsy(lambs_path)
    acc_ref = read_tipsy_array(ref / "direct.acc")
    pot_ref = read_tipsy_array(ref / "direct.pot")
    # The snapshot fills the unit box [-0.5, 0.5)^3, unsoftened.
    acc, pot = benzine.gravity(s.pos, s.mass, 0.0, box=1.0, theta=0.5)
    e = rel_errors(acc, acc_ref)
    rms = float(np.sqrt(np.mean(e**2)))
    pot_scale = float(np.sqrt(np.mean(pot_ref**2)))
    pot_rms = float(np.sqrt(np.mean((pot - pot_ref) ** 2))) / pot_scale
    # theta 0.5, hexadecapole: measured rms 3.6e-4, max 7.5e-3; potential
    # rms error 9.6e-5 of the rms potential. The bounds are the
    # reference README's "0.1 percent" rms (which it gives for GASOLINE at
    # its default theta) and 10x the measured potential error: they catch
    # a wrong zero point (the mean shift would be ~1) or a lost Ewald term,
    # not round-off.
    assert rms < 1e-3, rms
    assert float(e.max()) < 2e-2, e.max()
    assert pot_rms < 1e-3, pot_rms
    # Any image of a particle gives the same forces: +1 is exact on these
    # float32 positions, and the code wraps into [0, L) itself.
    acc2, pot2 = benzine.gravity(s.pos + 1.0, s.mass, 0.0, box=1.0, theta=0.5)
    assert np.array_equal(acc, acc2) and np.array_equal(pot, pot2)


def test_periodic_options(sphere):
    for box in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(benzine.ParameterError, match="option box"):
            benzine.gravity(sphere.pos, sphere.mass, box=box)
    # Softenings must stay below half the box: an input error.
    with pytest.raises(benzine.InputError, match="softening .*particle 0"):
        benzine.gravity(sphere.pos, sphere.mass, 0.6, box=1.0)


def test_empty_and_single_particle():
    a, p = benzine.gravity(np.zeros((0, 3)), np.zeros(0))
    assert a.shape == (0, 3) and p.shape == (0,)
    a, p = benzine.gravity([[1.0, 2.0, 3.0]], [2.0], 0.1)
    # One particle: no other source, and no self-energy.
    assert np.array_equal(a, np.zeros((1, 3))) and np.array_equal(p, np.zeros(1))


# --- the interpreter during a computation ---------------------------------


def test_gil_is_released_during_compute():
    p = benzine.plummer(8000, eps=0.01, seed=2)
    done = threading.Event()
    elapsed: list[float] = []

    def work() -> None:
        t0 = time.perf_counter()
        benzine.direct_gravity(p.pos, p.mass, p.eps, threads=1)
        elapsed.append(time.perf_counter() - t0)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    ticks = 0
    while not done.is_set():
        ticks += 1
    t.join()
    # 6.4e7 softened pairs take 0.2-0.5 s on one core. With the GIL held
    # this loop would run only until the worker enters Rust (one 5 ms
    # switch interval, some 50,000 turns at most) and then wait for the
    # whole sum. Released, it runs all along: ~10^7 turns per second,
    # still millions on a loaded machine.
    assert elapsed[0] > 0.05
    assert ticks > 200_000, (ticks, elapsed)


def _interrupt_after(delay: float) -> threading.Timer:
    timer = threading.Timer(delay, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    return timer


@pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread()
    or signal.getsignal(signal.SIGINT) is not signal.default_int_handler,
    reason="needs Python's default SIGINT handler in the main thread",
)
def test_ctrl_c_stops_a_long_direct_sum():
    p = benzine.plummer(60000, seed=3)
    # 3.6e9 pairs: tens of seconds on two cores if not interrupted.
    timer = _interrupt_after(0.3)
    t0 = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt):
            benzine.direct_gravity(p.pos, p.mass, threads=2)
    finally:
        timer.cancel()
    # Pieces are ~0.1 s of work per thread; allow for a loaded machine.
    assert time.perf_counter() - t0 < 3.0


@pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread()
    or signal.getsignal(signal.SIGINT) is not signal.default_int_handler,
    reason="needs Python's default SIGINT handler in the main thread",
)
def test_ctrl_c_during_tree_gravity_raises_when_it_returns():
    p = benzine.plummer(60000, eps=0.001, seed=4)
    # ~1 s on one thread; the signal arrives 0.05 s in.
    timer = _interrupt_after(0.05)
    try:
        with pytest.raises(KeyboardInterrupt):
            benzine.gravity(p.pos, p.mass, p.eps, threads=1)
    finally:
        timer.cancel()


def test_memory_kept_between_calls_changes_no_bit():
    """The arrays a call keeps for the next (``benzine.release_memory``
    frees them) hold its values: a call after one on a slightly larger
    sphere, which takes them, gives the bits of a call with none kept."""
    small = benzine.plummer(116_000, eps=0.01, seed=3)
    large = benzine.plummer(120_000, eps=0.01, seed=4)

    def forces(ic):
        return benzine.gravity(ic["pos"], ic["mass"], 0.01, threads=2)

    benzine.release_memory()
    acc0, pot0 = forces(small)
    benzine.release_memory()
    forces(large)
    acc1, pot1 = forces(small)
    benzine.release_memory()
    assert np.array_equal(acc0.view(np.uint64), acc1.view(np.uint64))
    assert np.array_equal(pot0.view(np.uint64), pot1.view(np.uint64))
