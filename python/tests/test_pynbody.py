"""Snapshots benzine writes are read by pynbody, field for field (the
issue's "readable by pynbody"): gas, dark matter and stars, GASOLINE's
conventions (temperature from u, softening in eps, potential in phi)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import benzine

pynbody = pytest.importorskip("pynbody")


def test_pynbody_reads_every_field(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    ng, nd, ns = 5, 7, 3
    n = ng + nd + ns
    kind = np.array(
        [benzine.GAS] * ng + [benzine.DARK] * nd + [benzine.STAR] * ns, dtype=np.uint8
    )
    pos = rng.random((n, 3)) - 0.5
    vel = rng.random((n, 3)) - 0.5
    mass = 0.1 + rng.random(n)
    eps = 0.01 + 0.01 * rng.random(n)
    pot = -rng.random(n)
    rho = np.zeros(n)
    rho[:ng] = rng.random(ng)
    u = np.zeros(n)
    u[:ng] = 1.0 + rng.random(ng)
    h = np.zeros(n)
    h[:ng] = 0.02 + 0.01 * rng.random(ng)
    metals = np.zeros(n)
    metals[:ng] = 0.01 * rng.random(ng)
    metals[ng + nd :] = 0.02 * rng.random(ns)
    tform = np.zeros(n)
    tform[ng + nd :] = rng.random(ns)
    gas_const, mu, gamma = 2.5, 1.2, 5.0 / 3.0
    path = tmp_path / "snap.std"
    benzine.write_tipsy(
        path,
        pos,
        mass,
        vel=vel,
        eps=eps,
        pot=pot,
        kind=kind,
        time=0.5,
        rho=rho,
        u=u,
        h=h,
        metals=metals,
        tform=tform,
        gas_const=gas_const,
        mean_molecular_weight=mu,
    )
    with warnings.catch_warnings():
        # pynbody looks for a GASOLINE .param file beside the snapshot.
        warnings.simplefilter("ignore")
        s = pynbody.load(str(path))
        assert (len(s.gas), len(s.dm), len(s.star)) == (ng, nd, ns)
        assert float(s.properties["time"]) == 0.5
        # Tipsy stores float32: values agree to float32 rounding.
        f32 = dict(rtol=1e-7, atol=0.0)
        for fam, sl in (
            (s.gas, slice(0, ng)),
            (s.dm, slice(ng, ng + nd)),
            (s.star, slice(ng + nd, n)),
        ):
            np.testing.assert_allclose(np.asarray(fam["pos"]), pos[sl], **f32)
            np.testing.assert_allclose(np.asarray(fam["vel"]), vel[sl], **f32)
            np.testing.assert_allclose(np.asarray(fam["mass"]), mass[sl], **f32)
            np.testing.assert_allclose(np.asarray(fam["eps"]), eps[sl], **f32)
            np.testing.assert_allclose(np.asarray(fam["phi"]), pot[sl], **f32)
        g = slice(0, ng)
        np.testing.assert_allclose(np.asarray(s.gas["rho"]), rho[g], **f32)
        np.testing.assert_allclose(np.asarray(s.gas["metals"]), metals[g], **f32)
        # GASOLINE's temperature: T = (gamma - 1) mu u / gas_const.
        np.testing.assert_allclose(
            np.asarray(s.gas["temp"]), (gamma - 1.0) * mu * u[g] / gas_const, rtol=3e-7
        )
        st = slice(ng + nd, n)
        np.testing.assert_allclose(np.asarray(s.star["tform"]), tform[st], **f32)
        np.testing.assert_allclose(np.asarray(s.star["metals"]), metals[st], **f32)
