"""The mass-function reference table crates/analysis/data/mass_function_z0.csv
(read by benzine_analysis::mass_function) against colossus (Diemer 2018),
recomputed here with scripts/mass_function_reference.py's settings."""

from __future__ import annotations

import importlib.util
import types
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("colossus.lss.mass_function")

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "crates/analysis/data/mass_function_z0.csv"


def _script() -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(
        "mass_function_reference", ROOT / "scripts/mass_function_reference.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_table_is_colossus_for_the_ic_cosmology() -> None:
    mod = _script()
    ours = np.genfromtxt(TABLE, delimiter=",", names=True, skip_header=1)
    theirs = mod.table()
    assert ours.dtype.names == ("M", "sheth99", "watson13", "tinker08")
    # The mass grid is np.logspace's. On an AVX-512 EPYC (numpy 2.4.6, its
    # SIMD power) 5 of the 201 masses came out one ulp (2.2e-16) from the
    # values the table was written with; an exact comparison failed CI.
    assert np.max(np.abs(ours["M"] / theirs[:, 0] - 1)) <= 1e-15
    for j, name in enumerate(("sheth99", "watson13", "tinker08"), start=1):
        # The same colossus computation: equal to rounding of the CSV's
        # round-trip floats, unless colossus changes (then regenerate).
        assert np.max(np.abs(ours[name] / theirs[:, j] - 1)) < 1e-10, name


def test_power_law_interpolation_of_the_table_is_fine_enough() -> None:
    # benzine interpolates ln(dn/dlnM) linearly in ln M between the rows
    # (40 per decade); at the midpoints it matches colossus to 4.8e-4
    # below 1e15 Msun/h (where the halos of a 32^3 box are; measured, bound
    # 1e-3), far below the Poisson errors of any box benzine runs.
    from colossus.cosmology import cosmology
    from colossus.lss import mass_function

    mod = _script()
    cosmology.setCosmology("benzine-ic", mod.COSMOLOGY, persistence="")
    t = np.genfromtxt(TABLE, delimiter=",", names=True, skip_header=1)
    sel = t["M"] < 1e15
    m, f = t["M"][sel], t["sheth99"][sel]
    mid = np.sqrt(m[1:] * m[:-1])
    interp = np.sqrt(f[1:] * f[:-1])
    exact = mass_function.massFunction(mid, 0.0, mdef="fof", model="sheth99",
                                       q_out="dndlnM")
    assert np.max(np.abs(interp / exact - 1)) < 1e-3
