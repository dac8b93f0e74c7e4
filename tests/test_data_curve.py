"""benchmarks/results/data-5e5/curve.sh: the data-size curve's runner, at a tiny size."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from glso.data.collect import CollectSpec, collect
from glso.data.store import load_dataset

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "results" / "data-5e5" / "curve.sh"

pytestmark = pytest.mark.skipif(shutil.which("glso") is None, reason="the glso command is not installed")


def run(data: Path, out: Path, *sizes: int) -> subprocess.CompletedProcess:
    env = {**os.environ, "STEPS": "3", "EVAL_N": "4", "OUT": str(out)}
    return subprocess.run(
        ["sh", str(SCRIPT), str(data), *map(str, sizes)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_curve_trains_each_prefix_measures_it_and_skips_it_after(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    collect(data / "grammar-s100.npz", CollectSpec(n=12, seed=100))
    collect(data / "heldout2k.npz", CollectSpec(n=4, seed=900))
    out = tmp_path / "curve"
    first = run(data, out, 8)
    assert first.returncode == 0, first.stderr
    prefix = load_dataset(data / "grammar-first8.npz")
    whole = load_dataset(data / "grammar-s100.npz")
    assert len(prefix) == 8
    assert list(prefix.hashes) == list(whole.hashes[:8])
    assert (data / "curve-8.pt").is_file()
    result = json.loads((out / "eval-8.json").read_text())
    assert 0.0 <= result["reconstruction"] <= 1.0
    assert result["split"] == "all"  # the held-out file is measured whole
    stamps = [(p, p.stat().st_mtime_ns) for p in (out / "eval-8.json", data / "curve-8.pt")]
    again = run(data, out, 8)
    assert again.returncode == 0, again.stderr
    assert "8: evaluated" in again.stdout
    assert [(p, p.stat().st_mtime_ns) for p, _ in stamps] == stamps  # nothing trained or measured again


def test_curve_refuses_a_size_whose_pieces_are_missing(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    collect(data / "grammar-s100.npz", CollectSpec(n=4, seed=100))
    done = run(data, tmp_path / "curve", 150000)
    assert done.returncode != 0
    assert "grammar-s101.npz" in done.stderr
    assert not list((tmp_path / "curve").glob("eval-*"))


def test_curve_leaves_no_evaluation_behind_when_the_measurement_fails(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    collect(data / "grammar-s100.npz", CollectSpec(n=6, seed=100))  # no heldout2k.npz beside it
    done = run(data, tmp_path / "curve", 6)
    assert done.returncode != 0
    assert "heldout2k.npz" in done.stderr
    assert list((tmp_path / "curve").iterdir()) == []


PIECES = ROOT / "benchmarks" / "results" / "data-5e5" / "pieces.sh"


def test_pieces_makes_each_missing_file_with_its_own_command_and_checks_digests(tmp_path):
    # a stand-in glso that writes its arguments into the output file: every command is seen, quickly
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    stub = bin_dir / "glso"
    stub.write_text('#!/bin/sh\nout=""\nprev=""\nfor a; do [ "$prev" = "-o" ] && out=$a; prev=$a; done\n'
                    'echo "$@" > "$out"\n')  # fmt: skip
    stub.chmod(0o755)
    data = tmp_path / "data"
    data.mkdir()
    heldout = data / "heldout2k.npz"  # present: checked, not made again
    heldout.write_text("not the collection\n")
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}
    names = ["grammar-s103.npz", "random-s100.npz", "heldout2k.npz"]
    done = subprocess.run(["sh", str(PIECES), str(data), *names], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert done.returncode == 1  # every digest differs from the recorded one
    assert (data / "grammar-s103.npz").read_text().split()[:6] == [
        "collect", "--n", "100000", "--seed", "103", "--workers"
    ]  # fmt: skip
    assert "--random-topology --workers 2" in (data / "random-s100.npz").read_text()
    assert heldout.read_text() == "not the collection\n"
    for name in names:
        assert f"{name}: digest " in done.stdout
    sums = (PIECES.parent / "SHA256SUMS").read_text().split()
    assert sums[1::2] == [f"grammar-s{s}.npz" for s in range(100, 105)] + ["heldout2k.npz", "random-s100.npz"]
    bad = subprocess.run(["sh", str(PIECES), str(data), "nosuch.npz"], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert bad.returncode != 0 and "nosuch.npz: not a file of SHA256SUMS" in bad.stderr


def test_pieces_digests_are_the_readme_s():
    import re

    readme = (PIECES.parent / "README.md").read_text()
    recorded = dict(re.findall(r"\| `([\w-]+\.npz)`[^\n]*`([0-9a-f]{64})` \|", readme))
    sums = dict(line.split()[::-1] for line in (PIECES.parent / "SHA256SUMS").read_text().splitlines())
    assert recorded == sums
