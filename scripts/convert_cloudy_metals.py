#!/usr/bin/env python3
"""Convert Grackle's Cloudy metal cooling and heating tables (HDF5) into
the compact binary tables that benzine-sph embeds
(crates/sph/data/cloudy_metals_*.bin).

The tables are Lambda/n_H^2 and Gamma/n_H^2 (erg cm^3/s) of the metals
alone, for solar abundances, on a grid of log10 n_H (cm^-3), redshift (the
UV background's) and T (K), from the Cloudy models of Smith et al. (2008,
2017) that Grackle ships. benzine's default build has no HDF5, so they are
shipped as raw float64 (little-endian), unchanged bits, in this layout:

    8 bytes   magic b"BZCLDY01"
    4 x u32   n_nh, n_z (1: no redshift axis), n_t, has_heating (0 or 1)
    f64[n_nh]           log10 n_H (the file's Parameter1)
    f64[n_z]            redshift (Parameter2; 0 when there is no axis)
    f64[n_t]            T in K (the file's Temperature attribute)
    f64[n_nh n_z n_t]   cooling, C order (n_H slowest, T fastest)
    f64[n_nh n_z n_t]   heating, if has_heating (the file's NaNs kept)

Usage (h5py needed)::

    python3 scripts/convert_cloudy_metals.py [REFERENCE_DIR]

REFERENCE_DIR defaults to $BENZINE_REFERENCE_DIR, else ../shared/reference
beside the repository; the tables are read from its grackle/ folder.
crates/sph/src/cooling/metals.rs tests that the embedded tables hold the
HDF5 files' bits. Licence: the Enzo Public License, in
crates/sph/data/LICENSE.
"""

from __future__ import annotations

import os
import struct
import sys
from pathlib import Path

import h5py
import numpy as np

REPO = Path(__file__).resolve().parents[1]
TABLES = {
    "hm2012": "CloudyData_UVB=HM2012.h5",
    "nouvb": "CloudyData_noUVB.h5",
}


def convert(reference: Path, name: str, source: str) -> None:
    path = reference / "grackle" / source
    with h5py.File(path, "r") as f:
        cool = f["CoolingRates/Metals/Cooling"]
        attrs = cool.attrs
        nh = np.asarray(attrs["Parameter1"], dtype="<f8")
        temp = np.asarray(attrs["Temperature"], dtype="<f8")
        if cool.ndim == 3:
            z = np.asarray(attrs["Parameter2"], dtype="<f8")
        elif cool.ndim == 2:
            z = np.zeros(1, dtype="<f8")
        else:
            sys.exit(f"{path}: Cooling has rank {cool.ndim}, not 2 or 3")
        c = np.asarray(cool[...], dtype="<f8").reshape(len(nh), len(z), len(temp))
        heat = f.get("CoolingRates/Metals/Heating")
        h = None
        if heat is not None:
            h = np.asarray(heat[...], dtype="<f8").reshape(c.shape)
    if np.any(np.diff(nh) <= 0) or np.any(np.diff(temp) <= 0) or np.any(np.diff(z) < 0):
        sys.exit(f"{path}: an axis is not increasing")
    out = REPO / "crates" / "sph" / "data" / f"cloudy_metals_{name}.bin"
    with open(out, "wb") as o:
        o.write(b"BZCLDY01")
        o.write(struct.pack("<4I", len(nh), len(z), len(temp), int(h is not None)))
        for a in (nh, z, temp, c) + ((h,) if h is not None else ()):
            o.write(a.tobytes())
    print(f"wrote {out}: {c.shape}, heating {h is not None}")


def main() -> None:
    default = os.environ.get("BENZINE_REFERENCE_DIR") or REPO.parent / "shared" / "reference"
    reference = Path(sys.argv[1] if len(sys.argv) > 1 else default)
    for name, source in TABLES.items():
        convert(reference, name, source)


if __name__ == "__main__":
    main()
