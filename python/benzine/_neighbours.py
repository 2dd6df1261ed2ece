"""Smoothing lengths and kernel densities: GASOLINE's ``smooth``."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _benzine
from ._convert import as_rows3, as_values, integer, real
from ._errors import ParameterError
from ._gravity import _threads

__all__ = ["neighbours"]


def neighbours(
    pos: ArrayLike,
    mass: ArrayLike,
    *,
    n_smooth: int = 32,
    box: float | None = None,
    threads: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each particle's smoothing length and kernel density from its
    ``n_smooth`` nearest neighbours, as GASOLINE's ``smooth`` computes them
    (and as benzine's DensityStep uses them for dark matter).

    Parameters
    ----------
    pos : array_like, shape (N, 3)
        Positions, code length.
    mass : array_like, shape (N,)
        Masses, code mass units; each must be positive.
    n_smooth : int
        Neighbours per particle, the particle itself included (GASOLINE's
        ``nSmooth``); 2 to N.
    box : float or None
        Side ``L`` of a periodic cube (minimum-image distances; every
        particle's ``n_smooth`` neighbours must lie within ``L / 2``), or
        None (default) for vacuum boundaries.
    threads : int or None
        Threads of the computation; None uses every core. The results do
        not depend on it, bit for bit.

    Returns
    -------
    h : ndarray, shape (N,), float64
        Smoothing length, code length: the kernel's support ``2 h`` reaches
        the ``n_smooth``-th nearest neighbour.
    rho : ndarray, shape (N,), float64
        ``sum_j m_j W(r_ij, h_i)`` over the ``n_smooth`` neighbours, the
        particle's own term included, with the cubic-spline (M4) kernel
        ``W = 1 / (pi h^3) (1 - 3/2 q^2 + 3/4 q^3)`` for ``q = r / h < 1``
        and ``1 / (4 pi h^3) (2 - q)^3`` for ``1 <= q < 2``. On randomly
        placed particles the own term biases the mean high by
        ``32 / (3 (n_smooth - 2))`` (36 percent at 32).

    Both are in the input order. Ties in distance are broken by input
    index.

    Errors: :class:`InputError` for wrong shapes and dtypes, NaN or
    infinite positions and non-positive masses, naming the particle;
    :class:`ParameterError` for options out of range, or for a particle
    whose neighbours cannot fit in half the periodic box.
    """
    p = as_rows3("pos", pos)
    m = as_values("mass", mass, p.shape[0])
    k = integer("n_smooth", n_smooth)
    periodic = None if box is None else real("box", box)
    if periodic is not None and not (math.isfinite(periodic) and periodic > 0.0):
        raise ParameterError(
            f"option box = {periodic} is out of range: the periodic box side "
            "must be positive and finite"
        )
    h, rho = _benzine.neighbours(p, m, k, periodic, _threads(threads))
    return h, rho
