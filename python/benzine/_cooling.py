"""Radiative cooling of primordial gas in ionisation equilibrium
(``benzine_sph::cooling``), on numpy arrays, cgs throughout."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _benzine
from ._convert import as_float64, real
from ._errors import ParameterError
from ._gravity import _threads

__all__ = ["cooling_equilibrium", "equilibrium_temperature"]

Uvb = Literal["hm2012", "fg2011"] | None


def _uvb(uvb: object) -> str | None:
    if uvb is None or uvb in ("hm2012", "fg2011"):
        return uvb
    raise ParameterError(
        f'option uvb = {uvb!r} is out of range: must be "hm2012", "fg2011" or None'
    )


def cooling_equilibrium(
    n_h: ArrayLike,
    temperature: ArrayLike,
    redshift: float = 0.0,
    uvb: Uvb = "hm2012",
    *,
    metallicity: float = 0.0,
    threads: int | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Primordial H/He gas (hydrogen mass fraction 0.76) in ionisation
    equilibrium at hydrogen density ``n_h`` (cm^-3) and ``temperature``
    (K), broadcast together, at ``redshift`` in the UV background ``uvb``
    (``"hm2012"``: Haardt & Madau 2012, the default; ``"fg2011"``:
    Faucher-Giguere et al. 2009/2011; None: none). With ``metallicity``
    (metal mass fraction Z, default 0) the Cloudy metal lines cool and
    heat it, scaled with Z / 0.01295 (Grackle's solar value); not with
    ``"fg2011"``, which has no Cloudy table.

    Returns a dict of arrays of the broadcast shape: ``cooling_time``
    (s; u / (-du/dt), positive when the gas cools, negative when heated),
    ``net_rate`` (cooling minus heating per n_H^2, erg cm^3/s),
    ``cooling`` and ``heating`` (per n_H^2, erg cm^3/s), ``du_dt``
    (erg/g/s), ``u`` (erg/g), ``x_HI``, ``x_HII`` (per n_H), ``x_HeI``,
    ``x_HeII``, ``x_HeIII`` (per n_He), ``x_e`` (n_e / n_H) and ``mu``.

    Raises :class:`InputError` for n_H <= 0, T outside 1..1e9 K or NaN,
    :class:`ParameterError` for a redshift outside the background's table,
    :class:`InputError` for a metallicity outside 0..1.
    """
    n, t = np.broadcast_arrays(as_float64("n_h", n_h), as_float64("temperature", temperature))
    shape = n.shape
    out = _benzine.cooling_equilibrium(
        np.ascontiguousarray(n.ravel()),
        np.ascontiguousarray(t.ravel()),
        real("redshift", redshift),
        _uvb(uvb),
        real("metallicity", metallicity),
        _threads(threads),
    )
    return {k: v.reshape(shape) for k, v in out.items()}


def equilibrium_temperature(
    n_h: ArrayLike,
    redshift: float = 0.0,
    uvb: Uvb = "hm2012",
    *,
    t_lo: float = 1e3,
    t_hi: float = 1e6,
    threads: int | None = None,
) -> NDArray[np.float64]:
    """The temperature (K) at which photoheating by ``uvb`` balances
    cooling for gas in ionisation equilibrium at hydrogen density ``n_h``
    (cm^-3) and ``redshift``, searched between ``t_lo`` and ``t_hi`` (K).
    Raises :class:`BenzineError` when the net rate does not change sign
    there (e.g. without a background)."""
    n = as_float64("n_h", n_h)
    out = _benzine.equilibrium_temperature(
        np.ascontiguousarray(n.ravel()),
        real("redshift", redshift),
        _uvb(uvb),
        real("t_lo", t_lo),
        real("t_hi", t_hi),
        _threads(threads),
    )
    return out.reshape(n.shape)
