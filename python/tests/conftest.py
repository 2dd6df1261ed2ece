"""Shared fixtures of benzine's Python tests."""

from __future__ import annotations

import os
import sys
from pathlib import Path

# `python -m pytest` run in python/ (as scripts/test.sh does) puts python/
# first on sys.path, where benzine/ is the package's source without its
# compiled part: drop it, so the tests import the installed package.
_SOURCE = Path(__file__).resolve().parents[1]
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _SOURCE]

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import benzine  # noqa: E402

#: The repository root (python/tests/ is two levels below it).
REPO = Path(__file__).resolve().parents[2]

#: The peer reference data: ``$BENZINE_REFERENCE_DIR`` if set, else
#: ``../shared/reference`` beside the checkout (where the Rust tests look).
REFERENCE = Path(
    os.environ.get("BENZINE_REFERENCE_DIR") or REPO.parent / "shared/reference"
)


def _reference_required() -> bool:
    """Whether missing reference data fails a test, as for the Rust tests
    (crates/testdata): ``$CI`` set, or ``BENZINE_REQUIRE_REFERENCE=1``."""
    required = os.environ.get("BENZINE_REQUIRE_REFERENCE", "").strip() == "1"
    return bool(os.environ.get("CI")) or required


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A skip for missing reference data (its reason names the reference
    folder) fails under CI, and is otherwise appended to
    ``$BENZINE_SKIP_LOG`` for scripts/test.sh's summary."""
    outcome = yield
    rep = outcome.get_result()
    if not rep.skipped or not isinstance(rep.longrepr, tuple):
        return
    reason = str(rep.longrepr[2]).removeprefix("Skipped: ")
    if str(REFERENCE) not in reason:
        return
    if _reference_required():
        rep.outcome = "failed"
        rep.longrepr = (
            f"{reason}: reference data is required "
            "($CI or BENZINE_REQUIRE_REFERENCE=1)"
        )
        return
    log = os.environ.get("BENZINE_SKIP_LOG")
    if log:
        with open(log, "a", encoding="utf-8") as f:
            f.write(f"pytest {item.nodeid}: {reason}\n")


#: GASOLINE's reference force-test snapshot (30,000 dark-matter particles,
#: standard big-endian Tipsy).
LAMBS = REFERENCE / "gasoline-tests/forces/lambs.00200_subsamp_30K"


@pytest.fixture(scope="session")
def lambs_path() -> Path:
    if not LAMBS.is_file():
        pytest.skip(
            f"GASOLINE reference snapshot not found at {LAMBS} "
            "(set BENZINE_REFERENCE_DIR to the reference/ directory)"
        )
    return LAMBS


@pytest.fixture(scope="session")
def sphere() -> benzine.Snapshot:
    """A 2000-particle Plummer sphere, softening 0.01 (G = M = a = 1)."""
    return benzine.plummer(2000, eps=0.01, seed=0)


@pytest.fixture(scope="session")
def sphere_direct(
    sphere: benzine.Snapshot,
) -> tuple[np.ndarray, np.ndarray]:
    return benzine.direct_gravity(sphere.pos, sphere.mass, sphere.eps)
