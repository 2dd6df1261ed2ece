"""Print the colossus values that crates/ic/tests/cosmo.rs compares with.

colossus (Diemer 2018, pip `colossus`, 1.4.0 here) has its own
implementation of Eisenstein & Hu (1998) with baryons, sigma_8
normalisation and the growth factor. Run: python colossus_reference.py
"""
import numpy as np
from colossus.cosmology import cosmology
from colossus.cosmology import power_spectrum as ps

flat = {"flat": True, "H0": 68.0, "Om0": 0.31, "Ob0": 0.049, "sigma8": 0.81,
        "ns": 0.965, "relspecies": False, "Tcmb0": 2.7255}
c = cosmology.setCosmology("flat", flat)
ks = np.array([1e-3, 0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 5.0])
print("k", list(ks))
print("T", list(ps.modelEisenstein98(ks, c.h, c.Om0, c.Ob0, c.Tcmb0)))
print("P", list(c.matterPowerSpectrum(ks, z=0.0, model="eisenstein98")))
for a in [0.02, 0.1, 0.5]:
    print("D flat", a, c.growthFactor(1 / a - 1))
curved = {"flat": False, "H0": 70.0, "Om0": 0.3, "Ode0": 0.5, "Ob0": 0.045,
          "sigma8": 0.8, "ns": 0.96, "relspecies": False}
c2 = cosmology.setCosmology("curved", curved)
for a in [0.02, 0.1, 0.5]:
    print("D curved", a, c2.growthFactor(1 / a - 1))
