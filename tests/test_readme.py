"""README.md: its Python example runs, its pictures exist and are small, it says how to cite and how
to install torch's CPU build; benchmarks/readme_media.py makes the pictures from a run."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def test_the_python_example_runs(capsys):
    (block,) = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert len([line for line in block.splitlines() if line.strip()]) <= 5
    exec(compile(block, "README.md python block", "exec"), {})
    reward, valid = capsys.readouterr().out.split()
    assert float(reward) > 0 and valid in ("True", "False")


def test_pictures_citation_install_and_license():
    text = README.read_text()
    pictures = re.findall(r'<img src="([^"]+)"', text)
    assert pictures[:2] == ["docs/images/demo-walk.gif", "docs/images/demo-curve.png"]
    assert text.index(pictures[0]) < text.index("## Quick start")  # the README opens with them
    for picture in pictures:
        assert 10_000 < (ROOT / picture).stat().st_size < 2_000_000, picture
    assert "--index-url https://download.pytorch.org/whl/cpu" in text
    cff = (ROOT / "CITATION.cff").read_text()
    assert "CITATION.cff" in text and "@software{glso" in text
    assert "@inproceedings{hu2022glso" in text and "@article{zhao2020robogrammar" in text
    for needle in ("cff-version: 1.2.0", 'title: "glso:', "GLSO: Grammar-guided", "RoboGrammar: Graph"):
        assert needle in cff, needle
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


def test_readme_media_films_a_runs_best_design(tmp_path, capsys):
    import importlib.util

    from glso.cli import main
    from glso.sim.render import rendering_available

    if not rendering_available():
        pytest.skip("no headless OpenGL backend here")
    db = tmp_path / "g.sqlite"
    argv = ["optimize", "--method", "random", "--task", "flat", "--budget", "2", "--fidelity", "smoke"]
    main([*argv, "--threads", "1", "--db", str(db), "--no-video"])
    spec = importlib.util.spec_from_file_location("readme_media", ROOT / "benchmarks" / "readme_media.py")
    media = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(media)
    assert media.main(["--db", str(db), "-o", str(tmp_path / "img"), "--width", "96", "--height", "72"]) == 0
    out = capsys.readouterr().out
    assert "replayed to the same score" in out  # the environment scored the stored gait as the run did
    import imageio.v3 as iio

    frames = iio.imread(tmp_path / "img" / "demo-walk.gif", index=None)
    assert frames.shape[0] == 1 + 8 // 2 and frames.shape[1:3] == (72, 96)  # smoke: 8 control steps
    assert (tmp_path / "img" / "demo-curve.png").stat().st_size > 1000
    assert media.main(["--db", str(tmp_path / "none.sqlite"), "-o", str(tmp_path / "x")]) == 2
