"""Gravity on numpy arrays: the tree code and the direct-summation reference."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _benzine
from ._convert import as_float64, as_rows3, as_values, integer, real
from ._errors import ParameterError

__all__ = ["GravityStats", "gravity", "direct_gravity"]


@dataclass(frozen=True)
class GravityStats:
    """What a tree-gravity call did (``benzine.gravity(..., return_stats=True)``)."""

    seconds: float
    """Wall-clock time of the Rust computation (tree build, moments, walk),
    seconds; excludes argument conversion and result wrapping."""
    threads: int
    """Threads of the rayon pool the computation ran on."""
    targets: int
    """Particles that received forces."""
    pp: int
    """Particle-particle interactions."""
    pc: int
    """Particle-cell (multipole) interactions."""
    cells_opened: int
    """Cells examined by the opening test."""
    tree_bytes_per_particle: float
    """Tree memory, bytes per particle."""
    interactions: NDArray[np.float64]
    """Interactions (particle-particle plus particle-cell) of each particle,
    in input order: the work weight domain decomposition uses."""


def _threads(threads: Any) -> int | None:
    if threads is None:
        return None
    t = integer("threads", threads)
    if not 1 <= t <= _benzine.MAX_THREADS:
        raise ParameterError(
            f"option threads = {t} is out of range: it must be between 1 and "
            f"{_benzine.MAX_THREADS}, or None for every core"
        )
    return t


def _particles(
    pos: ArrayLike, mass: ArrayLike, eps: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], float | NDArray[np.float64]]:
    p = as_rows3("pos", pos)
    n = p.shape[0]
    m = as_values("mass", mass, n)
    e = as_float64("eps", eps)
    if e.ndim == 0:
        return p, m, float(e)
    return p, m, as_values("eps", e, n)


@overload
def gravity(
    pos: ArrayLike,
    mass: ArrayLike,
    eps: ArrayLike = 0.0,
    *,
    theta: float = 0.7,
    order: int = 4,
    box: float | None = None,
    G: float = 1.0,
    n_bucket: int = 8,
    n_group: int = 64,
    rel_tol: float | None = None,
    acc_old: ArrayLike | None = None,
    threads: int | None = None,
    return_stats: Literal[False] = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...


@overload
def gravity(
    pos: ArrayLike,
    mass: ArrayLike,
    eps: ArrayLike = 0.0,
    *,
    theta: float = 0.7,
    order: int = 4,
    box: float | None = None,
    G: float = 1.0,
    n_bucket: int = 8,
    n_group: int = 64,
    rel_tol: float | None = None,
    acc_old: ArrayLike | None = None,
    threads: int | None = None,
    return_stats: Literal[True],
) -> tuple[NDArray[np.float64], NDArray[np.float64], GravityStats]: ...


def gravity(
    pos: ArrayLike,
    mass: ArrayLike,
    eps: ArrayLike = 0.0,
    *,
    theta: float = 0.7,
    order: int = 4,
    box: float | None = None,
    G: float = 1.0,
    n_bucket: int = 8,
    n_group: int = 64,
    rel_tol: float | None = None,
    acc_old: ArrayLike | None = None,
    threads: int | None = None,
    return_stats: bool = False,
) -> (
    tuple[NDArray[np.float64], NDArray[np.float64]]
    | tuple[NDArray[np.float64], NDArray[np.float64], GravityStats]
):
    """Tree gravity (Barnes-Hut walk with multipoles to hexadecapole) on
    every particle, as the ``benzine forces`` command computes it.

    Parameters
    ----------
    pos : array_like, shape (N, 3)
        Positions, code length (comoving in cosmological runs).
    mass : array_like, shape (N,)
        Masses, code mass units; each must be positive.
    eps : float or array_like, shape (N,)
        Plummer-equivalent softening, code length, one value for all
        particles or one per particle; 0 means Newtonian. The softened
        kernel is GASOLINE's cubic spline (the potential of an M4-spline
        mass distribution), exactly Newtonian beyond a separation of
        ``2 eps``; a pair uses the mean of the two softenings,
        ``(eps_i + eps_j) / 2``.
    theta : float
        Opening angle, 0 < theta <= 1.5 (GASOLINE's default 0.7).
    order : int
        Multipole order: 1 monopole, 2 quadrupole, 3 octupole, 4
        hexadecapole (GASOLINE's, the default), 5 and 6 beyond it (order 6
        takes about 3 times order 4's time and removes the error term that
        dominates in nearly uniform particle sets).
    box : float or None
        Side ``L`` of a periodic cube, code length in the positions' frame
        (comoving in cosmology); None (default) for vacuum boundaries.
        Periodic forces are the tree walk over the replicas ``n L`` (one
        layer, 27 images) plus the Ewald correction for all other images,
        with GASOLINE's cut-offs. Positions may lie in any image (they are
        wrapped into ``[0, L)`` on a copy). The potential's zero point is
        then Ewald's: each source's periodic potential, with its uniform
        neutralising background, averages to zero over the box; a
        particle's own images are left out of its potential (their
        ``+2.837297 G m_i / L``), as in GASOLINE's periodic ``direct.pot``.
        Every softening must be below ``L / 2`` (else :class:`InputError`).
    G : float
        Gravitational constant in code units.
    n_bucket : int
        Most particles in a leaf cell, 1 to 256.
    n_group : int
        Most particles in a walk group, 1 to 4096 (the parameter
        ``gravity.n_group``; default 64): one tree traversal serves every
        particle of a cell of at most this many, opened against its
        bounding box, which makes the forces more accurate than a walk per
        bucket at the same ``theta`` (lambs at theta 0.7: RMS 3.4e-4 against
        9.0e-4). At most ``n_bucket``: one walk per bucket.
    rel_tol : float or None
        GADGET's relative opening criterion (its ``ErrTolForceAcc``) on
        top of ``theta``, which becomes the loosest opening allowed: a cell
        is also opened unless its first neglected term is below
        ``rel_tol`` times the particle's ``|a|``. Without previous
        accelerations, as here, ``|a|`` comes from a first pass at
        ``theta`` alone (so the call does two force calculations). None
        (default): ``theta`` alone. E.g. ``theta=1.0, rel_tol=0.001`` gives
        about 5 times theta 0.7's accuracy on a clustered halo. Where the
        forces nearly cancel (a lattice, an undisplaced glass) it opens
        nearly every cell, and costs accordingly.
    acc_old : array_like, shape (N, 3), or None
        The previous accelerations ``rel_tol`` compares with (e.g. the last
        call's), in place of its first pass; ignored without ``rel_tol``.
    threads : int or None
        Threads of the computation; None (the default) uses every core
        (rayon's global pool, sized by ``RAYON_NUM_THREADS`` if set). A
        number k uses a pool of k threads, started on first use and kept
        for later calls. The results do not depend on it, bit for bit.
    return_stats : bool
        Also return a :class:`GravityStats`.

    Returns
    -------
    acc : ndarray, shape (N, 3), float64
        Accelerations, ``G`` x mass / length^2 in the units above:
        ``G m / r^2`` towards each (Newtonian) source.
    pot : ndarray, shape (N,), float64
        Potential per unit mass, ``G`` x mass / length, zero at infinity.
        It excludes the particle's own softened self-energy
        (``-7/5 G m_i / eps_i``), as GASOLINE's direct-sum files do.

    Both are in the input order.

    Notes
    -----
    Arrays: C-contiguous float64 arrays are read in place (no copy);
    other layouts are copied once. float32, float16 and integer arrays are
    converted to float64 (a copy; float32 values are exact in float64);
    any other dtype raises :class:`InputError`.

    Errors: :class:`InputError` (a ``ValueError``) for wrong shapes and
    dtypes, NaN or infinite values, non-positive masses and negative
    softenings, naming the particle's index; :class:`ParameterError` (a
    ``ValueError``) for options out of range.

    The computation runs with the GIL released, so other Python threads
    run meanwhile; they must not write to the input arrays until it
    returns. Ctrl-C is noticed when the computation finishes (it cannot be
    stopped halfway): the call then raises ``KeyboardInterrupt`` and
    discards its result. (For scale: 3*10^4 particles take about 0.3 s
    on two cores, 10^6 some tens of seconds.)
    """
    p, m, e = _particles(pos, mass, eps)
    periodic = None if box is None else real("box", box)
    if periodic is not None and not (math.isfinite(periodic) and periodic > 0.0):
        raise ParameterError(
            f"option box = {periodic} is out of range: the periodic box side "
            "must be positive and finite"
        )
    acc, pot, stats = _benzine.gravity(
        p,
        m,
        e,
        real("theta", theta),
        integer("order", order),
        real("G", G),
        integer("n_bucket", n_bucket),
        integer("n_group", n_group),
        periodic,
        None if rel_tol is None else real("rel_tol", rel_tol),
        None if acc_old is None else as_rows3("acc_old", acc_old, len(p)),
        _threads(threads),
    )
    if not return_stats:
        return acc, pot
    return acc, pot, GravityStats(
        seconds=float(stats["seconds"]),
        threads=int(stats["threads"]),
        targets=int(stats["targets"]),
        pp=int(stats["pp"]),
        pc=int(stats["pc"]),
        cells_opened=int(stats["cells_opened"]),
        tree_bytes_per_particle=float(stats["tree_bytes_per_particle"]),
        interactions=stats["interactions"],
    )


def direct_gravity(
    pos: ArrayLike,
    mass: ArrayLike,
    eps: ArrayLike = 0.0,
    *,
    G: float = 1.0,
    threads: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Direct-summation gravity, O(N^2): the exact reference for
    :func:`gravity`, with the same softened kernel and conventions.

    ``pot[i] = -G sum_{j != i} m_j / r_ij`` (softened), and ``acc`` the
    matching acceleration; the particle's own term is excluded for every
    softening. Arguments, units, array handling and errors are those of
    :func:`gravity`. Each particle's sum runs over the sources in input
    order in float64, so the result does not depend on ``threads``.

    The GIL is released during the sums. The rows are summed in pieces of
    about 0.1 s of work per thread, and Ctrl-C is checked between pieces,
    so a long direct sum stops promptly with ``KeyboardInterrupt``.
    """
    p, m, e = _particles(pos, mass, eps)
    g = real("G", G)
    if not (math.isfinite(g) and g > 0.0):
        raise ParameterError(
            f"option G = {g} is out of range: the gravitational constant "
            "must be positive and finite"
        )
    acc, pot = _benzine.direct_gravity(p, m, e, g, _threads(threads))
    return acc, pot


def release_memory() -> None:
    """Free the memory benzine keeps between calls.

    A tree build and a force calculation give their large arrays (above
    4 MiB: the tree's cells and particles, the walk's results) back to a
    pool when they finish, and the next call of about the same size takes
    them instead of fresh memory, which the kernel must zero first (about
    a tenth of a 10^6-particle call). The pool holds at most a few dozen
    arrays, about the memory of the largest recent calls; this frees them
    all. Results never depend on it.
    """
    _benzine.release_memory()
