"""Whole runs from Python: :class:`Simulation` over benzine's step driver.

A :class:`Simulation` is the ``benzine run`` command as an object: the
same driver (``benzine_integrate::Simulation``: hierarchical KDK leapfrog
on power-of-two rungs, tree gravity, GASOLINE's master loop) on one rank,
with the particles, energies and log readable as numpy arrays between
steps. The same parameters and particles give the same numbers as the
command, bit for bit, and the same files byte for byte.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import re
import sys
import time as _time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _benzine
from ._convert import as_float64, as_kind_codes, as_rows3, as_values, integer, real
from ._errors import InputError, ParameterError, ParameterWarning
from ._gravity import _threads
from ._snapshot import DARK, GAS, STAR, Snapshot

__all__ = ["LogRecord", "Simulation"]

F64 = NDArray[np.float64]
Params = Mapping[str, Mapping[str, Any]]


@dataclass(frozen=True)
class LogRecord:
    """The state of a run after one base step (or at its start): what
    ``benzine run`` logs. Code units; in comoving runs the energies are
    GASOLINE's comoving ones (``kinetic`` is ``T_c = 1/2 sum m p^2`` of
    the canonical momenta, ``potential`` is ``a U_c``, ``thermal`` is
    ``a^2 E_th``, ``cosmic`` the Layzer-Irvine integral), and ``total`` is
    the conserved combination in both frames."""

    step: int
    """Base steps completed."""
    time: float
    """Code time (cosmic time since the big bang in comoving runs)."""
    a: float
    """Expansion factor (1 in physical runs)."""
    redshift: float | None
    """``1/a - 1`` in comoving runs, None otherwise."""
    kinetic: float
    """Kinetic energy, ``1/2 sum m v^2``."""
    potential: float
    """Potential energy, ``1/2 sum m phi``."""
    thermal: float
    """Thermal energy of the gas, ``sum m u``."""
    cosmic: float
    """The Layzer-Irvine integral ``int U_c da`` (0 in physical runs)."""
    total: float
    """The conserved total: ``kinetic + potential + thermal - cosmic``."""
    thermal_from_work: float
    """The thermal energy (as ``thermal``) the gas would have if only its
    pressure and viscous forces heated it through the peculiar velocities:
    the start's plus their work since (0 without gas)."""
    total_from_work: float
    """``total`` with ``thermal_from_work`` in place of ``thermal``: with
    gas, the total the time integration alone should conserve (the Hubble
    flow's share of the viscous heating, the kernel-sum Hubble cooling and
    radiative cooling are left out)."""
    momentum: tuple[float, float, float]
    """Total momentum ``sum m v`` (canonical in comoving runs)."""
    angular_momentum: tuple[float, float, float]
    """Total angular momentum ``sum m x cross v`` about the origin."""
    rung_counts: tuple[int, ...]
    """Particles on each rung ``0..max_rung`` at the end of the step (rung
    r steps with ``dt / 2^r``)."""
    force_evaluations: int
    """Particle force evaluations in the step (active particles summed over
    force calculations)."""
    force_calculations: int
    """Force calculations (substeps) in the step."""
    wall: Mapping[str, float]
    """Wall-clock seconds of each phase of the step: kick, drift, domain,
    gravity, hydro, timestep, output, total."""

    @classmethod
    def _from_dict(cls, d: dict[str, Any]) -> LogRecord:
        m = d["momentum"]
        lm = d["angular_momentum"]
        return cls(
            step=int(d["step"]),
            time=float(d["time"]),
            a=float(d["a"]),
            redshift=None if d["redshift"] is None else float(d["redshift"]),
            kinetic=float(d["kinetic"]),
            potential=float(d["potential"]),
            thermal=float(d["thermal"]),
            cosmic=float(d["cosmic"]),
            total=float(d["total"]),
            thermal_from_work=float(d["thermal_from_work"]),
            total_from_work=float(d["total_from_work"]),
            momentum=(float(m[0]), float(m[1]), float(m[2])),
            angular_momentum=(float(lm[0]), float(lm[1]), float(lm[2])),
            rung_counts=tuple(int(c) for c in d["rung_counts"]),
            force_evaluations=int(d["force_evaluations"]),
            force_calculations=int(d["force_calculations"]),
            wall={str(k): float(v) for k, v in d["wall"].items()},
        )


# ---------------------------------------------------------------------------
# Parameters: a dict of tables as TOML text
# ---------------------------------------------------------------------------

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_key(key: object, where: str) -> str:
    if not isinstance(key, str):
        raise ParameterError(f"{where}: key {key!r} must be a string")
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_string(s: str) -> str:
    # JSON's escapes (\" \\ \n \t \uXXXX, ...) are TOML's; TOML also
    # forbids a raw DEL, which JSON leaves alone.
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_value(key: str, v: object) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        # repr is the shortest text that reads back to the same double.
        return repr(f)
    if isinstance(v, (str, os.PathLike)):
        return _toml_string(os.fspath(v) if isinstance(v, os.PathLike) else v)
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, Sequence):
        return "[" + ", ".join(_toml_value(key, x) for x in v) + "]"
    raise ParameterError(
        f"parameter {key} = {v!r}: a {type(v).__name__} is not a parameter value "
        "(use a bool, int, float, string, path or list)"
    )


def params_toml(params: Params) -> str:
    """A dict of parameter tables as the TOML text benzine reads.

    ``{"run": {"n_steps": 10, "dt": 0.01}, "gravity": {"theta": 0.7}}``
    becomes the tables ``[run]`` and ``[gravity]``. Values are bools,
    integers, floats (written exactly), strings or paths, and lists of
    those; a value of None leaves the parameter at its default. The keys
    are checked by the parser (unknown ones are errors that suggest the
    nearest key); ``benzine params --explain`` lists them all.
    """
    if not isinstance(params, Mapping):
        raise ParameterError(
            f"params must be a dict of tables such as {{'run': {{'n_steps': 10}}}}, "
            f"or a parameter file's path; got a {type(params).__name__}"
        )
    lines: list[str] = []
    for table, body in params.items():
        name = _toml_key(table, "params")
        if not isinstance(body, Mapping):
            raise ParameterError(
                f"params[{table!r}] = {body!r}: parameters are grouped in tables "
                "([run], [gravity], [cosmology], [gas]): write e.g. "
                f"{{'run': {{{table!r}: {body!r}}}}}"
            )
        lines.append(f"[{name}]")
        for key, value in body.items():
            k = _toml_key(key, f"params[{table!r}]")
            if value is None:
                continue
            lines.append(f"{k} = {_toml_value(f'{table}.{key}', value)}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# Particles
# ---------------------------------------------------------------------------

#: Keys a particle dict may have: the run's inputs, then fields the run
#: computes itself or does not use (accepted so that ``sim.particles`` or a
#: Snapshot's fields can be passed back, and ignored).
_INPUT_KEYS = ("pos", "vel", "mass", "eps", "id", "kind", "u", "rho", "h", "metals", "time")
_IGNORED_KEYS = (
    "pot", "acc", "rung", "tform", "endian",
    "pressure", "sound_speed", "du_dt", "temperature", "dt_gas",
)


def _as_ids(x: Any, n: int) -> NDArray[np.uint64]:
    a = np.asarray(x)
    if a.dtype.kind not in "iu":
        raise InputError(f"id has dtype {a.dtype}; expected integers")
    if a.shape != (n,):
        raise InputError(
            f"id must have shape ({n},), one value per particle, got {a.shape}"
        )
    if a.dtype.kind == "i":
        bad = np.flatnonzero(a < 0)
        if bad.size:
            i = int(bad[0])
            raise InputError(f"particle {i}: id = {a[i]} must not be negative")
    return np.require(a, dtype=np.uint64, requirements=["C", "A"])


def _particle_arrays(particles: Snapshot | Mapping[str, Any]) -> dict[str, Any]:
    """The arrays the extension reads, checked for shapes and dtypes."""
    if isinstance(particles, Snapshot):
        d: Mapping[str, Any] = {k: particles[k] for k in particles.keys()}
    elif isinstance(particles, Mapping):
        d = particles
        for k in d:
            if k not in _INPUT_KEYS and k not in _IGNORED_KEYS:
                raise InputError(
                    f"particles[{k!r}]: not a particle field (the fields are "
                    f"{', '.join(_INPUT_KEYS)})"
                )
    else:
        raise InputError(
            "particles must be a benzine.Snapshot or a dict of arrays "
            f"(pos, vel, mass, eps[, id, kind]); got a {type(particles).__name__}"
        )
    for k in ("pos", "mass"):
        if k not in d:
            raise InputError(f"particles has no {k!r} array")
    pos = as_rows3("pos", d["pos"])
    n = pos.shape[0]

    def optional(name: str) -> F64 | None:
        x = d.get(name)
        return None if x is None else as_values(name, x, n)

    vel = d.get("vel")
    eps = d.get("eps")
    e = np.zeros(n) if eps is None else as_float64("eps", eps)
    if e.ndim == 0:
        e = np.full(n, float(e))
    ids = d.get("id")
    kind = d.get("kind")
    return dict(
        pos=pos,
        vel=np.zeros((n, 3)) if vel is None else as_rows3("vel", vel, n),
        mass=as_values("mass", d["mass"], n),
        eps=as_values("eps", e, n),
        id=np.arange(n, dtype=np.uint64) if ids is None else _as_ids(ids, n),
        kind=np.zeros(n, dtype=np.uint8) if kind is None else as_kind_codes(kind, n),
        u=optional("u"),
        rho=optional("rho"),
        h=optional("h"),
        metals=optional("metals"),
        time=real("time", d.get("time", 0.0)),
    )


# ---------------------------------------------------------------------------
# Progress display
# ---------------------------------------------------------------------------


def _interactive() -> bool:
    """Whether stderr is a terminal or the run is in a notebook kernel."""
    err = sys.stderr
    try:
        tty = err is not None and err.isatty()
    except (AttributeError, ValueError):
        tty = False
    return tty or "ipykernel" in sys.modules


class _Progress:
    """A progress bar over base steps ``first..last``: tqdm's (the notebook
    widget in Jupyter) when tqdm is installed, else one line on stderr
    rewritten in place (at most ten times a second)."""

    def __init__(self, first: int, last: int, e0: float) -> None:
        self.first, self.last, self.e0 = first, last, e0
        self.t0 = _time.monotonic()
        self.shown = -1.0
        self.width = 0
        self.bar: Any = None
        try:
            tqdm_auto: Any = importlib.import_module("tqdm.auto")
        except ImportError:
            return
        self.bar = tqdm_auto.tqdm(
            total=last - first, unit="step", desc="benzine", leave=True
        )

    def _message(self, r: LogRecord) -> str:
        de = (r.total - self.e0) / abs(self.e0) if self.e0 != 0.0 else r.total - self.e0
        deepest = max((i for i, c in enumerate(r.rung_counts) if c > 0), default=0)
        z = "" if r.redshift is None else f" z {r.redshift:.3f}"
        return f"t {r.time:.4g}{z} dE/E {de:+.2e} max rung {deepest}"

    def update(self, r: LogRecord) -> None:
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(self._message(r), refresh=False)
            return
        now = _time.monotonic()
        if r.step < self.last and now - self.shown < 0.1:
            return
        self.shown = now
        done = r.step - self.first
        total = max(self.last - self.first, 1)
        elapsed = now - self.t0
        eta = elapsed / done * (total - done) if done > 0 else 0.0
        width = 24
        fill = int(width * done / total)
        bar = "=" * fill + (">" if fill < width else "") + " " * max(width - fill - 1, 0)
        line = (
            f"[{bar}] step {r.step}/{self.last} {self._message(r)} "
            f"{elapsed:.1f}s (eta {eta:.1f}s)"
        )
        # Pad over the end of a longer previous line.
        self.width = max(self.width, len(line))
        sys.stderr.write("\r" + line.ljust(self.width))
        sys.stderr.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.shown >= 0.0:
            sys.stderr.write("\n")
            sys.stderr.flush()


# ---------------------------------------------------------------------------
# The run
# ---------------------------------------------------------------------------


class Simulation:
    """A whole N-body run: benzine's step driver (``benzine run``) as an
    object, on one rank of the threads backend.

    Parameters
    ----------
    particles : Snapshot, dict of arrays, or None
        The initial conditions: a :class:`Snapshot` (from :func:`plummer`
        or :func:`read_tipsy`) or a dict with ``pos`` (N, 3) and ``mass``
        (N,) and optionally ``vel`` (N, 3; default 0), ``eps`` (a number or
        (N,); default 0), ``id`` (unique integers; default 0..N), ``kind``
        (default all :data:`DARK`), gas fields ``u`` (specific internal
        energy, positive for gas when ``gas.enabled``), ``rho``, ``h``,
        ``metals`` (read for the particles of kind :data:`GAS`) and the
        start ``time``. Velocities are dx/dt; ``time``
        (a Snapshot's header time) is the expansion factor in comoving
        runs and code time otherwise (default 0). None reads the Tipsy
        file the parameters name (``run.input``, GASOLINE ``achInFile``).
        The arrays are copied: later changes to them do not affect the run.
    params : dict of tables, path, or None
        A dict such as ``{"run": {"n_steps": 10, "dt": 0.01}, "gravity":
        {"theta": 0.7}}`` (the tables and keys of benzine's TOML parameter
        files; see :func:`params_toml`), or the path of a ``.toml`` or a
        GASOLINE ``.param`` file, read as ``benzine run`` reads it
        (relative paths in it taken from its folder). None: every default
        (``n_steps`` 0, ``dt`` 0.01, ``theta`` 0.7, EpsAccStep rungs with
        ``eta`` 0.1 down to rung 8).
    threads : int or None
        Threads of the computation; None uses ``run.threads`` of the
        parameters if positive, else every core. Results do not depend on
        it, bit for bit.
    output : bool or None
        Whether steps write the files the parameters ask for, as ``benzine
        run`` does: the snapshot ``{run.output}.%06d`` after every
        ``run.output_interval``-th base step and after step ``n_steps``,
        the checkpoint ``{run.output}.chk`` after every
        ``run.checkpoint_interval``-th. None (default): on when ``params``
        is a file, off otherwise.

    Time stepping, units and frames are the driver's: code units with
    ``gravity.g`` (default 1); positions comoving and velocities
    canonical momenta ``a^2 dx/dt`` internally in comoving runs, dx/dt
    at every boundary here (particle arrays and snapshots).

    Errors: :class:`ParameterError` for parameters (the message names
    the key, its value and the valid range), :class:`InputError` for bad
    particles (naming the particle and field: NaN, non-positive mass,
    negative softening, duplicate id), :class:`FileError` and
    :class:`FormatError` for files. Warnings about parameters benzine
    ignores (e.g. GASOLINE keys it does not implement) are issued as
    :class:`ParameterWarning`.

    Threads: computing methods release the GIL; while one runs, another
    Python thread using the same Simulation gets a ``RuntimeError``
    ("already borrowed") rather than a half-updated state.

    Multi-rank runs (``run.ranks`` > 1, MPI) are the command's; from
    Python the run is one rank, whatever ``run.ranks`` says (a warning
    says so), and then equals ``benzine run --ranks 1``.

    >>> import benzine
    >>> sim = benzine.Simulation(benzine.plummer(500, eps=0.05, seed=1),
    ...                          {"run": {"n_steps": 4, "dt": 1 / 16}})
    >>> sim.run(progress=False)
    >>> sim.step_number, len(sim.log["total"])
    (4, 5)
    """

    _core: _benzine.Simulation

    def __init__(
        self,
        particles: Snapshot | Mapping[str, Any] | None = None,
        params: Params | str | os.PathLike[str] | None = None,
        *,
        threads: int | None = None,
        output: bool | None = None,
    ) -> None:
        self._create(particles, params, threads, output)

    def _create(
        self,
        particles: Snapshot | Mapping[str, Any] | None,
        params: Params | str | os.PathLike[str] | None,
        threads: int | None,
        output: bool | None,
    ) -> None:
        text: str | None = None
        path: str | None = None
        if isinstance(params, (str, os.PathLike)):
            path = os.fspath(params)
        elif params is not None:
            text = params_toml(params)
        if output is None:
            output = path is not None
        arrays: dict[str, Any] = (
            {k: None for k in _INPUT_KEYS} | {"time": 0.0}
            if particles is None
            else _particle_arrays(particles)
        )
        core = _benzine.Simulation.create(
            text,
            path,
            arrays["pos"],
            arrays["vel"],
            arrays["mass"],
            arrays["eps"],
            arrays["id"],
            arrays["kind"],
            arrays["u"],
            arrays["rho"],
            arrays["h"],
            arrays["metals"],
            arrays["time"],
            _threads(threads),
            bool(output),
        )
        # The user's call is four frames up: _adopt, _create, then
        # __init__ or from_file.
        self._adopt(core, stacklevel=4)

    def _adopt(self, core: _benzine.Simulation, stacklevel: int) -> None:
        self._core = core
        for w in core.take_warnings():
            warnings.warn(w, ParameterWarning, stacklevel=stacklevel)
        if core.ranks > 1:
            warnings.warn(
                f"run.ranks = {core.ranks}: benzine.Simulation runs on one rank "
                "(multi-rank runs are the benzine command's)",
                ParameterWarning,
                stacklevel=stacklevel,
            )

    @classmethod
    def from_file(
        cls,
        path: str | os.PathLike[str],
        *,
        particles: Snapshot | Mapping[str, Any] | None = None,
        threads: int | None = None,
        output: bool = True,
    ) -> Simulation:
        """The run a parameter file describes (``.toml``, or GASOLINE
        ``.param``), as ``benzine run PATH`` would start it: the initial
        conditions are the file's ``run.input`` unless ``particles`` are
        given; files are written as the parameters say unless ``output``
        is False."""
        sim = cls.__new__(cls)
        sim._create(particles, path, threads, output)
        return sim

    @classmethod
    def restart(
        cls,
        path: str | os.PathLike[str],
        *,
        threads: int | None = None,
        output: bool = True,
    ) -> Simulation:
        """Continue the run saved in the checkpoint at ``path`` (written by
        :meth:`checkpoint` or by ``benzine run``), with the parameters saved
        in it. The continued run is bit for bit the one that did not stop.
        Its :attr:`log` starts with the record of the checkpoint's state.
        ``threads`` defaults to every core."""
        sim = cls.__new__(cls)
        sim._adopt(
            _benzine.Simulation.restart(os.fspath(path), _threads(threads), bool(output)),
            stacklevel=3,
        )
        return sim

    # -- stepping ---------------------------------------------------------

    def step(self) -> LogRecord:
        """Advance one base step ``dt`` (all its substeps on the rungs) and
        return its log record; the record is also appended to :attr:`log`.
        Writes the files due after it when output is on."""
        return LogRecord._from_dict(self._core.step())

    def run(
        self,
        until: int | None = None,
        *,
        until_time: float | None = None,
        progress: bool | None = None,
    ) -> None:
        """Take base steps until :attr:`step_number` equals ``until``.

        ``until`` is a base-step number, counted from the start of the run
        (not from now); the default is the parameters' ``run.n_steps``.
        Alternatively ``until_time`` (code time; cosmic time in comoving
        runs) runs the base steps needed to reach that time: the first step
        number whose time is at least ``until_time`` (within 1e-9 of a step,
        so that ``until_time = n * dt`` stops at step n). Running to a step
        already passed is an error; to the current one, nothing.

        ``progress``: a progress bar with the energy error and the deepest
        rung (tqdm's, also in notebooks, if tqdm is installed; else a line
        on stderr). None (default) shows it when stderr is a terminal or in
        a Jupyter kernel.

        Each base step runs with the GIL released. Ctrl-C stops the run at
        the end of the step in progress with ``KeyboardInterrupt``: the
        simulation is then at that step boundary, as after ``run(until=k)``
        with k the step reached (:attr:`step_number`, :attr:`log` and the
        files written agree), and can be continued with another ``run``,
        checkpointed, or inspected. No checkpoint is written by the
        interrupt itself.
        """
        now = self.step_number
        if until is not None and until_time is not None:
            raise ParameterError("give until (a step number) or until_time, not both")
        if until_time is not None:
            t = real("until_time", until_time)
            if not math.isfinite(t):
                raise ParameterError(f"option until_time = {t} must be finite")
            behind = (t - self.time) / self.dt
            if behind < -1e-9:
                raise ParameterError(
                    f"option until_time = {t} lies before the current time "
                    f"{self.time} (step {now})"
                )
            target = now + max(math.ceil(behind - 1e-9), 0)
        elif until is None:
            target = max(self.n_steps, now)
        else:
            if isinstance(until, (float, np.floating)):
                raise ParameterError(
                    f"option until = {until!r} is a base-step number (an int); "
                    "for a time use until_time="
                )
            target = integer("until", until)
            if target < now:
                raise ParameterError(
                    f"option until = {target} is out of range: the run is already "
                    f"at step {now}"
                )
        show = _interactive() if progress is None else bool(progress)
        if target == now:
            return
        bar = _Progress(now, target, self._core.log()["total"][0]) if show else None

        def after_step(d: dict[str, Any]) -> None:
            if bar is not None:
                bar.update(LogRecord._from_dict(d))

        try:
            self._core.run(target, after_step if bar is not None else None)
        finally:
            if bar is not None:
                bar.close()

    # -- state --------------------------------------------------------------

    @property
    def step_number(self) -> int:
        """Base steps done since the start of the run."""
        return self._core.step_number

    @property
    def time(self) -> float:
        """The time now, code units (cosmic time in comoving runs):
        ``t_start + dt * step_number`` exactly as the driver computes it."""
        return self._core.time

    @property
    def dt(self) -> float:
        """The base step, code time (derived from ``cosmology.redshift_final``
        when that is set)."""
        return self._core.dt

    @property
    def n_steps(self) -> int:
        """The parameters' ``run.n_steps``: where :meth:`run` stops by
        default."""
        return self._core.n_steps

    @property
    def a(self) -> float:
        """The expansion factor now (1 in physical runs)."""
        return self._core.expansion

    @property
    def comoving(self) -> bool:
        """Whether the run integrates in comoving coordinates
        (``cosmology.comoving``)."""
        return self._core.comoving

    @property
    def threads(self) -> int:
        """The number of threads the run computes on."""
        return self._core.threads

    @property
    def output(self) -> bool:
        """Whether steps write the snapshots and checkpoints the parameters
        ask for."""
        return self._core.output

    @property
    def written(self) -> list[Path]:
        """The files steps have written (snapshots and checkpoints), in
        order; not those of :meth:`write_snapshot` and :meth:`checkpoint`."""
        return [Path(p) for p in self._core.written()]

    @property
    def params(self) -> str:
        """The run's parameters as benzine TOML text (every key, defaults
        included); ``benzine params --explain`` describes them."""
        return self._core.params_toml()

    @property
    def log(self) -> dict[str, NDArray[Any]]:
        """The log so far, one entry per record: the starting state, then
        each base step (after :meth:`restart`, from the checkpoint's step).

        Keys (arrays of length n): ``step`` (uint64), ``time``, ``a``,
        ``redshift`` (NaN in physical runs), ``kinetic``, ``potential``,
        ``thermal``, ``cosmic``, ``total``, ``thermal_from_work``,
        ``total_from_work`` (see :class:`LogRecord`),
        ``momentum`` and ``angular_momentum`` (n, 3), ``rung_counts``
        (n, max_rung + 1; uint64), ``force_evaluations`` and
        ``force_calculations`` (uint64), and the wall-clock seconds
        ``wall_kick``, ``wall_drift``, ``wall_domain``, ``wall_gravity``,
        ``wall_hydro``, ``wall_timestep``, ``wall_output``, ``wall_total``.
        Fresh arrays on each access."""
        return self._core.log()

    @property
    def particles(self) -> dict[str, NDArray[Any]]:
        """Every particle, in id order, as a dict of fresh arrays (copies of
        the state at this step boundary).

        Keys: ``pos`` (N, 3; comoving in comoving runs), ``vel`` (N, 3;
        dx/dt), ``acc`` (N, 3; the last force calculation's acceleration:
        gravity, plus for gas the SPH pressure and viscous acceleration;
        comoving in comoving runs), ``mass``, ``eps`` (softening), ``pot``
        (potential per unit mass), ``id`` (uint64), ``kind`` (uint8 codes
        :data:`DARK`, :data:`GAS`, :data:`STAR`), ``rung`` (uint8: the
        particle steps with ``dt / 2^rung``), and when there is gas the
        fields of :attr:`gas` (zero for non-gas)."""
        return self._core.particles(None)

    @property
    def dark(self) -> dict[str, NDArray[Any]]:
        """The dark-matter particles, as :attr:`particles`."""
        return self._core.particles(DARK)

    @property
    def gas(self) -> dict[str, NDArray[Any]]:
        """The gas particles, in id order, as :attr:`particles` (``pos``,
        ``vel``, ``acc``, ``mass``, ``eps``, ``pot``, ``id``, ``kind``,
        ``rung``), with the gas's own fields, float64 arrays of shape (N,),
        code units:

        - ``u``: specific internal energy (physical; velocity^2);
        - ``rho``: SPH density, GASOLINE's symmetric rule (as
          :func:`sph_density` computes it; comoving in comoving runs);
        - ``h``: smoothing length, kernel support ``2 h`` (the frame of
          ``pos``);
        - ``pressure``: ``(gamma - 1) rho u`` (isothermal gas too, with
          its fixed u), in the frame of ``rho``;
        - ``sound_speed``: ``sqrt(gamma (gamma - 1) u)``, isothermal
          ``sqrt((gamma - 1) u)`` (physical);
        - ``du_dt``: the rate of change of ``u`` (physical, per code time)
          from the particle's last force calculation;
        - ``metals``: metal mass fraction;
        - ``temperature``: GASOLINE's ``T = (gamma - 1) mu u / gas_const``
          with the run's ``gas.gamma``, ``gas.mean_molecular_weight`` and
          ``gas.gas_const`` (kelvin when ``gas_const`` is k_B / m_H in code
          units; what Tipsy snapshots store);
        - ``dt_gas``: the time step the gas asks for (Courant, then the
          neighbours' limiter) at its last force calculation, code time;
          infinite before the first.

        ``rho``, ``h``, ``pressure`` and ``sound_speed`` are those of the
        last force calculation that included the particle (every gas
        particle is in each, active or not); ``pressure`` and
        ``sound_speed`` use the internal energy predicted to that time.
        Without ``gas.enabled`` the gas moves under gravity alone and these
        stay as given (zero if not given)."""
        return self._core.particles(GAS)

    @property
    def star(self) -> dict[str, NDArray[Any]]:
        """The star particles, as :attr:`particles`."""
        return self._core.particles(STAR)

    def __len__(self) -> int:
        return len(self._core)

    def __repr__(self) -> str:
        return (
            f"<benzine.Simulation: {len(self)} particles, step {self.step_number}"
            f"/{self.n_steps}, t = {self.time:.6g}, dt = {self.dt:.6g}>"
        )

    # -- files --------------------------------------------------------------

    def write_snapshot(self, path: str | os.PathLike[str]) -> None:
        """Write the current state as a Tipsy standard binary snapshot, as
        the run's own snapshots are written: sorted by id, header time a in
        comoving runs and t otherwise, velocities dx/dt, float32 values."""
        self._core.write_snapshot(os.fspath(path))

    def checkpoint(self, path: str | os.PathLike[str]) -> None:
        """Write a checkpoint of the current state (benzine's native format:
        particles, clock and parameters, exact) for :meth:`restart` or
        ``benzine run --restart``. Written under a temporary name and
        renamed, so a failure never leaves a partial file."""
        self._core.checkpoint(os.fspath(path))

