"""SPH densities on numpy arrays: GASOLINE's symmetric density."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _benzine
from ._convert import as_rows3, as_values, integer, real
from ._errors import ParameterError
from ._gravity import _threads

__all__ = ["sph_density"]


def _box(
    box: float | Sequence[float] | NDArray[np.floating] | None,
) -> tuple[float, float, float] | None:
    """The periodic box's three sides, or None."""
    if box is None:
        return None
    if isinstance(box, np.ndarray) and box.ndim == 0:
        box = box.item()
    if isinstance(box, (Sequence, np.ndarray)) and not isinstance(box, str):
        sides = list(box)
        if len(sides) != 3:
            raise ParameterError(
                f"option box = {box!r} is out of range: a periodic box is one side "
                "(a cube) or three sides (x, y, z)"
            )
        values = [real(f"box[{k}]", s) for k, s in enumerate(sides)]
    else:
        values = [real("box", box)] * 3
    for s in values:
        if not (math.isfinite(s) and s > 0.0):
            raise ParameterError(
                f"option box = {box!r} is out of range: the periodic box's sides "
                "must be positive and finite"
            )
    return (values[0], values[1], values[2])


def sph_density(
    pos: ArrayLike,
    mass: ArrayLike,
    *,
    n_smooth: int = 64,
    box: float | Sequence[float] | NDArray[np.floating] | None = None,
    kernel: Literal["m4", "wendland_c2", "wendland_c4"] = "m4",
    density_form: Literal["symmetric", "gather"] = "symmetric",
    threads: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """GASOLINE's symmetric SPH density and smoothing length of every
    particle, all of them gas: the density benzine's SPH runs use
    (``benzine_sph::sph_density``, the density of the ``[gas]`` force
    calculation before any floor on ``h``).

    Parameters
    ----------
    pos : array_like, shape (N, 3)
        Positions, code length (comoving in cosmological runs: the result
        is then in the same frame).
    mass : array_like, shape (N,)
        Masses, code mass; each must be positive.
    n_smooth : int
        Neighbours per smoothing sphere, the particle itself included
        (GASOLINE's ``nSmooth``, default 64); 2 to N.
    box : float, sequence of 3 floats, or None
        A periodic box: one side ``L`` (a cube) or the sides ``(Lx, Ly,
        Lz)`` of a rectangular box (GASOLINE's ``dxPeriod``, ``dyPeriod``,
        ``dzPeriod``; the Sod tube's is ``(30, 2, 2)``), with the minimum
        image of every pair; positions may lie in any periodic image. Every
        kernel support ``2 h`` must be below half the shortest side. None
        (default): vacuum boundaries.
    kernel : "m4", "wendland_c2" or "wendland_c4"
        The smoothing kernel ``W(r, h)``, of support ``2 h``, normalised in
        3-d: the M4 cubic spline (default; ``q = r / h``, ``W = 1/(pi h^3)
        (1 - 3/2 q^2 + 3/4 q^3)`` for ``q < 1``, ``1/(4 pi h^3) (2 - q)^3``
        for ``1 <= q < 2``), or Wendland's C2 or C4 function in Dehnen &
        Aly's (2012) form with support ``H = 2 h`` and ``u = r / H``:
        ``21/(2 pi H^3) (1 - u)^4 (1 + 4 u)`` and ``495/(32 pi H^3)
        (1 - u)^6 (1 + 6 u + 35/3 u^2)`` (C4 is GASOLINE2's default).
    density_form : "symmetric" or "gather"
        How ``rho`` is summed (the ``[gas] density_form`` parameter):
        GASOLINE's symmetric rule (default, below), or ChaNGa's gather
        density ``rho_i = sum_j m_j W(r_ij, h_i)`` over ``i``'s own
        ``n_smooth`` neighbours, with the self term ``m_i W(0, h_i)``
        lowered by Dehnen & Aly's (2012) fraction for the Wendland kernels
        (``0.0294 (n/100)^-0.977`` for C2, ``0.01342 (n/100)^-1.579`` for
        C4, ``n = n_smooth``; none for M4): the density of ChaNGa's
        Wendland build.
    threads : int or None
        Threads of the computation; None uses every core. The results do
        not depend on it, bit for bit.

    Returns
    -------
    rho : ndarray, shape (N,), float64
        Density, code mass / length^3, by default by GASOLINE's symmetric
        rule (``density_form="gather"``: as described above): each
        pair contributes with both particles' kernels, half each,

            ``rho_i = 1/2 sum_j m_j [W(r_ij, h_i) + W(r_ij, h_j)]``

        over every ``j`` (``i`` itself included) with ``r_ij < 2 max(h_i,
        h_j)``; that is, over ``i``'s ``n_smooth`` neighbours and the
        particles that have ``i`` among theirs.
    h : ndarray, shape (N,), float64
        Smoothing length, code length: half the distance to the
        ``n_smooth``-th nearest neighbour, the particle itself counted
        (so ``2 h``, the kernel's support, reaches it).

    Both are in the input order. Ties in distance are broken by input
    index. ``benzine.neighbours`` computes the one-sided gather density
    ``sum_j m_j W(r_ij, h_i)`` instead (GASOLINE's ``smooth`` for dark
    matter), which differs from this one by several percent.

    Errors: :class:`InputError` for wrong shapes and dtypes, NaN or
    infinite positions and non-positive masses, naming the particle;
    :class:`ParameterError` for options out of range (``n_smooth`` below
    2 or above N, an unknown ``kernel``, a bad ``box``), or for a particle
    whose neighbours do not fit in half the periodic box.

    >>> import numpy as np, benzine
    >>> g = (np.arange(8) + 0.5) / 8
    >>> pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    >>> rho, h = benzine.sph_density(pos, np.full(512, 1 / 512), n_smooth=32, box=1.0)
    >>> bool(abs(rho.mean() - 1) < 0.05)
    True
    """
    p = as_rows3("pos", pos)
    m = as_values("mass", mass, p.shape[0])
    k = integer("n_smooth", n_smooth)
    if not isinstance(kernel, str):
        raise ParameterError(
            f'option kernel = {kernel!r} must be a name: "m4", "wendland_c2" '
            'or "wendland_c4"'
        )
    if not isinstance(density_form, str):
        raise ParameterError(
            f'option density_form = {density_form!r} must be a name: "symmetric" '
            'or "gather"'
        )
    rho, h = _benzine.sph_density(
        p, m, k, _box(box), kernel, density_form, _threads(threads)
    )
    return rho, h
