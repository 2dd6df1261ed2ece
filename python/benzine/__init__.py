"""benzine: parallel tree gravity and SPH, from Python.

Functions take and return numpy arrays (code units throughout; G is a
parameter, 1 by default):

- :func:`gravity`: tree gravity (accelerations and potentials), as the
  ``benzine forces`` command computes it;
- :func:`direct_gravity`: the O(N^2) direct-summation reference;
- :func:`neighbours`: smoothing lengths and kernel densities from the
  ``n_smooth`` nearest neighbours (GASOLINE's ``smooth``);
- :func:`sph_density`: GASOLINE's symmetric SPH density and smoothing
  length, open or in a periodic (cubic or rectangular) box;
- :func:`fof`, :func:`power_spectrum`: friends-of-friends groups and the
  CIC matter power spectrum of a periodic box;
- :func:`cooling_equilibrium`, :func:`equilibrium_temperature`: radiative
  cooling of primordial gas in ionisation equilibrium in a UV background;
- :func:`read_tipsy`, :func:`write_tipsy`: Tipsy binary snapshots, as
  :class:`Snapshot` objects of per-particle arrays;
- :func:`read_snapshot`, :func:`write_snapshot`: Tipsy or HDF5 (GADGET/SWIFT
  layout, with the cargo feature ``hdf5``) snapshots; :func:`yt_unit_base`
  for ``yt.load`` of benzine's HDF5 files;
- :func:`plummer`: a seeded Plummer sphere, for tests and examples;
  :func:`hernquist`, a Hernquist sphere; :func:`glass`, a relaxed glass,
  and on it :func:`evrard`, :func:`sod` and :func:`sedov`;
- :func:`cosmological_ic`: a cosmological box (EH98 power spectrum,
  Zel'dovich or 2LPT, dark matter and gas), with :func:`linear_power`
  and :func:`growth_factor`;
- :class:`Simulation`: whole runs (the ``benzine run`` command as an
  object), stepped from Python with particles, energies and the log as
  arrays, snapshots, checkpoints and restarts.

Arrays: C-contiguous float64 arrays are read in place; other layouts are
copied; float32 and integer arrays are converted to float64; other dtypes
are rejected. Errors are :class:`BenzineError` subclasses:
:class:`InputError` and :class:`ParameterError` (both ``ValueError``),
:class:`FileError` and its subclass :class:`FormatError` (``OSError``).

Computations release the GIL and run on a rayon thread pool (``threads=``,
default every core); results do not depend on the thread count.

>>> import benzine
>>> p = benzine.plummer(1000, seed=1)
>>> acc, pot = benzine.gravity(p.pos, p.mass, eps=0.01)
>>> acc.shape, pot.shape
((1000, 3), (1000,))
>>> sim = benzine.Simulation(p, {"run": {"n_steps": 2, "dt": 0.05}})
>>> sim.run(progress=False)
>>> sim.log["total"].shape
(3,)
"""

from __future__ import annotations

from . import _benzine
from ._errors import (
    BenzineError,
    FileError,
    FormatError,
    InputError,
    ParameterError,
    ParameterWarning,
)
from ._gravity import GravityStats, direct_gravity, gravity, release_memory
from ._neighbours import neighbours
from ._sph import sph_density
from ._analysis import fof, power_spectrum
from ._cooling import cooling_equilibrium, equilibrium_temperature
from ._snapshot import (
    DARK,
    GAS,
    STAR,
    Snapshot,
    plummer,
    read_tipsy,
    write_tipsy,
    read_snapshot,
    write_snapshot,
    yt_unit_base,
    HDF5_ENABLED,
)
from ._simulation import LogRecord, Simulation, params_toml
from ._shapes import evrard, glass, hernquist, sedov, sod
from ._cosmo import CosmologicalBox, cosmological_ic, growth_factor, linear_power

__version__: str = _benzine.__version__

__all__ = [
    "BenzineError",
    "InputError",
    "ParameterError",
    "FileError",
    "FormatError",
    "ParameterWarning",
    "GravityStats",
    "gravity",
    "direct_gravity",
    "release_memory",
    "neighbours",
    "sph_density",
    "fof",
    "power_spectrum",
    "cooling_equilibrium",
    "equilibrium_temperature",
    "Snapshot",
    "read_tipsy",
    "write_tipsy",
    "read_snapshot",
    "write_snapshot",
    "yt_unit_base",
    "HDF5_ENABLED",
    "plummer",
    "hernquist",
    "glass",
    "evrard",
    "sod",
    "sedov",
    "DARK",
    "GAS",
    "STAR",
    "Simulation",
    "LogRecord",
    "params_toml",
    "CosmologicalBox",
    "cosmological_ic",
    "linear_power",
    "growth_factor",
    "default_threads",
    "__version__",
]


def default_threads() -> int:
    """The number of threads a call with ``threads=None`` uses: every core,
    or ``RAYON_NUM_THREADS`` if it was set when benzine first computed."""
    return _benzine.default_threads()
