"""Python and the ``benzine forces`` command give the same forces.

The binary is ``$BENZINE_BIN`` if set; otherwise the test builds it with
``cargo build --release -p benzine-cli`` (a no-op when it is up to date,
a minute or two from scratch) and skips, saying why, if that is
impossible.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import benzine
from conftest import REPO


def cli_binary() -> Path:
    env = os.environ.get("BENZINE_BIN")
    if env:
        path = Path(env)
        if not (path.is_file() and os.access(path, os.X_OK)):
            pytest.fail(f"BENZINE_BIN={env} is not an executable file")
        return path
    cargo = shutil.which("cargo")
    if cargo is None:
        pytest.skip("no benzine binary: BENZINE_BIN is not set and cargo is not on PATH")
    if not (REPO / "crates/cli/Cargo.toml").is_file():
        pytest.skip(f"no benzine binary: BENZINE_BIN is not set and {REPO} is not the benzine workspace")
    try:
        out = subprocess.run(
            [cargo, "build", "--release", "-p", "benzine-cli", "--message-format=json"],
            cwd=REPO, capture_output=True, text=True, timeout=1200,
        )
    except subprocess.TimeoutExpired:
        pytest.skip("no benzine binary: cargo build --release -p benzine-cli timed out")
    if out.returncode != 0:
        pytest.skip(f"no benzine binary: cargo build failed:\n{out.stderr[-2000:]}")
    for line in out.stdout.splitlines():
        msg = json.loads(line)
        if (msg.get("reason") == "compiler-artifact"
                and msg["target"]["name"] == "benzine" and msg.get("executable")):
            return Path(msg["executable"])
    pytest.skip("no benzine binary: cargo build reported no benzine executable")


def read_array(path: Path) -> tuple[int, np.ndarray]:
    """A Tipsy ASCII array: the count, then the values."""
    tokens = path.read_text().split()
    # float() of the shortest round-trip form restores the exact double.
    return int(tokens[0]), np.array([float(t) for t in tokens[1:]])


def test_gravity_equals_the_cli_bit_for_bit(tmp_path, lambs_path):
    exe = cli_binary()
    out = tmp_path / "lambs"
    run = subprocess.run([str(exe), "forces", str(lambs_path), "-o", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    n, acc_flat = read_array(out.with_name("lambs.acc"))
    n_pot, pot_cli = read_array(out.with_name("lambs.pot"))
    # Blocked layout: all x, then all y, then all z.
    acc_cli = acc_flat.reshape(3, n).T

    s = benzine.read_tipsy(lambs_path)
    acc, pot = benzine.gravity(s.pos, s.mass, s.eps)
    assert n == n_pot == len(s) == 30000
    # The CLI prints each value in its shortest exact form, so equal to
    # the printed precision is equal to the last bit.
    assert np.array_equal(acc, acc_cli)
    assert np.array_equal(pot, pot_cli)
