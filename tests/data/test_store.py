"""Dataset files: round trip, byte-reproducible writes, validation errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from glso.data.store import (
    CONTACT_SIZE,
    Dataset,
    DatasetError,
    concatenate,
    from_records,
    load_dataset,
    read_npz,
    save_dataset,
    write_npz,
)
from glso.design.encoding import vocabulary_for_grammar
from glso.grammar.loader import load_grammar


@pytest.fixture(scope="module")
def vocab():
    return vocabulary_for_grammar(load_grammar(None))


def _small(vocab, contacts=True) -> Dataset:
    trees = [([-1, 0, 0, 1], [14, 28, 29, 12]), ([-1], [14]), ([-1, 0], [14, 17])]
    rules = [[0, 7, 2], [], [0, 1, 3]]
    hashes = ["00000000000000ff", "8000000000000001", 3]
    c = np.arange(3 * CONTACT_SIZE, dtype=np.float32).reshape(3, CONTACT_SIZE) if contacts else None
    return from_records(
        trees, rules, hashes, c, {"kind": "grammar", "vocabulary": vocab.to_dict(), "x": [1, 2]}
    )


def test_roundtrip(vocab, tmp_path):
    ds = _small(vocab)
    path = save_dataset(ds, tmp_path / "d.npz")
    back = load_dataset(path)
    assert len(back) == 3 and back.has_contacts and back.kind == "grammar"
    p, lab = back.tree(0)
    assert p.tolist() == [-1, 0, 0, 1] and lab.tolist() == [14, 28, 29, 12]
    assert back.rule_sequence(0) == (0, 7, 2) and back.rule_sequence(1) == ()
    assert back.hash_hex(1) == "8000000000000001" and back.hash_hex(2) == "0000000000000003"
    assert np.array_equal(back.contacts, ds.contacts)
    assert back.vocabulary == vocab
    assert back.metadata["x"] == [1, 2] and back.metadata["designs"] == 3
    assert [list(t) for t in back.labels] == [[14, 28, 29, 12], [14], [14, 17]]
    assert back.parents[-1].tolist() == [-1, 0]
    assert back.node_counts().tolist() == [4, 1, 2]
    assert back.node_count_histogram() == {1: 1, 2: 1, 4: 1}
    hist = back.label_histogram()
    assert len(hist) == 42 and hist[14] == 3
    # plain numpy reads it too
    with np.load(path) as npz:
        assert json.loads(npz["metadata"].tobytes())["format"] == "glso-dataset"
        assert npz["offsets"].tolist() == [0, 4, 5, 7]


def test_same_content_same_bytes(vocab, tmp_path):
    a = save_dataset(_small(vocab), tmp_path / "a.npz")
    b = save_dataset(_small(vocab), tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    assert not list(tmp_path.glob(".*.tmp"))


def test_no_contacts_and_concatenate(vocab, tmp_path):
    ds = _small(vocab, contacts=False)
    back = load_dataset(save_dataset(ds, tmp_path / "r.npz"))
    assert back.contacts is None and not back.metadata["has_contacts"]
    both = concatenate([ds, ds], ds.metadata)
    assert len(both) == 6 and both.offsets.tolist() == [0, 4, 5, 7, 11, 12, 14]
    assert both.rule_offsets.tolist() == [0, 3, 3, 6, 9, 9, 12]
    load_dataset(save_dataset(both, tmp_path / "b.npz"))
    with pytest.raises(DatasetError):
        concatenate([ds, _small(vocab)], ds.metadata)
    with pytest.raises(DatasetError, match="out of range"):
        back.tree(3)


def test_bad_files(vocab, tmp_path):
    with pytest.raises(DatasetError, match="no such file"):
        load_dataset(tmp_path / "missing.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(DatasetError, match="not a glso dataset"):
        load_dataset(tmp_path / "text.npz")
    with pytest.raises(DatasetError, match="is a directory"):
        load_dataset(tmp_path)
    np.save(tmp_path / "array.npy", np.arange(3))
    with pytest.raises(DatasetError, match=r"array\.npy: not a glso dataset file \(a single \.npy array"):
        load_dataset(tmp_path / "array.npy")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(DatasetError, match="no metadata"):
        load_dataset(tmp_path / "other.npz")

    arrays = read_npz(save_dataset(_small(vocab), tmp_path / "good.npz"))

    def variant(name, **changes):
        meta = json.loads(arrays["metadata"].tobytes())
        meta.update(changes.pop("meta", {}))
        out = dict(arrays, metadata=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        out.update(changes)
        write_npz(tmp_path / name, out)
        return tmp_path / name

    with pytest.raises(DatasetError, match="version 2 is not supported"):
        load_dataset(variant("v2.npz", meta={"version": 2}))
    with pytest.raises(DatasetError, match="format"):
        load_dataset(variant("fmt.npz", meta={"format": "something"}))
    with pytest.raises(DatasetError, match="trees"):
        load_dataset(variant("par.npz", parents=np.array([-1, 0, 3, 1, -1, -1, 0], dtype=np.int16)))
    with pytest.raises(DatasetError, match="vocabulary"):
        load_dataset(variant("lab.npz", labels=np.array([14, 28, 29, 99, 14, 14, 17], dtype=np.int16)))
    with pytest.raises(DatasetError, match="dtype"):
        load_dataset(variant("dt.npz", labels=np.array([14, 28, 29, 12, 14, 14, 17], dtype=np.int64)))
    with pytest.raises(DatasetError, match="designs"):
        load_dataset(variant("n.npz", meta={"designs": 4}))
    bad = dict(arrays)
    del bad["hashes"]
    write_npz(tmp_path / "nohash.npz", bad)
    with pytest.raises(DatasetError, match="hashes"):
        load_dataset(tmp_path / "nohash.npz")
