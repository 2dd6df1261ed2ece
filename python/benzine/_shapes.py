"""Non-cosmological initial conditions: the Hernquist sphere, a glass and
the SPH tests built on one (Evrard sphere, Sod tube, Sedov blast), over
the Rust crate ``benzine-ic`` (the same sets as ``benzine ic KIND``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _benzine
from ._convert import as_rows3, integer, real
from ._errors import ParameterError
from ._snapshot import Snapshot


def _count(name: str, x: Any, least: int = 1) -> int:
    v = integer(name, x)
    if v < least:
        raise ParameterError(f"option {name} = {v}: must be at least {least}")
    return v


def _seed(x: Any) -> int:
    s = integer("seed", x)
    if not 0 <= s < 2**64:
        raise ParameterError(f"option seed = {s} is out of range: must be in [0, 2**64)")
    return s


def _glass_arg(glass: ArrayLike | None) -> NDArray[np.float64] | None:
    return None if glass is None else as_rows3("glass", glass)


def hernquist(
    n: int,
    mass: float = 1.0,
    a: float = 1.0,
    *,
    mass_fraction: float = 0.99,
    eps: float = 0.0,
    seed: int = 0,
) -> Snapshot:
    """A Hernquist (1990) sphere of ``n`` equal-mass dark-matter particles
    in equilibrium (G = 1): radii from the inverse cumulative mass
    ``M r^2 / (r + a)^2``, isotropic velocities from Hernquist's closed-form
    distribution function by rejection.

    ``mass`` is the untruncated model's M, ``a`` its scale radius; the
    sphere keeps the fraction ``mass_fraction`` of the mass (truncation
    radius ``a sqrt(X) / (1 - sqrt(X))``: 199 a for 0.99), so the particles
    hold ``mass * mass_fraction``. The centre-of-mass velocity is zero; the
    model's centre is the origin. The same ``seed`` gives the same
    particles on any machine and thread count.
    """
    return Snapshot(
        **_benzine.hernquist(
            _count("n", n), real("mass", mass), real("a", a),
            real("mass_fraction", mass_fraction), real("eps", eps), _seed(seed),
        )
    )


def glass(
    n: int = 4096, *, tiles: int = 1, seed: int = 0, n_smooth: int = 32
) -> tuple[Snapshot, NDArray[np.float64]]:
    """A glass: ``n`` random points relaxed in the periodic unit box
    [-0.5, 0.5)^3 by damped isothermal SPH pressure until the density
    scatter stops falling, copied ``tiles``^3 times into the same box.

    Returns the gas (mass 1 in all, at rest, rho 1, u 1) and the density
    scatter (SPH rho rms / mean with a fixed h of ``n_smooth``
    neighbours) after each relaxation step (the first: the random start).
    A 4096-particle glass reaches about 0.006 (GASOLINE's glass16, by the
    same measure: 0.0097).
    """
    d, scatter = _benzine.glass(
        _count("n", n), _count("tiles", tiles), _seed(seed), _count("n_smooth", n_smooth)
    )
    return Snapshot(**d), np.asarray(scatter, dtype=np.float64)


def evrard(
    n: int = 4096,
    *,
    tiles: int = 2,
    mass: float = 1.0,
    radius: float = 1.0,
    u: float = 0.05,
    eps: float = 0.01,
    seed: int = 0,
    glass: ArrayLike | None = None,
) -> Snapshot:
    """The Evrard (1988) sphere: gas at rest with ``rho ~ 1/r`` (M(r) = M
    (r/R)^2) and uniform ``u``, a glass of ``n`` particles (or the given
    unit-box positions ``glass``) tiled ``tiles``^3 times over the cube of
    side 2R, cut to the sphere and stretched ``r -> R (r/R)^(3/2)``. About
    ``pi/6 n tiles^3`` particles (17,000 by default).
    """
    return Snapshot(
        **_benzine.evrard(
            _count("n", n), _count("tiles", tiles), real("mass", mass),
            real("radius", radius), real("u", u), real("eps", eps), _seed(seed),
            _glass_arg(glass),
        )
    )


def sod(n: int = 344, *, seed: int = 0) -> Snapshot:
    """GASOLINE's Sod shock tube: the periodic box 30 x 2 x 2 (x in
    [-15, 15)), rho 1 and P 1 for x < 0, rho 0.25 and P 0.1795 for x > 0,
    gamma 1.4, equal particle masses: each unit cube of the left half holds
    a glass of ``n`` particles (344: GASOLINE's resolution, 25,800 in all),
    of the right half one of ``n / 4``. The interfaces are sharp.
    """
    return Snapshot(**_benzine.sod(_count("n", n, 256), _seed(seed)))


def sedov(
    n: int = 4096,
    *,
    tiles: int = 2,
    energy: float = 1.0,
    n_heated: int = 32,
    seed: int = 0,
    glass: ArrayLike | None = None,
) -> Snapshot:
    """A Sedov-Taylor blast in the periodic unit box: ``tiles``^3 copies of
    a glass of ``n`` particles (or the given ``glass``), rho 1, P 1e-5,
    gamma 5/3, ``energy`` added to the ``n_heated`` particles nearest the
    centre with M4-kernel weights.
    """
    return Snapshot(
        **_benzine.sedov(
            _count("n", n), _count("tiles", tiles), real("energy", energy),
            _count("n_heated", n_heated), _seed(seed), _glass_arg(glass),
        )
    )
