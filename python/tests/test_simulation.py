"""benzine.Simulation: whole runs from Python against independent answers
(conservation laws, the tree-gravity call, the ``benzine run`` command,
an uninterrupted run)."""

from __future__ import annotations

import errno
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest

import benzine
from conftest import LAMBS, REFERENCE
from test_cli import cli_binary

LAMBS_PARAM = REFERENCE / "gasoline-tests/forces/np/lambs_30K.param"

#: The acceptance run: 2000-particle Plummer sphere (G = M = a = 1),
#: softening 0.05, base step 1/16 (about 1/30 of the half-mass crossing
#: time), 40 steps (2.5 time units), EpsAccStep rungs (eta 0.1).
RUN = {"run": {"n_steps": 40, "dt": 1.0 / 16.0, "eps_acc_step": True, "max_rung": 8}}


def sphere(n: int = 2000, seed: int = 0, eps: float = 0.05) -> benzine.Snapshot:
    return benzine.plummer(n, eps=eps, seed=seed)


def same_particles(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


@pytest.fixture(scope="module")
def plummer_run() -> benzine.Simulation:
    sim = benzine.Simulation(sphere(), RUN)
    sim.run(progress=False)
    return sim


def test_plummer_run_conserves_energy_and_momentum(plummer_run):
    sim = plummer_run
    log = sim.log
    assert sim.step_number == 40 and len(sim) == 2000
    assert np.array_equal(log["step"], np.arange(41))
    # Time is t_start + dt * step, computed afresh: exact multiples of 1/16.
    assert np.array_equal(log["time"], np.arange(41) / 16.0)
    assert sim.time == 2.5
    # Rungs were used: particles below rung 0 and several force
    # calculations per base step.
    assert log["rung_counts"][1:, 1:].sum(axis=1).min() > 0
    assert log["force_calculations"][1:].min() >= 2

    e = log["total"]
    de = np.abs(e - e[0]).max() / abs(e[0])
    # Measured max |dE/E| over the 40 steps: 8.9e-5 (seed 0; 5e-5 to 1.1e-4
    # for seeds 0-3), the leapfrog's O(dt^2) error on the shortest orbits
    # plus the tree's 1e-3 force error. 5e-4 leaves a factor ~5; a base
    # step four times longer, or no rungs, breaks it.
    assert de < 5e-4, de
    # The virial ratio stays near 1/2 (an equilibrium sphere).
    assert abs(log["kinetic"][-1] / -log["potential"][-1] - 0.5) < 0.05

    # Tree forces are not exactly antisymmetric, so momentum drifts by the
    # force error: measured |dP| 1.1e-5 against sum m|v| = 0.51 (2e-5 of
    # it, seeds 0-3); the bound 1e-4 leaves a factor ~5. Same for L.
    q = sim.particles
    scale_p = float((q["mass"] * np.linalg.norm(q["vel"], axis=1)).sum())
    dp = np.abs(log["momentum"] - log["momentum"][0]).max()
    assert dp / scale_p < 1e-4, dp / scale_p
    r_v = np.linalg.norm(q["pos"], axis=1) * np.linalg.norm(q["vel"], axis=1)
    scale_l = float((q["mass"] * r_v).sum())
    dl = np.abs(log["angular_momentum"] - log["angular_momentum"][0]).max()
    assert dl / scale_l < 1e-4, dl / scale_l

    # The log's sums agree with the particle arrays (summation order only).
    k = 0.5 * (q["mass"] * (q["vel"] ** 2).sum(axis=1)).sum()
    w = 0.5 * (q["mass"] * q["pot"]).sum()
    assert abs(log["kinetic"][-1] / k - 1) < 1e-12
    assert abs(log["potential"][-1] / w - 1) < 1e-12
    assert np.allclose(log["momentum"][-1], q["mass"] @ q["vel"], rtol=0, atol=1e-15)


def test_final_forces_equal_the_gravity_call_bit_for_bit(plummer_run):
    # Every particle's step ends with the base step, so the last force
    # calculation covered all of them: the very tree gravity benzine.gravity
    # computes for the same positions (theta 0.7, hexadecapoles).
    q = plummer_run.dark
    assert np.array_equal(q["id"], np.arange(2000, dtype=np.uint64))
    acc, pot = benzine.gravity(q["pos"], q["mass"], q["eps"])
    assert np.array_equal(q["acc"], acc)
    assert np.array_equal(q["pot"], pot)
    assert set(q) >= {"pos", "vel", "acc", "mass", "eps", "pot", "id", "kind", "rung"}
    assert np.all(q["kind"] == benzine.DARK) and plummer_run.gas["id"].size == 0


def test_step_returns_the_logged_record_and_until_semantics():
    sim = benzine.Simulation(sphere(300, seed=3), {"run": {"n_steps": 6, "dt": 0.05}})
    assert sim.step_number == 0 and sim.time == 0.0 and len(sim.log["total"]) == 1
    rec = sim.step()
    assert isinstance(rec, benzine.LogRecord)
    log = sim.log
    assert rec.step == 1 and rec.time == 0.05 and rec.redshift is None and rec.a == 1.0
    assert rec.total == log["total"][1] and rec.momentum == tuple(log["momentum"][1])
    assert sum(rec.rung_counts) == 300 and rec.wall["total"] > 0
    sim.run(until=3, progress=False)
    assert sim.step_number == 3
    # until_time: the first step whose time reaches it (3 * 0.05 = 0.15
    # is reached at step 3 itself despite round-off in the division).
    sim.run(until_time=0.15, progress=False)
    assert sim.step_number == 3
    sim.run(until_time=0.21, progress=False)
    assert sim.step_number == 5
    sim.run(progress=False)  # default: run.n_steps
    assert sim.step_number == 6 and len(sim.log["time"]) == 7
    sim.run(until=8, progress=False)  # beyond n_steps is allowed
    assert sim.step_number == 8
    with pytest.raises(benzine.ParameterError, match="already at step 8"):
        sim.run(until=7)
    with pytest.raises(benzine.ParameterError, match="until_time"):
        sim.run(until=9.5)  # type: ignore[arg-type]
    with pytest.raises(benzine.ParameterError, match="before the current time"):
        sim.run(until_time=0.1)


def test_results_do_not_depend_on_threads():
    runs = []
    for threads in (1, 2):
        sim = benzine.Simulation(
            sphere(1000, seed=4), {"run": {"n_steps": 5, "dt": 1 / 16}}, threads=threads
        )
        assert sim.threads == threads
        sim.run(progress=False)
        runs.append(sim)
    same_particles(runs[0].particles, runs[1].particles)
    assert np.array_equal(runs[0].log["total"], runs[1].log["total"])


def test_particles_from_a_dict_come_back_in_id_order():
    s = sphere(200, seed=5)
    ids = np.arange(200)[::-1] * 3 + 7  # reversed, not 0..N
    sim = benzine.Simulation(
        {"pos": s.pos, "vel": s.vel, "mass": s.mass, "eps": 0.05, "id": ids},
        {"run": {"dt": 0.05}},
    )
    q = sim.particles
    assert np.array_equal(q["id"], np.sort(ids).astype(np.uint64))
    assert np.array_equal(q["pos"], s.pos[::-1]) and np.array_equal(q["vel"], s.vel[::-1])
    assert np.all(q["eps"] == 0.05) and np.all(q["rung"] == 0)
    # The starting forces are computed on construction (n_steps 0).
    acc, pot = benzine.gravity(s.pos, s.mass, 0.05)
    assert np.array_equal(q["acc"], acc[::-1]) and np.array_equal(q["pot"], pot[::-1])
    # Arrays are copies: changing them changes nothing in the run.
    q["pos"][:] = 0.0
    assert np.array_equal(sim.particles["pos"], s.pos[::-1])


def test_gravity_softening_parameter_overrides_the_particles():
    s = sphere(100, seed=6, eps=0.3)
    sim = benzine.Simulation(s, {"gravity": {"softening": 0.01, "theta": 0.5}})
    assert np.all(sim.particles["eps"] == 0.01)
    acc, _ = benzine.gravity(s.pos, s.mass, 0.01, theta=0.5)
    assert np.array_equal(sim.particles["acc"], acc)


def test_bad_parameters_raise_parameter_error_naming_the_key(tmp_path):
    s = sphere(50, seed=7)
    for params, msg in [
        ({"gravity": {"theta": -1.0}}, r"gravity\.theta = -1"),
        ({"gravity": {"thetta": 0.5}}, r"did you mean gravity\.theta\?"),
        ({"run": {"dt": "fast"}}, r"run\.dt"),
        ({"run": {"max_rung": 99}}, r"run\.max_rung"),
        ({"runn": {"dt": 0.1}}, r"unknown table \[runn\]"),
        ({"n_steps": 10}, r"grouped in tables"),
        ({"run": {"dt": object()}}, r"run\.dt"),
    ]:
        with pytest.raises(benzine.ParameterError, match=msg):
            benzine.Simulation(s, params)
    # ParameterError is a ValueError, as documented.
    with pytest.raises(ValueError):
        benzine.Simulation(s, {"run": {"eta": 0.0}})
    with pytest.raises(benzine.ParameterError, match="no particles"):
        benzine.Simulation(None, {"run": {"n_steps": 1}})
    bad = tmp_path / "bad.toml"
    bad.write_text("[gravity]\norder = 7\n")
    with pytest.raises(benzine.ParameterError, match=r"bad\.toml:2: gravity\.order = 7"):
        benzine.Simulation.from_file(bad, particles=s)
    with pytest.raises(benzine.FileError) as e:
        benzine.Simulation.from_file(tmp_path / "missing.toml")
    assert e.value.errno == errno.ENOENT
    assert e.value.filename == str(tmp_path / "missing.toml")


def test_bad_particles_raise_input_error_naming_the_particle():
    s = sphere(50, seed=8)
    pos = s.pos.copy()
    pos[7, 1] = np.nan
    with pytest.raises(benzine.InputError, match=r"particle 7 \(id 7\): position y is not finite \(NaN\)"):
        benzine.Simulation({"pos": pos, "mass": s.mass, "eps": 0.05})
    mass = s.mass.copy()
    mass[3] = -1.0
    with pytest.raises(benzine.InputError, match="particle 3 .*mass must be positive"):
        benzine.Simulation({"pos": s.pos, "mass": mass})
    with pytest.raises(benzine.InputError, match="share id 5"):
        benzine.Simulation({"pos": s.pos, "mass": s.mass, "id": [5] * 50})
    with pytest.raises(benzine.InputError, match="vel has 49 rows"):
        benzine.Simulation({"pos": s.pos, "mass": s.mass, "vel": s.vel[:49]})
    with pytest.raises(benzine.InputError, match=r"particles\['velocity'\]"):
        benzine.Simulation({"pos": s.pos, "mass": s.mass, "velocity": s.vel})
    with pytest.raises(benzine.InputError, match="no 'mass'"):
        benzine.Simulation({"pos": s.pos})


def test_restart_from_a_checkpoint_continues_bit_for_bit(tmp_path):
    params = {"run": {"n_steps": 20, "dt": 1 / 16}}
    whole = benzine.Simulation(sphere(1000, seed=9), params)
    whole.run(progress=False)
    whole.write_snapshot(tmp_path / "whole.000020")

    first = benzine.Simulation(sphere(1000, seed=9), params)
    first.run(until=8, progress=False)
    first.checkpoint(tmp_path / "run.chk")
    again = benzine.Simulation.restart(tmp_path / "run.chk", output=False)
    assert again.step_number == 8 and again.time == 0.5 and again.n_steps == 20
    # The restarted log starts with the checkpoint's state.
    assert again.log["total"][0] == first.log["total"][-1]
    again.run(progress=False)
    again.write_snapshot(tmp_path / "again.000020")
    assert (tmp_path / "again.000020").read_bytes() == (tmp_path / "whole.000020").read_bytes()
    # In float64 too, and the energies of every later step.
    same_particles(again.particles, whole.particles)
    assert np.array_equal(again.log["total"], whole.log["total"][8:])
    assert np.array_equal(again.log["momentum"], whole.log["momentum"][8:])


def test_checkpoint_errors(tmp_path):
    bad = tmp_path / "bad.chk"
    bad.write_bytes(b"not a checkpoint at all, but long enough to have a header" * 4)
    with pytest.raises(benzine.FormatError) as e:
        benzine.Simulation.restart(bad)
    assert e.value.filename == str(bad)
    with pytest.raises(benzine.FileError) as e2:
        benzine.Simulation.restart(tmp_path / "none.chk")
    assert e2.value.errno == errno.ENOENT
    sim = benzine.Simulation(sphere(20, seed=1), {"run": {"dt": 0.1}})
    with pytest.raises(benzine.FileError):
        sim.checkpoint(tmp_path / "no/such/folder/x.chk")
    with pytest.raises(benzine.FileError):
        sim.write_snapshot(tmp_path / "no/such/folder/x.000000")


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
# As the Ctrl-C tests of test_gravity.py: a process started with SIGINT
# ignored (a background job of a non-interactive shell) has no
# KeyboardInterrupt to raise, and the run would go on for its 100000 steps.
@pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread()
    or signal.getsignal(signal.SIGINT) is not signal.default_int_handler,
    reason="needs Python's default SIGINT handler in the main thread",
)
def test_ctrl_c_stops_at_a_step_boundary():
    s = sphere(500, seed=10)
    params = {"run": {"n_steps": 100000, "dt": 1 / 32}}
    sim = benzine.Simulation(s, params)
    # A real SIGINT from another thread half a second into the run; the
    # main thread's handler raises KeyboardInterrupt after the step.
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    with pytest.raises(KeyboardInterrupt):
        timer.start()
        try:
            sim.run(progress=False)
        finally:
            timer.cancel()
    k = sim.step_number
    assert 0 < k < 100000
    assert len(sim.log["step"]) == k + 1 and sim.log["step"][-1] == k
    # The state is that of an uninterrupted run to step k, bit for bit,
    # and continues like one.
    ref = benzine.Simulation(s, params)
    ref.run(until=k, progress=False)
    same_particles(sim.particles, ref.particles)
    sim.run(until=k + 3, progress=False)
    ref.run(until=k + 3, progress=False)
    same_particles(sim.particles, ref.particles)


def test_steps_release_the_gil_and_refuse_concurrent_use():
    sim = benzine.Simulation(sphere(3000, seed=15), {"run": {"n_steps": 400, "dt": 1 / 64}})
    t = threading.Thread(target=sim.run, kwargs={"progress": False})
    t.start()
    # While the steps run (a second or more) this thread runs Python, which
    # it can only do if the GIL is free, and finds the simulation busy, not
    # half updated. It polls rather than sleeping a fixed time, so a faster
    # build cannot finish the run before the check (40 steps once took two
    # seconds; they now take less than the 0.3 s this test used to wait).
    busy = None
    while t.is_alive() and busy is None:
        try:
            _ = sim.time
        except RuntimeError as e:
            busy = str(e)
    t.join()
    assert busy is not None, "the run was never seen busy: did it hold the GIL?"
    assert "borrowed" in busy
    assert sim.step_number == 400


def test_progress_line_on_stderr(capsys):
    sim = benzine.Simulation(sphere(100, seed=11), {"run": {"n_steps": 3, "dt": 0.05}})
    sim.run(progress=True)
    err = capsys.readouterr().err
    if "tqdm" in sys.modules:
        assert "3/3" in err
    else:
        assert "step 3/3" in err and "dE/E" in err and err.endswith("\n")
    sim.run(until=5, progress=False)
    assert capsys.readouterr().err == ""


def test_output_files_only_when_asked(tmp_path):
    base = tmp_path / "out"
    params = {"run": {"n_steps": 4, "dt": 0.05, "output": base, "output_interval": 2,
                      "checkpoint_interval": 3}}
    quiet = benzine.Simulation(sphere(100, seed=12), params)
    quiet.run(progress=False)
    assert quiet.written == [] and list(tmp_path.iterdir()) == []
    loud = benzine.Simulation(sphere(100, seed=12), params, output=True)
    loud.run(progress=False)
    want = [Path(f"{base}.000002"), Path(f"{base}.chk"), Path(f"{base}.000004")]
    assert loud.written == want and all(p.is_file() for p in want)
    # The final snapshot is the state after step 4.
    loud.write_snapshot(tmp_path / "check")
    assert (tmp_path / "check").read_bytes() == want[-1].read_bytes()


def test_comoving_run_starts_at_the_expansion_factor():
    # Einstein-de Sitter (Omega_m = 1) with G = 1: H0^2 = 8 pi / 3 (unit
    # mean density), a = (t / t1)^(2/3) with t1 = 2 / (3 H0).
    h0 = math.sqrt(8 * math.pi / 3)
    t1 = 2 / (3 * h0)
    s = sphere(200, seed=14)
    d = {"pos": s.pos, "vel": s.vel, "mass": s.mass, "eps": s.eps, "time": 0.5}
    params = {"cosmology": {"comoving": True, "hubble0": h0, "omega_matter": 1.0},
              "run": {"n_steps": 2, "dt": 0.01}}
    sim = benzine.Simulation(d, params)
    assert sim.comoving and abs(sim.a - 0.5) < 1e-12
    assert abs(sim.time / (t1 * 0.5**1.5) - 1) < 1e-12
    assert abs(sim.log["redshift"][0] - 1.0) < 1e-12
    # Velocities come back as dx/dt (stored as a^2 dx/dt inside).
    assert np.allclose(sim.particles["vel"], s.vel, rtol=1e-15, atol=0)
    rec = sim.step()
    assert abs(rec.a / ((sim.time / t1) ** (2 / 3)) - 1) < 1e-12
    assert rec.redshift is not None and abs(rec.redshift - (1 / rec.a - 1)) < 1e-12


def test_params_dict_values_are_exact():
    text = benzine.params_toml(
        {"run": {"dt": 0.1, "n_steps": np.int64(3), "eps_acc_step": np.True_,
                 "output": Path("a b/c\"d")},
         "gravity": {"theta": 1 / 3, "softening": None}}
    )
    assert "dt = 0.1\n" in text and "theta = 0.3333333333333333\n" in text
    assert "softening" not in text and 'output = "a b/c\\"d"' in text
    sim = benzine.Simulation(sphere(20, seed=2), {"run": {"dt": 1 / 3}})
    assert sim.dt == 1 / 3
    assert "dt = 0.3333333333333333" in sim.params


def run_cli(exe: Path, cwd: Path, *args: str) -> None:
    r = subprocess.run([str(exe), *args], cwd=cwd, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr


def test_toml_file_run_equals_the_cli_byte_for_byte(tmp_path):
    """A TOML file with a Tipsy input and outputs, run by Python and by
    ``benzine run`` in two copies of the folder: the same files."""
    exe = cli_binary()
    folders = [tmp_path / "py", tmp_path / "cli"]
    text = (
        '[run]\ninput = "ic.tipsy"\noutput = "snap"\nn_steps = 6\ndt = 0.0625\n'
        "output_interval = 3\ncheckpoint_interval = 4\n[gravity]\ntheta = 0.6\n"
    )
    s = sphere(1000, seed=13)
    for f in folders:
        f.mkdir()
        s.write_tipsy(f / "ic.tipsy")
        (f / "run.toml").write_text(text)
    sim = benzine.Simulation.from_file(folders[0] / "run.toml")
    assert sim.output and sim.n_steps == 6
    sim.run(progress=False)
    names = ["snap.000003", "snap.chk", "snap.000006"]
    assert sim.written == [folders[0] / n for n in names]
    run_cli(exe, folders[1], "run", "run.toml")
    for n in ("snap.000003", "snap.000006"):
        assert (folders[0] / n).read_bytes() == (folders[1] / n).read_bytes(), n
    # The checkpoints hold the same particles and clock (the parameter text
    # in them names each folder's own paths, so the files differ there).
    a = benzine.Simulation.restart(folders[0] / "snap.chk", output=False)
    b = benzine.Simulation.restart(folders[1] / "snap.chk", output=False)
    assert a.step_number == b.step_number == 4
    same_particles(a.particles, b.particles)


@pytest.fixture
def lambs_folder(tmp_path: Path) -> Path:
    """GASOLINE's layout: np/lambs_30K.param names ../lambs.00200_subsamp_30K
    (shared/ is read-only, so both are copied)."""
    if not (LAMBS.is_file() and LAMBS_PARAM.is_file()):
        pytest.skip(f"GASOLINE reference files not found under {REFERENCE}")
    (tmp_path / "np").mkdir()
    shutil.copy(LAMBS, tmp_path / LAMBS.name)
    shutil.copy(LAMBS_PARAM, tmp_path / "np" / LAMBS_PARAM.name)
    return tmp_path


def test_gasoline_param_file_forces_and_snapshot_equal_the_cli(lambs_folder):
    param = lambs_folder / "np/lambs_30K.param"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = benzine.Simulation.from_file(param)
    # bDoDensity is a GASOLINE key benzine ignores: said once, as a warning
    # attributed to this file.
    msgs = [w for w in caught if issubclass(w.category, benzine.ParameterWarning)]
    assert len(msgs) == 1 and "bDoDensity" in str(msgs[0].message)
    assert msgs[0].filename == __file__
    s = benzine.read_tipsy(lambs_folder / LAMBS.name)
    # The run starts at the header time.
    assert sim.n_steps == 0 and len(sim) == 30000 and sim.time == s.time
    sim.run()  # nSteps = 0: nothing to do
    assert sim.step_number == 0 and sim.written == []

    # nSteps = 0 is GASOLINE's force test: the forces with dSoft = 0 are the
    # library's tree gravity on the file, bit for bit (dTheta 0.7).
    acc, pot = benzine.gravity(s.pos, s.mass, 0.0)
    d = sim.dark
    assert np.array_equal(d["id"], s.id) and np.all(d["eps"] == 0.0)
    assert np.array_equal(d["acc"], acc)
    assert np.array_equal(d["pot"], pot)

    # The snapshot equals the one `benzine run` writes for the same file.
    exe = cli_binary()
    sim.write_snapshot(lambs_folder / "python.000000")
    run_cli(exe, lambs_folder / "np", "run", "lambs_30K.param")
    cli = (lambs_folder / "np/lambs_30K.000000").read_bytes()
    assert (lambs_folder / "python.000000").read_bytes() == cli
