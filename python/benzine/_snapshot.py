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
from ._errors import BenzineError, ParameterError

__all__ = [
    "DARK",
    "GAS",
    "STAR",
    "Snapshot",
    "read_tipsy",
    "write_tipsy",
    "read_snapshot",
    "write_snapshot",
    "yt_unit_base",
    "HDF5_ENABLED",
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
    """Byte order of the Tipsy file read; None if not read from a Tipsy
    file."""
    header: dict[str, Any] | None = None
    """What an HDF5 snapshot's header holds beyond ``time``: ``comoving``
    (bool), ``box_size`` (code length, 0 for open boundaries), ``omega0``,
    ``omega_lambda``, ``hubble_param`` (h, 0 when unknown), ``units``
    (``(mass_g, length_cm, time_s)``, the code units in cgs, or None) and
    ``parameters`` (the run's parameters, ``(name, value)`` strings); None
    if not read from an HDF5 file. :func:`write_snapshot` takes its
    defaults from here."""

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



HDF5_ENABLED: bool = bool(_benzine.HDF5)
"""Whether this build of benzine reads and writes HDF5 snapshots (the
Python package built with the cargo feature ``hdf5``)."""

_HDF5_HOW = (
    "this benzine was built without HDF5 support; rebuild it with the cargo "
    "feature hdf5 (needs the system HDF5 library, Debian: libhdf5-dev; with "
    "both serial and MPI HDF5 installed, also set "
    "HDF5_DIR=/usr/lib/x86_64-linux-gnu/hdf5/serial):\n"
    '    MATURIN_PEP517_ARGS="--features hdf5" pip install ./python'
)


def _need_hdf5(path: str | os.PathLike[str]) -> None:
    if not HDF5_ENABLED:
        raise BenzineError(f"{os.fspath(path)}: {_HDF5_HOW}")


def _hdf5_name(path: str | os.PathLike[str]) -> bool:
    return os.fspath(path).lower().endswith((".hdf5", ".h5"))


def read_snapshot(path: str | os.PathLike[str], **tipsy_options: Any) -> Snapshot:
    """Read a snapshot, Tipsy or HDF5, told apart by the file's first bytes
    (the HDF5 signature, at byte 0 or a user-block offset), as the
    ``benzine`` command does.

    HDF5: a benzine snapshot (GADGET/SWIFT layout, float64 code units),
    read bit for bit as written, in file order (gas, dark, stars) with the
    file's ids; :attr:`Snapshot.header` holds the rest of the header and
    the unit system. A multi-file set ``NAME.0.hdf5 ... NAME.{N-1}.hdf5``
    (``run.snapshot_files = "per_rank"``) is read whole, given any of its
    files or the base name ``NAME.hdf5``, each kind in id order, as the
    one-file snapshot of the same particles. Tipsy: :func:`read_tipsy`
    with ``tipsy_options``.

    Raises
    ------
    BenzineError
        An HDF5 file, and this benzine was built without HDF5 (the message
        says how to build it with).
    FileError, FormatError
        As :func:`read_tipsy`; for HDF5 the message names the group,
        dataset or attribute at fault.
    """
    if not _benzine.is_hdf5(os.fspath(path)):
        return read_tipsy(path, **tipsy_options)
    if tipsy_options:
        raise ParameterError(
            f"{os.fspath(path)} is an HDF5 snapshot: the options "
            f"{sorted(tipsy_options)} are Tipsy's"
        )
    _need_hdf5(path)
    d = _benzine.read_hdf5(os.fspath(path))
    h = d["header"]
    h["parameters"] = [tuple(kv) for kv in h["parameters"]]
    return _snapshot(d)


def write_snapshot(
    path: str | os.PathLike[str],
    snap: Snapshot,
    format: Literal["tipsy", "hdf5"] | None = None,
    *,
    comoving: bool | None = None,
    box_size: float | None = None,
    omega0: float | None = None,
    omega_lambda: float | None = None,
    hubble_param: float | None = None,
    mass_unit_msun: float | None = None,
    length_unit_kpc: float | None = None,
    compression: int = 4,
    parameters: dict[str, Any] | None = None,
    gas_const: float = 1.0,
    mean_molecular_weight: float = 1.0,
    gamma: float = 5.0 / 3.0,
    **tipsy_options: Any,
) -> None:
    """Write ``snap`` as a Tipsy or an HDF5 snapshot.

    ``format`` None: HDF5 when ``path`` ends in ``.hdf5`` or ``.h5``,
    Tipsy otherwise. Tipsy: :func:`write_tipsy` with ``snap``'s arrays,
    ``gas_const``, ``mean_molecular_weight``, ``gamma`` and
    ``tipsy_options`` (``endian``, ``gas_hsmooth``).

    HDF5 (the layout of ``docs/io.md``): every value as float64 in code
    units exactly as ``snap`` holds it (ids as uint64), so
    ``read_snapshot`` gives back the same bits; per-dataset unit
    attributes as SWIFT and EAGLE write them, so h5py, yt
    (``yt.load(path, unit_base=benzine.yt_unit_base(path))``) and pynbody
    read physical values.

    Parameters
    ----------
    comoving, box_size, omega0, omega_lambda, hubble_param
        The header (``time`` is the expansion factor when ``comoving``);
        None takes ``snap.header``'s value, else False, 0 (open), 0, 0 and
        0 (h unknown).
    mass_unit_msun, length_unit_kpc : float or None
        The code units, GASOLINE's ``dMsolUnit`` and ``dKpcUnit`` (G = 1
        fixes the time unit), for the unit attributes; both None take
        ``snap.header["units"]``, and without that the file has no unit
        system (exponents only, no conversion factors).
    compression : int
        gzip level of the chunked datasets, 1 to 9; 0 writes them
        contiguous and uncompressed.
    parameters : dict or None
        Written to ``/Parameters`` as strings (``str(value)``).
    gas_const, mean_molecular_weight, gamma : float
        For the gas ``Temperature`` dataset,
        ``T = u (gamma - 1) mu / gas_const``.

    The file appears under its name only once complete. Errors as
    :func:`write_tipsy`; :class:`BenzineError` for HDF5 in a build without
    it.
    """
    if format is None:
        format = "hdf5" if _hdf5_name(path) else "tipsy"
    if format not in ("tipsy", "hdf5"):
        raise ParameterError(
            f'option format = {format!r} is out of range: must be "tipsy" or "hdf5"'
        )
    if format == "tipsy":
        snap.write_tipsy(
            path,
            gas_const=gas_const,
            mean_molecular_weight=mean_molecular_weight,
            gamma=gamma,
            **tipsy_options,
        )
        return
    if tipsy_options:
        raise ParameterError(
            f"options {sorted(tipsy_options)} are Tipsy's, not HDF5's"
        )
    _need_hdf5(path)
    header = snap.header or {}

    def pick(name: str, given: Any, default: Any) -> Any:
        return given if given is not None else header.get(name, default)

    if (mass_unit_msun is None) != (length_unit_kpc is None):
        raise ParameterError(
            "options mass_unit_msun and length_unit_kpc go together: give both "
            "or neither"
        )
    units: tuple[float, float, float] | None
    if mass_unit_msun is not None and length_unit_kpc is not None:
        units = _benzine.gasoline_units(
            real("mass_unit_msun", mass_unit_msun),
            real("length_unit_kpc", length_unit_kpc),
        )
    else:
        units = header.get("units")
    if parameters is not None:
        params = [(str(k), str(v)) for k, v in parameters.items()]
    else:
        params = [(str(k), str(v)) for k, v in header.get("parameters", [])]
    n = len(snap)

    def opt(name: str) -> F64 | None:
        x = getattr(snap, name)
        return None if x is None else as_values(name, x, n)

    ids = np.ascontiguousarray(snap.id, dtype=np.uint64)
    if ids.shape != (n,):
        raise ParameterError(f"id has shape {ids.shape}, there are {n} particles")
    _benzine.write_hdf5(
        os.fspath(path),
        real("time", snap.time),
        as_rows3("pos", snap.pos),
        as_rows3("vel", snap.vel, n),
        as_values("mass", snap.mass, n),
        as_values("eps", snap.eps, n),
        as_values("pot", snap.pot, n),
        as_kind_codes(snap.kind, n),
        ids,
        opt("rho"),
        opt("u"),
        opt("h"),
        opt("metals"),
        opt("tform"),
        bool(pick("comoving", comoving, False)),
        real("box_size", pick("box_size", box_size, 0.0)),
        real("omega0", pick("omega0", omega0, 0.0)),
        real("omega_lambda", pick("omega_lambda", omega_lambda, 0.0)),
        real("hubble_param", pick("hubble_param", hubble_param, 0.0)),
        units,
        integer("compression", compression),
        positive("gas_const", gas_const),
        positive("mean_molecular_weight", mean_molecular_weight),
        real("gamma", gamma),
        params,
    )


def yt_unit_base(source: str | os.PathLike[str] | Snapshot) -> dict[str, Any]:
    """The ``unit_base`` with which yt's GADGET-HDF5 frontend reads a
    benzine HDF5 snapshot in physical units:
    ``yt.load(path, unit_base=benzine.yt_unit_base(path))``.

    yt gives a benzine snapshot to its GADGET-HDF5 frontend (its SWIFT
    frontend takes only files whose ``Code`` is ``"SWIFT"``), which reads
    no units from the file: without ``unit_base`` it assumes GADGET's
    (comoving kpc/h, 1e10 Msun/h, and velocities V with the peculiar
    velocity ``sqrt(a) V`` km/s). benzine stores code units and the
    coordinate velocity dx/dt, whose peculiar velocity is ``a dx/dt``;
    this ``unit_base`` says so. yt treats a file as cosmological when
    ``OmegaLambda`` is non-zero: then lengths are comoving (``cmcm``) and
    velocities ``cmcm/s`` (yt multiplies both by a); otherwise (a
    non-comoving run, or a comoving one with ``OmegaLambda = 0``, which yt
    reads at a = 1) the units are physical at the file's a. The specific
    internal energy is physical, code velocity squared.

    ``source``: a path (the snapshot is read) or a :class:`Snapshot` from
    :func:`read_snapshot`. An error if it declares no unit system.
    """
    snap = source if isinstance(source, Snapshot) else read_snapshot(source)
    h = snap.header
    name = "the snapshot" if isinstance(source, Snapshot) else os.fspath(source)
    if h is None or h.get("units") is None:
        raise BenzineError(
            f"{name} declares no unit system (write it with mass_unit_msun and "
            "length_unit_kpc, or run.mass_unit_msun and run.length_unit_kpc)"
        )
    mass_g, length_cm, time_s = h["units"]
    v = length_cm / time_s
    a = float(snap.time) if h["comoving"] else 1.0
    if h["comoving"] and h["omega_lambda"] != 0.0:
        length: tuple[float, str] = (length_cm, "cmcm")
        velocity: tuple[float, str] = (v, "cmcm/s")
    else:
        length = (a * length_cm, "cm")
        velocity = (a * v, "cm/s")
    return {
        "length": length,
        "velocity": velocity,
        "mass": (mass_g, "g"),
        "specific_energy": (v * v, "cm**2/s**2"),
    }
