"""Analysis of particle sets: friends-of-friends groups and the matter
power spectrum."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _benzine
from ._convert import as_rows3, as_values, integer, real
from ._errors import ParameterError
from ._gravity import _threads

__all__ = ["fof", "power_spectrum"]


def _box(box: float) -> float:
    b = real("box", box)
    if not (math.isfinite(b) and b > 0.0):
        raise ParameterError(
            f"parameter box = {b} is out of range: the box side must be "
            "positive and finite"
        )
    return b


def fof(
    pos: ArrayLike,
    box: float,
    linking_length: float = 0.2,
    min_members: int = 20,
    *,
    periodic: bool = True,
    threads: int | None = None,
) -> NDArray[np.int64]:
    """Friends-of-friends groups (Davis et al. 1985): particles closer
    than ``linking_length * d`` are friends, groups are the classes of the
    transitive closure.

    Parameters
    ----------
    pos : array_like, shape (N, 3)
        Positions, in the unit of ``box`` (wrapped into ``[0, box)`` when
        periodic).
    box : float
        Side of the cubic box. The mean interparticle spacing is
        ``d = box / N**(1/3)``.
    linking_length : float
        The linking length **as a fraction of the mean interparticle
        spacing** ``d`` (issue 13: "0.2 of the mean spacing"), not a
        length: 0.2 (default) links particles closer than ``0.2 d``. Must
        be positive, and ``linking_length * d`` below ``box / 2``.
    min_members : int
        The least particle count of a reported group (default 20; >= 1).
    periodic : bool
        Minimum-image distances in the periodic box (default True); with
        False, ``box`` only sets ``d`` and the boundaries are open.
    threads : int or None
        Threads; None uses every core. The result does not depend on it.

    Returns
    -------
    group : ndarray, shape (N,), int64
        Each particle's group id, or -1 if its class has fewer than
        ``min_members`` particles. Ids are 0, 1, ... by decreasing group
        size, ties by the group's smallest particle index.

    Errors: :class:`InputError` for NaN or infinite positions (naming the
    particle) and wrong shapes; :class:`ParameterError` for a non-positive
    box, a non-positive linking length or ``min_members`` below 1.
    """
    p = as_rows3("pos", pos)
    b = _box(box)
    ll = real("linking_length", linking_length)
    if not (math.isfinite(ll) and ll > 0.0):
        raise ParameterError(
            f"parameter linking_length = {ll} is out of range: it must be a "
            "positive fraction of the mean interparticle spacing"
        )
    k = integer("min_members", min_members)
    return _benzine.fof(p, b, ll, k, bool(periodic), _threads(threads))


def power_spectrum(
    pos: ArrayLike,
    mass: ArrayLike,
    box: float,
    n_grid: int,
    *,
    interlace: bool = False,
    threads: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.uint64]]:
    """The power spectrum of the mass in a periodic cube: cloud-in-cell
    assignment on an ``n_grid**3`` grid, an FFT, the CIC window
    ``W(k) = prod_i sinc^2(k_i H / 2)`` (``H = box / n_grid``, ``sinc(x) =
    sin(x) / x``) divided out as ``|delta_k|^2 / W^2``, and shells of width
    ``k_f = 2 pi / box`` centred on ``j k_f``, ``j = 1 .. n_grid / 2``.

    Parameters
    ----------
    pos : array_like, shape (N, 3)
        Positions, in the unit of ``box`` (wrapped into ``[0, box)``).
    mass : array_like, shape (N,)
        Masses (any unit; only ratios matter); each must be positive.
    box : float
        Side of the periodic cube, e.g. Mpc/h.
    n_grid : int
        Grid cells per axis, 2 to 1024.
    interlace : bool
        Interlace (Sefusatti et al. 2016): a second CIC grid of the
        particles moved by ``-H/2`` along every axis, its modes multiplied
        by ``exp(-i pi (m_x + m_y + m_z) / n_grid)`` (``m`` from ``-n/2 + 1``
        to ``n/2`` per axis) and averaged with the first grid's before the
        window is divided out. It cancels the aliased images of odd index
        sum, the largest near the Nyquist wavenumber: for Poisson points
        the excess over the shot noise from ``k_N / 2`` to ``k_N`` falls
        from 11 % to 0.6 % (docs/analysis.md). Twice the assignment and
        FFT. Default False (the plain estimator above); ``benzine
        analyse`` and runs' ``[analysis]`` interlace by default.
    threads : int or None
        Threads; None uses every core. The result does not depend on it,
        bit for bit.

    Returns
    -------
    k : ndarray, float64
        Mean ``|k|`` of each shell's modes, in inverse units of ``box``
        (h/Mpc for ``box`` in Mpc/h).
    P : ndarray, float64
        Mean power of the shell's modes, in units of ``box`` cubed
        ((Mpc/h)^3). The Poisson shot noise ``box**3 * sum(m**2) /
        sum(m)**2`` (``box**3 / N`` for equal masses) is **not**
        subtracted, and aliasing is not corrected (it raises ``P`` towards
        the Nyquist wavenumber ``pi n_grid / box``) beyond what
        ``interlace`` removes.
    n_modes : ndarray, uint64
        Modes in each shell, ``k`` and ``-k`` counted apart. Empty shells
        are left out.

    Errors: :class:`InputError` for NaN positions, non-positive masses,
    wrong shapes; :class:`ParameterError` for a non-positive box or
    ``n_grid`` outside 2 to 1024.
    """
    p = as_rows3("pos", pos)
    m = as_values("mass", mass, p.shape[0])
    b = _box(box)
    n = integer("n_grid", n_grid)
    if not isinstance(interlace, (bool, np.bool_)):
        raise ParameterError(f"parameter interlace = {interlace!r} must be True or False")
    k, pk, n_modes, _shot = _benzine.power_spectrum(
        p, m, b, n, _threads(threads), bool(interlace)
    )
    return k, pk, n_modes
