"""benchmarks/check_versions.py: the pinned numerical stack of committed results."""

from __future__ import annotations

import importlib.util
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def load():
    spec = importlib.util.spec_from_file_location("check_versions", ROOT / "benchmarks" / "check_versions.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_shipped_constraints_pin_the_numerical_stack():
    pins = load().read_pins(ROOT / "constraints.txt")
    assert {"mujoco", "numpy", "torch", "botorch", "gpytorch"} <= set(pins)


def test_matches_and_mismatches(tmp_path, capsys):
    check = load()
    numpy, mujoco = metadata.version("numpy"), metadata.version("mujoco")
    good = tmp_path / "good.txt"
    good.write_text(f"# a comment\nnumpy=={numpy}  # trailing\n\nmujoco == {mujoco}\n")
    assert check.main(["x", str(good)]) == 0
    assert "all 2 pinned packages match" in capsys.readouterr().out
    bad = tmp_path / "bad.txt"
    bad.write_text(f"numpy=={numpy}.99\nno-such-package-glso==1.0\n")
    assert check.main(["x", str(bad)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"numpy: {numpy} installed, bad.txt pins {numpy}.99"
    assert err[1].startswith("no-such-package-glso: not installed")
    malformed = tmp_path / "malformed.txt"
    malformed.write_text("numpy>=1\n")
    with pytest.raises(SystemExit, match=r"malformed\.txt:1: expected name==version"):
        check.main(["x", str(malformed)])
    assert check.main(["x", str(tmp_path / "missing.txt")]) == 1
