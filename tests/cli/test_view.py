"""``glso view``'s options: checked before any work, one ``error:`` line and exit 2 each."""

from __future__ import annotations

import numpy as np
import pytest

from tests.cli.test_evaluate import design_path, run  # noqa: F401 (a fixture)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--port", "70000"], "--port 70000: expected 0"),
        (["--port", "-1"], "--port -1: expected 0"),
        (["--stop-after", "0"], "--stop-after 0.0: expected a positive number of minutes"),
        (["--seed", "-1"], "--seed"),
        (["--fidelity", "best"], "best"),
        (["--task", "moon"], "moon"),
        (["--inputs", "missing.npy"], "missing.npy: no such file"),
    ],
)
def test_bad_options_are_one_error_line(capsys, design_path, tmp_path, monkeypatch, argv, message):  # noqa: F811
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "view", str(design_path), *argv)
    assert code == 2 and err.startswith("error: ") and message in err and err.count("\n") == 1
    assert "serving on" not in out and list(tmp_path.iterdir()) == []


def test_inputs_of_another_design_are_refused_naming_the_file(capsys, design_path, tmp_path):  # noqa: F811
    bad = tmp_path / "inputs.npy"
    np.save(bad, np.zeros((1, 5)))
    code, _, err = run(capsys, "view", str(design_path), "--inputs", str(bad))
    assert code == 2 and err.startswith(f"error: {bad}: ")


def test_missing_web_viewer_is_one_line(capsys, design_path, monkeypatch):  # noqa: F811
    import sys

    monkeypatch.setitem(sys.modules, "mujoco.studio", None)
    code, _, err = run(capsys, "view", str(design_path))
    assert code == 2 and "pip install 'glso[view]'" in err and err.count("\n") == 1


def test_help_states_the_default_fidelity_and_why(capsys):
    code, out, _ = run(capsys, "view", "--help")
    text = " ".join(out.replace("│", " ").split())  # rich's boxes and line breaks
    assert code == 0 and "fast by default" in text and "127.0.0.1" in text
