"""Cosmological initial conditions, the linear power spectrum and growth."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _benzine
from ._convert import integer, real
from ._errors import ParameterError
from ._snapshot import Snapshot, _snapshot

__all__ = ["CosmologicalBox", "cosmological_ic", "linear_power", "growth_factor"]

F64 = NDArray[np.float64]


@dataclass
class CosmologicalBox:
    """A periodic cosmological box in physical units.

    ``pos`` are comoving positions in Mpc/h, in ``[0, box)``; ``vel`` are
    peculiar velocities ``a dx/dt`` in km/s; ``mass`` in Msun/h. Use
    :meth:`to_code_units` for a :class:`Simulation` or a Tipsy file of a
    comoving run.
    """

    a: float
    """Expansion factor at the start, ``1 / (1 + z_start)``."""
    box: float
    """Comoving box side, Mpc/h."""
    pos: F64
    """Comoving positions, shape (N, 3), Mpc/h, in [0, box)."""
    vel: F64
    """Peculiar velocities, shape (N, 3), km/s."""
    mass: F64
    """Masses, shape (N,), Msun/h."""
    u: F64
    """Gas specific internal energy, (km/s)^2 (zero for dark matter)."""
    kind: NDArray[np.uint8]
    """Kind codes (:data:`GAS` first, then :data:`DARK`)."""
    id: NDArray[np.uint64]
    """Ids 0..N in order."""
    eps: float
    """Comoving softening of every particle, Mpc/h."""
    units: dict[str, float]
    """The code unit system: ``length_unit_kpc`` and ``mass_unit_msun``
    (``run.*``), ``hubble0`` (``cosmology.hubble0``), ``velocity_km_s``,
    ``gas_const`` (``gas.gas_const``)."""
    params_toml: str
    """Parameters of a comoving ``benzine run`` from this box written as
    ``ic.tipsy`` (units, cosmology, periodic box)."""
    _code: dict[str, Any]

    def __len__(self) -> int:
        return int(self.pos.shape[0])

    def to_code_units(self) -> Snapshot:
        """The particles in benzine's code units for a comoving run
        (GASOLINE's box units: comoving box side 1, G = 1, critical density
        1, H0 = sqrt(8 pi / 3)): positions ``pos / box - 1/2`` in
        [-1/2, 1/2), velocities the coordinate velocity ``dx/dt`` (what
        Tipsy stores in comoving runs), masses summing to Omega_m, header
        time ``a``."""
        return _snapshot(dict(self._code))


def cosmological_ic(
    n_grid: int,
    box: float,
    z_start: float,
    seed: int = 1,
    sigma8: float = 0.81,
    n_s: float = 0.965,
    omega_m: float = 0.31,
    omega_lambda: float = 0.69,
    omega_b: float = 0.049,
    h: float = 0.68,
    lpt: int = 2,
    gas: bool = False,
    transfer_table: str | os.PathLike[str] | None = None,
    transfer_column: int = 1,
    transfer_kind: str = "t",
) -> CosmologicalBox:
    """A cosmological box: ``n_grid^3`` dark-matter particles (and as many
    gas particles with ``gas``, on a lattice offset by half a cell, mass
    fraction ``omega_b / omega_m``) displaced by Zel'dovich (``lpt=1``) or
    2LPT (``lpt=2``) from a Gaussian random field at ``z_start``.

    The linear spectrum is Eisenstein & Hu (1998) with baryons (or the
    table ``transfer_table``: k in h/Mpc in column 0, column
    ``transfer_column`` holding ``"t"`` T(k), ``"t_over_k2"`` CAMB's T/k^2,
    or ``"p"`` P(k)), index ``n_s``, normalised to ``sigma8`` today. A
    fixed ``seed`` gives the same field on any thread count, and the same
    Fourier modes at any ``n_grid`` for the modes both grids share.

    Conventions: ``box`` in Mpc/h; the result's ``pos`` are comoving Mpc/h
    in [0, box), ``vel`` peculiar velocities (``a dx/dt``) in km/s,
    ``mass`` in Msun/h. :meth:`CosmologicalBox.to_code_units` gives the
    particles for a run. Bad parameters raise :class:`ParameterError`, an
    unreadable table :class:`FileError`, a malformed one
    :class:`FormatError`, each naming the parameter or file.
    """
    n = integer("n_grid", n_grid)
    if n < 0:
        raise ParameterError(f"parameter n_grid = {n}: must be even and between 4 and 2048")
    s = integer("seed", seed)
    if not 0 <= s < 2**64:
        raise ParameterError(f"option seed = {s} is out of range: must be in [0, 2**64)")
    order = integer("lpt", lpt)
    if order not in (1, 2):
        raise ParameterError(f"parameter lpt = {order}: must be 1 (Zel'dovich) or 2")
    col = integer("transfer_column", transfer_column)
    if col < 0:
        raise ParameterError(f"parameter transfer_column = {col}: must be >= 1")
    d = _benzine.cosmological_ic(
        n,
        real("box", box),
        real("z_start", z_start),
        s,
        real("sigma8", sigma8),
        real("n_s", n_s),
        real("omega_m", omega_m),
        real("omega_lambda", omega_lambda),
        real("omega_b", omega_b),
        real("h", h),
        order,
        bool(gas),
        None if transfer_table is None else os.fspath(transfer_table),
        col,
        str(transfer_kind),
    )
    return CosmologicalBox(
        a=d["a"],
        box=d["box"],
        pos=d["pos"],
        vel=d["vel"],
        mass=d["mass"],
        u=d["u"],
        kind=d["kind"],
        id=d["id"],
        eps=d["eps"],
        units=dict(d["units"]),
        params_toml=d["params_toml"],
        _code=d["code"],
    )


def linear_power(
    k: ArrayLike,
    z: float = 0.0,
    sigma8: float = 0.81,
    n_s: float = 0.965,
    omega_m: float = 0.31,
    omega_lambda: float = 0.69,
    omega_b: float = 0.049,
    h: float = 0.68,
    t_cmb: float = 2.7255,
) -> F64:
    """The linear matter power spectrum P(k, z) in (Mpc/h)^3 at ``k`` in
    h/Mpc: Eisenstein & Hu (1998) with baryons, index ``n_s``, normalised
    to ``sigma8`` today (top hat of 8 Mpc/h), grown with D(a)."""
    karr = np.ascontiguousarray(np.atleast_1d(np.asarray(k, dtype=np.float64)))
    return _benzine.linear_power(
        karr, real("z", z), real("sigma8", sigma8), real("n_s", n_s),
        real("omega_m", omega_m), real("omega_lambda", omega_lambda),
        real("omega_b", omega_b), real("h", h), real("t_cmb", t_cmb),
    )


def growth_factor(
    a: ArrayLike, omega_m: float = 0.31, omega_lambda: float = 0.69
) -> tuple[F64, F64]:
    """The linear growth factor D(a), normalised to D(1) = 1 (Heath 1977's
    integral, exact for matter + curvature + Lambda), and the growth rate
    f = dln D / dln a, at expansion factors ``a`` in (0, 1]."""
    arr = np.ascontiguousarray(np.atleast_1d(np.asarray(a, dtype=np.float64)))
    return _benzine.growth_factor(arr, real("omega_m", omega_m), real("omega_lambda", omega_lambda))
