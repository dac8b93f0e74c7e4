"""``glso collect`` / ``glso dataset info|sample`` as a user runs them, bad input included."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from glso.cli import main
from glso.data.store import load_dataset, read_npz, write_npz
from glso.design.canonical import design_hash
from glso.design.design_file import load_design
from glso.design.mjcf import robot_to_mjcf
from glso.design.robot import build_robot


def run(args, capsys):
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = exc.code or 0
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def grammar_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "g.npz"
    main(["collect", "--n", "6", "--seed", "3", "-o", str(path), "--workers", "1", "--chunk-size", "2"])
    return path


def test_collect_and_info_json(grammar_file, capsys):
    code, out, _ = run(["dataset", "info", str(grammar_file), "--json"], capsys)
    assert code == 0
    info = json.loads(out)
    for key in ("designs", "unique", "vocabulary", "has_contacts"):
        assert key in info
    assert info["designs"] == 6 and 1 <= info["unique"] <= 6
    assert info["vocabulary"] == 42 and info["has_contacts"] is True
    assert info["kind"] == "grammar" and len(info["label_histogram"]) == 42
    assert sum(info["label_histogram"]) == sum(int(k) * v for k, v in info["node_count_histogram"].items())
    assert list(info["rejections"])[:3] == ["nonterminal", "too_few_links", "self_collision"]
    code, out, _ = run(["dataset", "info", str(grammar_file)], capsys)
    assert code == 0 and "unique" in out and "rejections" in out and "too_few_links" in out


def test_sample_back_to_design(grammar_file, tmp_path, capsys):
    ds = load_dataset(grammar_file)
    design = tmp_path / "d.json"
    code, _, err = run(["dataset", "sample", str(grammar_file), "--index", "5", "-o", str(design)], capsys)
    assert code == 0, err
    loaded = load_design(design)
    assert design_hash(loaded.graph) == ds.hash_hex(5)
    assert loaded.rules == ds.rule_sequence(5)
    mujoco.MjModel.from_xml_string(robot_to_mjcf(build_robot(loaded.graph)))


def test_random_topology_cli(tmp_path, capsys):
    path = tmp_path / "r.npz"
    code, _, err = run(["collect", "--n", "50", "--seed", "1", "-o", str(path), "--random-topology"], capsys)
    assert code == 0, err
    code, out, _ = run(["dataset", "info", str(path), "--json"], capsys)
    info = json.loads(out)
    assert info["designs"] == 50 and info["has_contacts"] is False and info["kind"] == "random"
    design = tmp_path / "r.json"
    for index in (0, 49):
        code, _, err = run(["dataset", "sample", str(path), "-i", str(index), "-o", str(design)], capsys)
        assert code == 0, err


def test_bad_input_one_line_errors(grammar_file, tmp_path, capsys):
    out_json = str(tmp_path / "x.json")
    cases = [
        ["dataset", "info", str(tmp_path / "missing.npz")],
        ["dataset", "sample", str(grammar_file), "--index", "6", "-o", out_json],
        ["dataset", "sample", str(grammar_file), "--index", "-1", "-o", out_json],
        ["collect", "--n", "0", "-o", str(tmp_path / "z.npz")],
        ["collect", "--n", "2", "-o", str(tmp_path / "z.npz"), "--grammar", str(tmp_path / "nope.dot")],
    ]
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    cases.append(["dataset", "info", str(tmp_path / "junk.npz")])
    arrays = read_npz(grammar_file)
    meta = json.loads(arrays["metadata"].tobytes())
    meta["version"] = 99
    arrays["metadata"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    write_npz(tmp_path / "v99.npz", arrays)
    cases.append(["dataset", "info", str(tmp_path / "v99.npz")])
    for args in cases:
        code, _, err = run(args, capsys)
        assert code == 2, args
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, err)
    assert "out of range" in run(cases[1], capsys)[2]
    assert "version 99" in run(cases[-1], capsys)[2]


def test_collect_checks_the_output_before_collecting(tmp_path, capsys):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    bad_file = tmp_path / "afile" / "x.npz"
    for output, message in [
        (tmp_path / "adir", f"{tmp_path / 'adir'}: is a directory, expected a dataset file name (.npz)"),
        (bad_file, f"{bad_file}: {tmp_path / 'afile'} is not a directory"),
        (tmp_path / "data.bin", f"{tmp_path / 'data.bin'}: expected a dataset file name ending in .npz"),
    ]:
        code, _, err = run(["collect", "--n", "2", "-o", str(output), "--random-topology", "-q"], capsys)
        assert code == 2 and err.strip() == f"error: -o: {message}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]  # no parts folder left behind


def test_collect_refuses_an_address_without_the_ray_backend(tmp_path, capsys):
    """``--address`` goes with ``--backend ray`` (as on ``optimize`` and ``study``): one line, exit 2,
    nothing written; an unknown backend likewise."""
    for extra, message in [
        (
            ["--address", "127.0.0.1:6379"],
            "error: --address goes with --backend ray (a Ray cluster's address)",
        ),
        (["--backend", "slurm"], "error: --backend slurm: expected one of local, ray"),
    ]:
        args = ["collect", "--n", "2", "-o", str(tmp_path / "d.npz"), "--random-topology", "-q", *extra]
        code, out, err = run(args, capsys)
        assert code == 2 and err.strip() == message and out == ""
    assert list(tmp_path.iterdir()) == []


def test_merge_datasets(grammar_file, tmp_path, capsys):
    other = tmp_path / "g2.npz"
    main(["collect", "--n", "3", "--seed", "4", "-o", str(other), "--workers", "1"])
    merged = tmp_path / "m.npz"
    code, out, err = run(["dataset", "merge", str(grammar_file), str(other), "-o", str(merged)], capsys)
    assert code == 0, err
    a, b, m = load_dataset(grammar_file), load_dataset(other), load_dataset(merged)
    assert len(m) == 9 and "9 designs from 2 files" in out
    for i in range(6):
        assert np.array_equal(m.tree(i)[1], a.tree(i)[1]) and m.rule_sequence(i) == a.rule_sequence(i)
    for i in range(3):
        assert np.array_equal(m.tree(6 + i)[0], b.tree(i)[0]) and m.hash_hex(6 + i) == b.hash_hex(i)
    assert np.array_equal(m.contacts, np.concatenate([a.contacts, b.contacts]))
    c = m.metadata["collection"]
    assert c["seed"] == [3, 4] and len(c["sources"]) == 2
    assert c["attempts"] == a.metadata["collection"]["attempts"] + b.metadata["collection"]["attempts"]
    code, out, _ = run(["dataset", "info", str(merged), "--json"], capsys)
    assert code == 0 and json.loads(out)["designs"] == 9
    # refused: random-topology data with grammar data, an existing output, a single file
    rnd = tmp_path / "r.npz"
    main(["collect", "--n", "5", "--seed", "1", "-o", str(rnd), "--random-topology"])
    capsys.readouterr()
    code, _, err = run(
        ["dataset", "merge", str(grammar_file), str(rnd), "-o", str(tmp_path / "x.npz")], capsys
    )
    assert code != 0 and "r.npz: kind differs" in err and len(err.strip().splitlines()) == 1
    code, _, err = run(["dataset", "merge", str(grammar_file), str(other), "-o", str(merged)], capsys)
    assert code != 0 and "exists" in err
    code, _, err = run(["dataset", "merge", str(grammar_file), "-o", str(tmp_path / "y.npz")], capsys)
    assert code != 0 and "at least two" in err


def test_head_keeps_a_prefix(grammar_file, tmp_path, capsys):
    out_file = tmp_path / "h.npz"
    code, out, err = run(["dataset", "head", str(grammar_file), "--n", "4", "-o", str(out_file)], capsys)
    assert code == 0, err
    assert "the first 4 of 6 designs" in out
    full, part = load_dataset(grammar_file), load_dataset(out_file)
    assert len(part) == 4
    for i in range(4):
        assert np.array_equal(part.tree(i)[0], full.tree(i)[0])
        assert np.array_equal(part.tree(i)[1], full.tree(i)[1])
        assert part.rule_sequence(i) == full.rule_sequence(i) and part.hash_hex(i) == full.hash_hex(i)
    assert np.array_equal(part.contacts, full.contacts[:4])
    assert part.metadata["subset"] == {"file": grammar_file.name, "first": 4, "of": 6}
    assert part.metadata["collection"] == full.metadata["collection"]
    # the whole file is a prefix of itself; info shows which part a prefix is
    whole = ["dataset", "head", str(grammar_file), "--n", "6", "-o", str(tmp_path / "all.npz")]
    code, _, err = run(whole, capsys)
    assert code == 0, err
    assert len(load_dataset(tmp_path / "all.npz")) == 6
    code, out, _ = run(["dataset", "info", str(out_file), "--json"], capsys)
    assert code == 0 and json.loads(out)["subset"] == {"file": grammar_file.name, "first": 4, "of": 6}
    # refused in one line, nothing written: too many, zero, an existing or non-.npz output
    for n, target, message in (
        ("7", tmp_path / "a.npz", "--n must be 1 to 6"),
        ("0", tmp_path / "b.npz", "--n must be 1 to 6"),
        ("2", out_file, "exists"),
        ("2", tmp_path / "c.zip", "ending in .npz"),
    ):
        code, _, err = run(["dataset", "head", str(grammar_file), "--n", n, "-o", str(target)], capsys)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
        assert target == out_file or not target.exists()
