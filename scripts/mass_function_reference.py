"""Write crates/analysis/data/mass_function_z0.csv: reference halo mass
functions dn/dlnM at z = 0 from colossus (Diemer 2018), for the cosmology
and linear power spectrum of benzine's cosmological initial conditions
(`benzine ic cosmo` defaults: flat, h = 0.68, Omega_m = 0.31, Omega_b =
0.049, sigma_8 = 0.81, n_s = 0.965, T_cmb = 2.7255 K, Eisenstein & Hu 1998
transfer function with baryons, no relativistic species in the background).

Columns: M in Msun/h, then dn/dlnM in (Mpc/h)^-3 for
  sheth99  (Sheth & Tormen 1999, FoF),
  watson13 (Watson et al. 2013, FoF b = 0.2),
  tinker08 (Tinker et al. 2008, spherical overdensity 200 x mean).
Used by benzine_analysis::mass_function and the ignored test
`the_fof_mass_function_matches_sheth_tormen` (crates/cli/tests/default_run.rs);
python/tests/test_mass_function_reference.py checks the file against colossus.

Run: python scripts/mass_function_reference.py [OUT]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

COSMOLOGY = {"flat": True, "H0": 68.0, "Om0": 0.31, "Ob0": 0.049, "sigma8": 0.81,
             "ns": 0.965, "relspecies": False, "Tcmb0": 2.7255}
MODELS = [("sheth99", "fof"), ("watson13", "fof"), ("tinker08", "200m")]
# 1e11 to 1e16 Msun/h, 40 points per decade: power-law interpolation of
# dn/dlnM between them is within 5e-4 of colossus below 1e15 Msun/h and
# 3e-3 up to 1e16 (measured at the midpoints).
MASSES = np.logspace(11.0, 16.0, 201)


def table() -> np.ndarray:
    from colossus.cosmology import cosmology
    from colossus.lss import mass_function

    cosmology.setCosmology("benzine-ic", COSMOLOGY, persistence="")
    cols = [MASSES]
    for model, mdef in MODELS:
        cols.append(mass_function.massFunction(
            MASSES, 0.0, mdef=mdef, model=model, q_out="dndlnM",
            ps_args={"model": "eisenstein98", "path": None}))
    return np.column_stack(cols)


def main() -> None:
    root = Path(__file__).resolve().parent.parent
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else root / "crates/analysis/data/mass_function_z0.csv"
    t = table()
    header = ("# halo mass functions dn/dlnM at z = 0 from colossus, benzine ic cosmo's cosmology "
              "(EH98, sigma8 0.81); M in Msun/h, dn/dlnM in (Mpc/h)^-3; "
              "written by scripts/mass_function_reference.py\n"
              "M," + ",".join(m for m, _ in MODELS) + "\n")
    body = "".join(",".join(repr(float(x)) for x in row) + "\n" for row in t)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(header + body)
    tmp.rename(out)


if __name__ == "__main__":
    main()
