"""Type stubs of benzine's compiled extension (python/src/*.rs).

These functions are private: the package ``benzine`` wraps them, checks
and converts the arguments, and documents them. Every argument is
required here; the wrappers supply the defaults.
"""

from collections.abc import Callable
from pathlib import Path
from typing import Any, final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "__version__",
    "MAX_THREADS",
    "gravity",
    "direct_gravity",
    "release_memory",
    "neighbours",
    "sph_density",
    "fof",
    "power_spectrum",
    "cooling_equilibrium",
    "equilibrium_temperature",
    "read_tipsy",
    "write_tipsy",
    "HDF5",
    "is_hdf5",
    "gasoline_units",
    "read_hdf5",
    "write_hdf5",
    "plummer",
    "hernquist",
    "glass",
    "evrard",
    "sod",
    "sedov",
    "cosmological_ic",
    "linear_power",
    "growth_factor",
    "default_threads",
    "Simulation",
]

__version__: str
MAX_THREADS: int

def gravity(
    pos: NDArray[np.float64],
    mass: NDArray[np.float64],
    eps: float | NDArray[np.float64],
    theta: float,
    order: int,
    g: float,
    n_bucket: int,
    n_group: int,
    periodic: float | None,
    rel_tol: float | None,
    acc_old: NDArray[np.float64] | None,
    threads: int | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]: ...
def release_memory() -> None: ...
def direct_gravity(
    pos: NDArray[np.float64],
    mass: NDArray[np.float64],
    eps: float | NDArray[np.float64],
    g: float,
    threads: int | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def neighbours(
    pos: NDArray[np.float64],
    mass: NDArray[np.float64],
    n_smooth: int,
    periodic: float | None,
    threads: int | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def fof(
    pos: NDArray[np.float64],
    box_size: float,
    linking_length: float,
    min_members: int,
    periodic: bool,
    threads: int | None,
) -> NDArray[np.int64]: ...
def power_spectrum(
    pos: NDArray[np.float64],
    mass: NDArray[np.float64],
    box_size: float,
    n_grid: int,
    threads: int | None,
    interlace: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.uint64], float]: ...
def sph_density(
    pos: NDArray[np.float64],
    mass: NDArray[np.float64],
    n_smooth: int,
    periodic: tuple[float, float, float] | None,
    kernel: str,
    density_form: str,
    threads: int | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def cooling_equilibrium(
    n_h: NDArray[np.float64],
    temperature: NDArray[np.float64],
    redshift: float,
    uvb: str | None,
    metallicity: float,
    threads: int | None,
) -> dict[str, NDArray[np.float64]]: ...
def equilibrium_temperature(
    n_h: NDArray[np.float64],
    redshift: float,
    uvb: str | None,
    t_lo: float,
    t_hi: float,
    threads: int | None,
) -> NDArray[np.float64]: ...
def read_tipsy(
    path: str,
    gas_softening: float | None,
    gas_const: float,
    mean_molecular_weight: float,
    gamma: float,
) -> dict[str, Any]: ...
def write_tipsy(
    path: str,
    time: float,
    pos: NDArray[np.float64],
    vel: NDArray[np.float64],
    mass: NDArray[np.float64],
    eps: NDArray[np.float64],
    pot: NDArray[np.float64],
    kind: NDArray[np.uint8],
    rho: NDArray[np.float64] | None,
    u: NDArray[np.float64] | None,
    h: NDArray[np.float64] | None,
    metals: NDArray[np.float64] | None,
    tform: NDArray[np.float64] | None,
    endian: str,
    gas_const: float,
    mean_molecular_weight: float,
    gamma: float,
    gas_hsmooth: str,
) -> None: ...
HDF5: bool

def is_hdf5(path: str) -> bool: ...
def gasoline_units(msol: float, kpc: float) -> tuple[float, float, float]: ...
def read_hdf5(path: str) -> dict[str, Any]: ...
def write_hdf5(
    path: str,
    time: float,
    pos: NDArray[np.float64],
    vel: NDArray[np.float64],
    mass: NDArray[np.float64],
    eps: NDArray[np.float64],
    pot: NDArray[np.float64],
    kind: NDArray[np.uint8],
    id: NDArray[np.uint64] | None,
    rho: NDArray[np.float64] | None,
    u: NDArray[np.float64] | None,
    h: NDArray[np.float64] | None,
    metals: NDArray[np.float64] | None,
    tform: NDArray[np.float64] | None,
    comoving: bool,
    box_size: float,
    omega0: float,
    omega_lambda: float,
    hubble_param: float,
    units: tuple[float, float, float] | None,
    compression: int,
    gas_const: float,
    mean_molecular_weight: float,
    gamma: float,
    parameters: list[tuple[str, str]],
) -> None: ...
def plummer(n: int, mass: float, a: float, eps: float, seed: int) -> dict[str, Any]: ...
def hernquist(
    n: int, mass: float, a: float, mass_fraction: float, eps: float, seed: int
) -> dict[str, Any]: ...
def glass(
    n: int, tiles: int, seed: int, n_smooth: int
) -> tuple[dict[str, Any], list[float]]: ...
def evrard(
    n: int,
    tiles: int,
    mass: float,
    radius: float,
    u: float,
    eps: float,
    seed: int,
    glass: NDArray[np.float64] | None,
) -> dict[str, Any]: ...
def sod(n: int, seed: int) -> dict[str, Any]: ...
def sedov(
    n: int,
    tiles: int,
    energy: float,
    n_heated: int,
    seed: int,
    glass: NDArray[np.float64] | None,
) -> dict[str, Any]: ...
def cosmological_ic(
    n_grid: int,
    box_mpc_h: float,
    z_start: float,
    seed: int,
    sigma8: float,
    n_s: float,
    omega_m: float,
    omega_lambda: float,
    omega_b: float,
    h: float,
    lpt: int,
    gas: bool,
    transfer_table: str | None,
    transfer_column: int,
    transfer_kind: str,
) -> dict[str, Any]: ...
def linear_power(
    k: NDArray[np.float64],
    z: float,
    sigma8: float,
    n_s: float,
    omega_m: float,
    omega_lambda: float,
    omega_b: float,
    h: float,
    t_cmb: float,
) -> NDArray[np.float64]: ...
def growth_factor(
    a: NDArray[np.float64], omega_m: float, omega_lambda: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def default_threads() -> int: ...

@final
class Simulation:
    @staticmethod
    def create(
        params_text: str | None,
        params_path: str | None,
        pos: NDArray[np.float64] | None,
        vel: NDArray[np.float64] | None,
        mass: NDArray[np.float64] | None,
        eps: NDArray[np.float64] | None,
        id: NDArray[np.uint64] | None,
        kind: NDArray[np.uint8] | None,
        u: NDArray[np.float64] | None,
        rho: NDArray[np.float64] | None,
        h: NDArray[np.float64] | None,
        metals: NDArray[np.float64] | None,
        time: float,
        threads: int | None,
        output: bool,
    ) -> Simulation: ...
    @staticmethod
    def restart(path: str, threads: int | None, output: bool) -> Simulation: ...
    def take_warnings(self) -> list[str]: ...
    def step(self) -> dict[str, Any]: ...
    def run(
        self, until: int, callback: Callable[[dict[str, Any]], object] | None
    ) -> None: ...
    def log(self) -> dict[str, NDArray[Any]]: ...
    def particles(self, kind: int | None) -> dict[str, NDArray[Any]]: ...
    def write_snapshot(self, path: str) -> None: ...
    def checkpoint(self, path: str) -> None: ...
    def written(self) -> list[Path]: ...
    def params_toml(self) -> str: ...
    @property
    def step_number(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def n_steps(self) -> int: ...
    @property
    def expansion(self) -> float: ...
    @property
    def ranks(self) -> int: ...
    @property
    def comoving(self) -> bool: ...
    @property
    def output(self) -> bool: ...
    @property
    def threads(self) -> int: ...
    def __len__(self) -> int: ...
