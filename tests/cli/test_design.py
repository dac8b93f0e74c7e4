"""The design-space commands, run the way a user runs them (including bad input)."""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import pytest

from glso.cli import main
from tests.conftest import APR24, README_SEQUENCES


def run(args, capsys):
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = exc.code or 0
    out, err = capsys.readouterr()
    return code, out, err


def test_grammar_show_default_and_files(capsys):
    code, out, _ = run(["grammar", "show", "--json"], capsys)
    assert code == 0
    info = json.loads(out)
    assert len(info["rules"]) == 20
    assert info["rules"][2]["name"] == "make_body_with_legs"
    if APR24.exists():
        code, out, _ = run(["grammar", "show", str(APR24)], capsys)
        assert code == 0 and "make_body_with_legs" in out


def test_derive_inspect_export(tmp_path, capsys):
    design = tmp_path / "ridged.json"
    seq = ",".join(map(str, README_SEQUENCES["ridged"]))
    code, out, _ = run(["derive", "--rules", seq, "-o", str(design)], capsys)
    assert code == 0 and design.exists()
    code, out, _ = run(["inspect", str(design), "--json"], capsys)
    info = json.loads(out)
    assert {"nodes", "links", "hinges", "mass", "hash"} <= info.keys()
    assert (info["nodes"], info["links"], info["hinges"]) == (10, 17, 12)
    from glso.design.design_file import load_design
    from glso.design.robot import build_robot

    links = build_robot(load_design(design).graph).links
    limbs = sum(link.length for link in links if link.radius != 0.045)  # limb density is 1 kg/m
    assert info["mass"] == pytest.approx(0.45 + limbs)
    mjcf = tmp_path / "r.xml"
    assert run(["export", str(design), "--format", "mjcf", "-o", str(mjcf)], capsys)[0] == 0
    model = mujoco.MjModel.from_xml_path(str(mjcf))
    assert model.nu == 12
    urdf = tmp_path / "r.urdf"
    assert run(["export", str(design), "--format", "urdf", "-o", str(urdf)], capsys)[0] == 0
    assert "<robot" in urdf.read_text()


def test_sample_is_seeded(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run(["sample", "--n", "4", "--seed", "3", "-o", str(a)], capsys)[0] == 0
    assert run(["sample", "--n", "4", "--seed", "3", "-o", str(b)], capsys)[0] == 0
    files = sorted(p.name for p in a.iterdir())
    assert len(files) == 4
    assert all((a / f).read_text() == (b / f).read_text() for f in files)


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["derive", "--rules", "0,5", "-o", "{tmp}/x.json"],
            "step 1: rule 5 (end_limb) has no applicable match",
        ),
        (["derive", "--rules", "0,x", "-o", "{tmp}/x.json"], "--rules: 'x' is not a rule index"),
        (["derive", "--rules", "0", "-o", "{tmp}/x.json"], "non-terminal"),
        (["inspect", "{tmp}/missing.json"], "missing.json: no such file"),
        (["grammar", "show", "{tmp}/missing.dot"], "missing.dot: no such file"),
        (["grammar", "show", "{tmp}/bad.dot"], "bad.dot:1:"),
        (["export", "{tmp}/bad.json", "--format", "mjcf", "-o", "{tmp}/o.xml"], "bad.json:1:"),
        (["export", "{tmp}/ok.json", "--format", "sdf", "-o", "{tmp}/o.xml"], "expected mjcf or urdf"),
        (["derive", "--rules", "0,7,6,3", "-o", "{tmp}/x.txt"], "-o: {tmp}/x.txt: expected a .json file"),
        (["export", "{tmp}/ok.json", "-f", "mjcf", "-o", "{tmp}/x.png"], "x.png: expected a .xml file name"),
        (["export", "{tmp}/ok.json", "-f", "urdf", "-o", "{tmp}/x.xml"], "x.xml: expected a .urdf file"),
        (["export", "{tmp}/ok.json", "-f", "mjcf", "-o", "{tmp}"], "is a directory, expected a .xml file"),
    ],
)
def test_bad_input_gives_one_line_error(tmp_path, capsys, args, message):
    (tmp_path / "bad.dot").write_text("digraph r { subgraph L { a [shape=sphere] } }")
    (tmp_path / "bad.json").write_text("{nope")
    run(["derive", "--rules", "0,7,6,3", "-o", str(tmp_path / "ok.json")], capsys)
    code, _out, err = run([a.format(tmp=tmp_path) for a in args], capsys)
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert message.format(tmp=tmp_path) in lines[0]
    assert not list(tmp_path.glob("x.*"))


def test_console_script_runs():
    proc = subprocess.run(
        [sys.executable, "-m", "glso", "--help"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0 and "derive" in proc.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["export", "x.json", "-o", "o.xml"],  # missing required option
        ["inspect", "x.json", "--bogus"],  # unknown option
        ["nosuchcommand"],
        ["sample", "--n", "0", "-o", "d"],  # out of range
        ["sample", "--n", "abc", "-o", "d"],  # not an integer
        ["derive", "--rules", "0,,1", "-o", "x.json"],  # empty entry
    ],
)
def test_usage_errors_are_one_line(capsys, args):
    code, _out, err = run(args, capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert "Traceback" not in err


def test_writing_to_a_folder_is_a_clear_error(tmp_path, capsys):
    code, _, err = run(["derive", "--rules", "0,7,6,3", "-o", str(tmp_path)], capsys)
    assert code == 2 and "is a directory" in err and err.count("\n") == 1


def test_bare_glso_prints_help(capsys):
    code, out, _ = run([], capsys)
    assert code == 0 and "Usage" in out
