"""Particle sets as numpy arrays: Tipsy files and test distributions."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _benzine
from ._convert import as_kind_codes, as_rows3, as_values, integer, positive, real
from ._errors import ParameterError

__all__ = [
    "DARK",
    "GAS",
    "STAR",
    "Snapshot",
    "read_tipsy",
    "write_tipsy",
    "plummer",
]

DARK = 0
"""Kind code of dark-matter particles in :attr:`Snapshot.kind`."""
GAS = 1
"""Kind code of SPH gas particles."""
STAR = 2
"""Kind code of star particles."""

F64 = NDArray[np.float64]


@dataclass
class Snapshot:
    """A set of particles, one numpy array per field, every array indexed
    by particle alike.

    Units are code units; positions are comoving in cosmological runs,
    velocities the coordinate velocity dx/dt as Tipsy stores them. Fields
    can also be read as ``snap["pos"]``.
    """

    time: float
    """Header time: the expansion factor a in comoving runs, code time
    otherwise."""
    pos: F64
    """Positions, shape (N, 3), code length."""
    vel: F64
    """Velocities, shape (N, 3), code velocity."""
    mass: F64
    """Masses, shape (N,), code mass."""
    eps: F64
    """Plummer-equivalent gravitational softening, shape (N,), code length
    (kernel support 2 eps)."""
    pot: F64
    """Potential per unit mass as stored in the file (Tipsy ``phi``), shape
    (N,)."""
    id: NDArray[np.uint64]
    """Particle ids, shape (N,): Tipsy's iOrder (0..N in file order)."""
    kind: NDArray[np.uint8]
    """Kind codes, shape (N,): :data:`DARK`, :data:`GAS` or :data:`STAR`."""
    rho: F64 | None = None
    """Gas density, code mass / length^3 (zero for non-gas); None without
    gas."""
    u: F64 | None = None
    """Gas specific internal energy, code velocity^2 (zero for non-gas);
    None without gas. Converted from Tipsy's temperature T as
    ``u = T gas_const / ((gamma - 1) mu)`` (default ``u = 1.5 T``)."""
    h: F64 | None = None
    """Gas smoothing length (Tipsy ``hsmooth``), code length (zero for
    non-gas); None without gas."""
    metals: F64 | None = None
    """Metal mass fraction of gas and stars (zero for dark matter); None
    when there is neither."""
    tform: F64 | None = None
    """Stars' formation time, the file's time unit (zero for non-stars);
    None without stars."""
    endian: Literal["big", "little"] | None = None
    """Byte order of the file read; None if not read from a file."""

    def __len__(self) -> int:
        return int(self.pos.shape[0])

    def __getitem__(self, key: str) -> Any:
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)

    def keys(self) -> list[str]:
        """Names of the fields present (not None)."""
        return [f.name for f in fields(self) if getattr(self, f.name) is not None]

    def write_tipsy(self, path: str | os.PathLike[str], **options: Any) -> None:
        """Write to a Tipsy file: :func:`write_tipsy` with these arrays (the
        ids are not written: Tipsy has none)."""
        kwargs: dict[str, Any] = dict(options)
        kwargs.setdefault("endian", self.endian or "big")
        write_tipsy(
            path,
            self.pos,
            self.mass,
            vel=self.vel,
            eps=self.eps,
            pot=self.pot,
            kind=self.kind,
            time=self.time,
            rho=self.rho,
            u=self.u,
            h=self.h,
            metals=self.metals,
            tform=self.tform,
            **kwargs,
        )


def _snapshot(d: dict[str, Any]) -> Snapshot:
    return Snapshot(**d)


def read_tipsy(
    path: str | os.PathLike[str],
    *,
    gas_softening: float | None = None,
    gas_const: float = 1.0,
    mean_molecular_weight: float = 1.0,
    gamma: float = 5.0 / 3.0,
) -> Snapshot:
    """Read a Tipsy binary snapshot (standard big-endian or native
    little-endian, detected from the header).

    Particles come in file order (gas, dark, stars) with ids 0..N. Every
    value is checked (finite, masses positive, softening, hsmooth, metals
    and temperature not negative), as is the file's length against its
    header.

    Parameters
    ----------
    gas_softening : float or None
        Softening (code length) for every gas particle; None takes each
        gas particle's ``hsmooth``, where GASOLINE writes it.
    gas_const, mean_molecular_weight, gamma : float
        The conversion of gas temperature to internal energy,
        ``u = T gas_const / ((gamma - 1) mean_molecular_weight)``.

    Raises
    ------
    FileError
        The file cannot be opened or read (``errno``, ``filename`` set).
    FormatError
        The file is not a valid Tipsy file; the message names the particle,
        field and byte offset of a bad value.
    ParameterError
        An option out of range.
    """
    if gas_softening is not None:
        g = real("gas_softening", gas_softening)
        if not (math.isfinite(g) and g >= 0.0):
            raise ParameterError(
                f"option gas_softening = {g} is out of range: "
                "must be finite and not negative"
            )
        gas_softening = g
    d = _benzine.read_tipsy(
        os.fspath(path),
        gas_softening,
        positive("gas_const", gas_const),
        positive("mean_molecular_weight", mean_molecular_weight),
        real("gamma", gamma),
    )
    return _snapshot(d)


def write_tipsy(
    path: str | os.PathLike[str],
    pos: ArrayLike,
    mass: ArrayLike,
    *,
    vel: ArrayLike | None = None,
    eps: ArrayLike | None = None,
    pot: ArrayLike | None = None,
    kind: ArrayLike | None = None,
    time: float = 0.0,
    rho: ArrayLike | None = None,
    u: ArrayLike | None = None,
    h: ArrayLike | None = None,
    metals: ArrayLike | None = None,
    tform: ArrayLike | None = None,
    endian: Literal["big", "little"] = "big",
    gas_const: float = 1.0,
    mean_molecular_weight: float = 1.0,
    gamma: float = 5.0 / 3.0,
    gas_hsmooth: Literal["softening", "smoothing_length"] = "softening",
) -> None:
    """Write a Tipsy binary snapshot.

    Arrays are per particle, as in :class:`Snapshot`; those left None are
    zero (``kind``: all dark matter). Gas fields (``rho``, ``u``, ``h``,
    ``metals``) are read for gas particles only, ``metals`` and ``tform``
    for stars only. The file holds the gas, then the dark matter, then the
    stars, each group in input order. Values are stored as 32-bit floats
    (rounded to nearest); one that does not fit is an :class:`InputError`.

    Parameters
    ----------
    time : float
        Header time (expansion factor in comoving runs).
    endian : "big" or "little"
        Byte order: "big" is standard Tipsy, "little" the native variant.
    gas_const, mean_molecular_weight, gamma : float
        The conversion of ``u`` back to Tipsy's temperature.
    gas_hsmooth : "softening" or "smoothing_length"
        What goes into the gas ``hsmooth`` field: the softening ``eps`` (as
        GASOLINE writes it, and as :func:`read_tipsy` reads it back), or
        ``h``.

    The file appears under its name only once complete (written to a
    temporary name, then renamed). Errors: :class:`InputError` for bad
    arrays (naming the particle and field), :class:`FileError` when the
    file cannot be written, :class:`ParameterError` for options.
    """
    p = as_rows3("pos", pos)
    n = p.shape[0]

    def values(name: str, x: ArrayLike | None) -> F64:
        return np.zeros(n) if x is None else as_values(name, x, n)

    def optional(name: str, x: ArrayLike | None) -> F64 | None:
        return None if x is None else as_values(name, x, n)

    if endian not in ("big", "little"):
        raise ParameterError(
            f'option endian = {endian!r} is out of range: must be "big" or "little"'
        )
    if gas_hsmooth not in ("softening", "smoothing_length"):
        raise ParameterError(
            f"option gas_hsmooth = {gas_hsmooth!r} is out of range: must be "
            '"softening" or "smoothing_length"'
        )
    t = real("time", time)
    _benzine.write_tipsy(
        os.fspath(path),
        t,
        p,
        np.zeros((n, 3)) if vel is None else as_rows3("vel", vel, n),
        as_values("mass", mass, n),
        values("eps", eps),
        values("pot", pot),
        np.zeros(n, dtype=np.uint8) if kind is None else as_kind_codes(kind, n),
        optional("rho", rho),
        optional("u", u),
        optional("h", h),
        optional("metals", metals),
        optional("tform", tform),
        endian,
        positive("gas_const", gas_const),
        positive("mean_molecular_weight", mean_molecular_weight),
        real("gamma", gamma),
        gas_hsmooth,
    )


def plummer(
    n: int, mass: float = 1.0, a: float = 1.0, eps: float = 0.0, seed: int = 0
) -> Snapshot:
    """A Plummer (1911) sphere of ``n`` equal-mass dark-matter particles in
    virial equilibrium (G = 1), sampled as Aarseth, Henon & Wielen (1974).

    ``mass`` is the total mass, ``a`` the scale radius (code length),
    ``eps`` every particle's softening; radii beyond ``10 a`` are
    resampled, so the sphere holds the Plummer profile truncated there
    (a fraction ``(100/101)^(3/2)`` of the untruncated mass lies inside
    10 a). The centre of mass and its velocity are at the origin. The same
    ``seed`` gives the same particles on every machine.
    """
    count = integer("n", n)
    s = integer("seed", seed)
    if not 0 <= s < 2**64:
        raise ParameterError(
            f"option seed = {s} is out of range: must be in [0, 2**64)"
        )
    return _snapshot(
        _benzine.plummer(
            count, positive("mass", mass), positive("a", a), real("eps", eps), s
        )
    )

