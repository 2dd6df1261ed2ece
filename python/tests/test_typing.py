"""The package's type information: stubs agree with the compiled module,
and the package and the example pass ``mypy --strict``."""

from __future__ import annotations

import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import benzine
import benzine._benzine as ext
from conftest import REPO

pytest.importorskip("mypy", reason="mypy is not installed (pip install mypy)")


def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    # Run outside python/, whose benzine/ lacks the compiled module.
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True,
        timeout=300,
    )


def test_stubtest_finds_stubs_and_module_consistent(tmp_path):
    r = run(["mypy.stubtest", "benzine", "--mypy-config-file", "/dev/null"], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr


def test_stub_signatures_match_runtime_text_signatures():
    """An independent check of what stubtest checks: every function of the
    extension is in the stub with the same parameter names in order."""
    stub = Path(ext.__file__).with_name("_benzine.pyi")
    if not stub.is_file():
        pytest.fail(f"the wheel lacks {stub.name}")
    ns: dict[str, object] = {}
    src = stub.read_text().replace("...", "pass")
    exec(compile(src, str(stub), "exec"), ns)
    classes = 0
    for name in ext.__all__:
        obj = getattr(ext, name)
        if inspect.isclass(obj):
            # A class: every public method and property of the runtime
            # class is in the stub's, methods with the same parameters.
            classes += 1
            stub_cls = ns[name]
            public = [m for m in vars(obj) if not m.startswith("_")] + ["__len__"]
            for m in public:
                if not hasattr(obj, m):
                    continue
                assert m in vars(stub_cls), f"{name}.{m}"
                runtime_attr = inspect.getattr_static(obj, m)
                stub_attr = inspect.getattr_static(stub_cls, m)
                if not callable(getattr(obj, m)) or isinstance(runtime_attr, property):
                    assert isinstance(stub_attr, property), f"{name}.{m}"
                    continue
                stub_params = list(inspect.signature(getattr(stub_cls, m)).parameters)
                runtime_params = list(inspect.signature(getattr(obj, m)).parameters)
                assert stub_params == runtime_params, f"{name}.{m}"
            continue
        if not callable(obj):
            assert name in ns.get("__annotations__", {}) or name in ns, name
            continue
        stub_params = list(inspect.signature(ns[name]).parameters)  # type: ignore[arg-type]
        runtime_params = list(inspect.signature(obj).parameters)
        assert stub_params == runtime_params, name
    assert classes >= 1  # benzine._benzine.Simulation


def test_package_typed_marker_and_public_names():
    root = Path(benzine.__file__).parent
    assert (root / "py.typed").is_file()
    for name in benzine.__all__:
        assert hasattr(benzine, name), name


def test_mypy_strict_package(tmp_path):
    r = run(["mypy", "--strict", "--cache-dir", str(tmp_path / "cache"), "-p", "benzine"], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize("name", ["plot_plummer.py", "run_plummer.py"])
def test_mypy_strict_example(tmp_path, name):
    example = REPO / "examples" / name
    if not example.is_file():
        pytest.skip(f"{example} not found (not a full checkout)")
    r = run(["mypy", "--strict", "--cache-dir", str(tmp_path / "cache"), str(example)], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
