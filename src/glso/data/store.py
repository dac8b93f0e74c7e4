"""Design datasets on disk: format ``glso-dataset``, version 1 (documented in ``docs/datasets.md``).

A dataset file is a NumPy ``.npz`` archive (a zip of ``.npy`` members, stored uncompressed, with fixed
member timestamps so the same content always gives the same bytes). ``numpy.load`` reads it; so does
``load_dataset``, which also validates it. Members (N designs, M links in all, R rules in all):

==================  =============  ===========================================================
``metadata``        uint8 (K,)     UTF-8 JSON object (see below)
``offsets``         int64 (N+1,)   design i's links are ``offsets[i]:offsets[i+1]`` of the next two
``parents``         int16 (M,)     parent of each link within its design (-1 for the root)
``labels``          int16 (M,)     vocabulary label of each link
``rule_offsets``    int64 (N+1,)   design i's rule sequence is ``rule_offsets[i]:rule_offsets[i+1]``
``rules``           int16 (R,)     rule indices (none for random-topology data)
``hashes``          uint64 (N,)    canonical design hash (``glso.design.canonical``) as an integer
``contacts``        float32 (N,16) contact features, grammar data only
==================  =============  ===========================================================

Metadata keys: ``format`` ("glso-dataset"), ``version`` (1), ``kind`` ("grammar" or "random"),
``designs``, ``has_contacts``, ``vocabulary`` (``Vocabulary.to_dict``), ``grammar`` ({name, hash,
source}), ``collection`` (n, seed, workers, worker seeds, filters and feature settings, rejection counts
by reason, attempts, glso version), ``subset`` (only in a prefix of a collection made by ``head``: file,
first, of). Readers must ignore unknown keys.
"""

from __future__ import annotations

import itertools
import json
import os
import tokenize
import zipfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from glso.design.encoding import Vocabulary
from glso.errors import GlsoError
from glso.output import atomic_write

FORMAT = "glso-dataset"
VERSION = 1
CONTACT_SIZE = 16
#: Members every dataset has (``contacts`` is present exactly when ``has_contacts``).
_MEMBERS = ("metadata", "offsets", "parents", "labels", "rule_offsets", "rules", "hashes")
_DTYPES = {
    "offsets": np.int64,
    "parents": np.int16,
    "labels": np.int16,
    "rule_offsets": np.int64,
    "rules": np.int16,
    "hashes": np.uint64,
    "contacts": np.float32,
}
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class DatasetError(GlsoError):
    """A dataset file is missing, malformed or of an unsupported version."""


class Ragged(Sequence[np.ndarray]):
    """Per-design slices of one flat array: ``ragged[i]`` is design i's part (a view)."""

    __slots__ = ("flat", "offsets")

    def __init__(self, flat: np.ndarray, offsets: np.ndarray) -> None:
        self.flat = flat
        self.offsets = offsets

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def __getitem__(self, i: int) -> np.ndarray:  # type: ignore[override]
        n = len(self)
        if not -n <= i < n:
            raise IndexError(i)
        i %= n
        return self.flat[self.offsets[i] : self.offsets[i + 1]]

    def __iter__(self) -> Iterator[np.ndarray]:
        flat, off = self.flat, self.offsets.tolist()
        for a, b in itertools.pairwise(off):
            yield flat[a:b]

    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)


@dataclass
class Dataset:
    """A loaded (or assembled) dataset; arrays as in the module docstring."""

    offsets: np.ndarray
    flat_parents: np.ndarray
    flat_labels: np.ndarray
    rule_offsets: np.ndarray
    flat_rules: np.ndarray
    hashes: np.ndarray
    contacts: np.ndarray | None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.offsets) - 1

    # views ------------------------------------------------------------------------------------
    @property
    def parents(self) -> Ragged:
        return Ragged(self.flat_parents, self.offsets)

    @property
    def labels(self) -> Ragged:
        return Ragged(self.flat_labels, self.offsets)

    @property
    def rules(self) -> Ragged:
        return Ragged(self.flat_rules, self.rule_offsets)

    @property
    def kind(self) -> str:
        return str(self.metadata.get("kind", "grammar"))

    @property
    def has_contacts(self) -> bool:
        return self.contacts is not None

    @property
    def vocabulary(self) -> Vocabulary:
        cached = self.__dict__.get("_vocab")
        if cached is None:
            cached = Vocabulary.from_dict(self.metadata["vocabulary"])
            self.__dict__["_vocab"] = cached
        return cached

    @property
    def grammar_name(self) -> str | None:
        return (self.metadata.get("grammar") or {}).get("name")

    @property
    def grammar_hash(self) -> str | None:
        return (self.metadata.get("grammar") or {}).get("hash")

    def tree(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(parents, labels) of design i."""
        self._check_index(i)
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        return self.flat_parents[a:b], self.flat_labels[a:b]

    def rule_sequence(self, i: int) -> tuple[int, ...]:
        self._check_index(i)
        a, b = int(self.rule_offsets[i]), int(self.rule_offsets[i + 1])
        return tuple(int(r) for r in self.flat_rules[a:b])

    def hash_hex(self, i: int) -> str:
        self._check_index(i)
        return f"{int(self.hashes[i]):016x}"

    def _check_index(self, i: int) -> None:
        if not 0 <= i < len(self):
            raise DatasetError(f"index {i} is out of range (the dataset has {len(self)} designs)")

    # statistics -------------------------------------------------------------------------------
    def node_counts(self) -> np.ndarray:
        return np.diff(self.offsets)

    def unique_count(self) -> int:
        return len(np.unique(self.hashes))

    def label_histogram(self) -> np.ndarray:
        return np.bincount(self.flat_labels.astype(np.int64), minlength=self.vocabulary.size)

    def node_count_histogram(self) -> dict[int, int]:
        counts = np.bincount(self.node_counts())
        return {int(k): int(v) for k, v in enumerate(counts) if v}


def dataset_summary(ds: Dataset, file: str | os.PathLike[str]) -> dict[str, Any]:
    """What ``glso dataset info`` shows: size, unique designs, vocabulary, grammar, collection
    settings, rejection counts in filter order, label and node-count histograms, links per design."""
    collection = ds.metadata.get("collection", {})
    counts = dict(collection.get("rejections", {}))
    order = (collection.get("filters") or {}).get("order", [])
    rejections = {reason: counts.pop(reason) for reason in order if reason in counts}
    rejections.update(sorted(counts.items()))
    links = ds.node_counts()
    return {
        "file": str(file),
        "format": ds.metadata.get("format"),
        "version": ds.metadata.get("version"),
        "kind": ds.kind,
        "designs": len(ds),
        "unique": ds.unique_count(),
        "vocabulary": ds.vocabulary.size,
        "vocabulary_numbering": ds.vocabulary.numbering,
        "has_contacts": ds.has_contacts,
        "grammar": ds.metadata.get("grammar"),
        "seed": collection.get("seed"),
        "workers": collection.get("workers"),
        "subset": ds.metadata.get("subset"),
        "attempts": collection.get("attempts"),
        "rejections": rejections,
        "label_histogram": [int(c) for c in ds.label_histogram()],
        "node_count_histogram": {str(k): v for k, v in ds.node_count_histogram().items()},
        "links": {
            "min": int(links.min()) if len(ds) else 0,
            "mean": float(links.mean()) if len(ds) else 0.0,
            "max": int(links.max()) if len(ds) else 0,
        },
    }


def hash_to_int(hex_hash: str) -> int:
    return int(hex_hash, 16)


def from_records(
    trees: Sequence[tuple[Sequence[int], Sequence[int]]],
    rules: Sequence[Sequence[int]],
    hashes: Sequence[int | str],
    contacts: np.ndarray | None,
    metadata: dict[str, Any],
) -> Dataset:
    """Assemble a dataset from per-design records (trees as (parents, labels))."""
    n = len(trees)
    sizes = np.array([len(p) for p, _ in trees], dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(sizes, out=offsets[1:])
    empty = [np.zeros(0, np.int16)]
    flat_p = np.concatenate([np.asarray(p, dtype=np.int16) for p, _ in trees] or empty)
    flat_l = np.concatenate([np.asarray(lab, dtype=np.int16) for _, lab in trees] or empty)
    rsizes = np.array([len(r) for r in rules], dtype=np.int64)
    rule_offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(rsizes, out=rule_offsets[1:])
    flat_r = np.fromiter((x for r in rules for x in r), dtype=np.int16, count=int(rsizes.sum()))
    hash_arr = np.array([hash_to_int(h) if isinstance(h, str) else int(h) for h in hashes], dtype=np.uint64)
    c = None if contacts is None else np.asarray(contacts, dtype=np.float32).reshape(n, CONTACT_SIZE)
    return Dataset(offsets, flat_p, flat_l, rule_offsets, flat_r, hash_arr, c, dict(metadata))


def concatenate(parts: Sequence[Dataset], metadata: dict[str, Any]) -> Dataset:
    """One dataset holding ``parts`` in order (their metadata is replaced by ``metadata``)."""
    if not parts:
        return from_records([], [], [], None, metadata)

    def join_offsets(offs: list[np.ndarray]) -> np.ndarray:
        out = [np.zeros(1, dtype=np.int64)]
        base = 0
        for o in offs:
            out.append(o[1:] + base)
            base += int(o[-1])
        return np.concatenate(out)

    with_contacts = [p.contacts is not None for p in parts]
    if any(with_contacts) and not all(with_contacts):
        raise DatasetError("cannot join datasets with and without contacts")
    return Dataset(
        join_offsets([p.offsets for p in parts]),
        np.concatenate([p.flat_parents for p in parts]),
        np.concatenate([p.flat_labels for p in parts]),
        join_offsets([p.rule_offsets for p in parts]),
        np.concatenate([p.flat_rules for p in parts]),
        np.concatenate([p.hashes for p in parts]),
        np.concatenate([p.contacts for p in parts]) if all(with_contacts) else None,  # type: ignore[misc]
        dict(metadata),
    )


def merge(parts: Sequence[Dataset], names: Sequence[str]) -> Dataset:
    """Datasets collected separately (other seeds, machines) as one, in the given order.

    They must agree on kind, vocabulary, grammar and filters (else a DatasetError names the file and
    the field). The merged ``collection`` metadata keeps each source's own collection record under
    ``sources`` and sums the counts; its ``seed`` is the list of the sources' seeds.
    """
    if len(parts) < 2:
        raise DatasetError("merge needs at least two datasets")
    first = parts[0].metadata
    first_c = first.get("collection", {})
    for ds, name in zip(parts[1:], names[1:], strict=True):
        meta = ds.metadata
        checks = (
            ("kind", meta.get("kind"), first.get("kind")),
            ("vocabulary", meta.get("vocabulary"), first.get("vocabulary")),
            (
                "grammar.hash",
                (meta.get("grammar") or {}).get("hash"),
                (first.get("grammar") or {}).get("hash"),
            ),
            ("has_contacts", meta.get("has_contacts"), first.get("has_contacts")),
            ("collection.filters", meta.get("collection", {}).get("filters"), first_c.get("filters")),
        )
        for key, value, expected in checks:
            if value != expected:
                raise DatasetError(
                    f"{name}: {key} differs from {names[0]}'s; these datasets cannot be merged"
                )
    collections = [ds.metadata.get("collection", {}) for ds in parts]
    rejections: dict[str, int] = {}
    for c in collections:
        for reason, count in (c.get("rejections") or {}).items():
            rejections[reason] = rejections.get(reason, 0) + int(count)
    attempts = sum(int(c.get("attempts") or 0) for c in collections)
    n = sum(len(ds) for ds in parts)
    collection: dict[str, Any] = {
        "n": n,
        "seed": [c.get("seed") for c in collections],
        "workers": [c.get("workers") for c in collections],
        "attempts": attempts,
        "rejections": rejections,
        "acceptance": n / attempts if attempts and first.get("kind") == "grammar" else None,
        "sources": [{"file": Path(name).name, **c} for name, c in zip(names, collections, strict=True)],
    }
    if "filters" in first_c:
        collection["filters"] = first_c["filters"]
    metadata = {k: v for k, v in first.items() if k not in ("collection", "designs")}
    metadata["collection"] = collection
    metadata["designs"] = n
    return concatenate(parts, metadata)


def head(ds: Dataset, n: int, name: str) -> Dataset:
    """The first ``n`` designs of ``ds`` (read from file ``name``) as a dataset of their own: a
    prefix of a collection, for training on less data than was collected (data-size curves).

    Its ``collection`` record is the source's (counts over the whole source); ``subset`` says which
    part it is: ``{"file", "first", "of"}``. ``n`` must be 1 to ``len(ds)`` (else a DatasetError)."""
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= len(ds):
        raise DatasetError(f"{name}: --n must be 1 to {len(ds)} (the designs it holds), not {n}")
    a, r = int(ds.offsets[n]), int(ds.rule_offsets[n])
    metadata = dict(ds.metadata)
    metadata["designs"] = n
    metadata["subset"] = {"file": Path(name).name, "first": n, "of": len(ds)}
    return Dataset(
        ds.offsets[: n + 1].copy(),
        ds.flat_parents[:a].copy(),
        ds.flat_labels[:a].copy(),
        ds.rule_offsets[: n + 1].copy(),
        ds.flat_rules[:r].copy(),
        ds.hashes[:n].copy(),
        None if ds.contacts is None else ds.contacts[:n].copy(),
        metadata,
    )


# ----------------------------------------------------------------------------------------------
# Writing


def _arrays(ds: Dataset) -> dict[str, np.ndarray]:
    meta = dict(ds.metadata)
    meta.setdefault("format", FORMAT)
    meta.setdefault("version", VERSION)
    meta["designs"] = len(ds)
    meta["has_contacts"] = ds.contacts is not None
    text = json.dumps(meta, sort_keys=True, separators=(",", ":"), allow_nan=False)
    arrays = {
        "metadata": np.frombuffer(text.encode(), dtype=np.uint8),
        "offsets": ds.offsets,
        "parents": ds.flat_parents,
        "labels": ds.flat_labels,
        "rule_offsets": ds.rule_offsets,
        "rules": ds.flat_rules,
        "hashes": ds.hashes,
    }
    if ds.contacts is not None:
        arrays["contacts"] = ds.contacts
    return {k: np.ascontiguousarray(v, dtype=_DTYPES.get(k, np.uint8)) for k, v in arrays.items()}


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write a byte-reproducible, uncompressed ``.npz`` atomically (temporary file, fsync, rename)."""
    with (
        atomic_write(path) as tmp,
        open(tmp, "wb") as fh,
        zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf,
    ):
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, array, allow_pickle=False)


def save_dataset(ds: Dataset, path: str | os.PathLike[str]) -> Path:
    """Write ``ds`` atomically; identical content gives identical bytes. Non-finite contact features,
    which ``load_dataset`` refuses, are refused before anything is written."""
    path = Path(path)
    _check_contacts(path, ds.contacts)
    write_npz(path, _arrays(ds))
    return path


# ----------------------------------------------------------------------------------------------
# Reading


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """All ``.npy`` members of an archive (no pickles); DatasetError on anything else."""
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):  # a single .npy array
            raise DatasetError(f"{path}: not a glso dataset file (a single .npy array, not an .npz archive)")
        with loaded as npz:
            return {name: npz[name] for name in npz.files}
    except FileNotFoundError:
        raise DatasetError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise DatasetError(f"{path}: is a directory, expected a dataset file") from None
    except (ValueError, OSError, zipfile.BadZipFile, EOFError, SyntaxError, tokenize.TokenError) as exc:
        # numpy parses a member's header as a Python literal: a damaged header is a SyntaxError
        raise DatasetError(f"{path}: not a glso dataset file ({' '.join(str(exc).split())})") from None


def _metadata(path: Path, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    raw = arrays.get("metadata")
    if raw is None or raw.dtype != np.uint8 or raw.ndim != 1:
        raise DatasetError(f"{path}: not a glso dataset file (no metadata member)")
    try:
        meta = json.loads(raw.tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise DatasetError(f"{path}: the metadata is not valid JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise DatasetError(f"{path}: not a glso dataset file (format {meta.get('format')!r})")
    if meta.get("version") != VERSION:
        raise DatasetError(
            f"{path}: dataset format version {meta.get('version')!r} is not supported "
            f"(this glso reads version {VERSION})"
        )
    return meta


def load_dataset(path: str | os.PathLike[str], validate: bool = True) -> Dataset:
    """Read and (by default) validate a dataset file. Errors are one-line ``DatasetError``s."""
    path = Path(path)
    arrays = read_npz(path)
    meta = _metadata(path, arrays)
    for name in _MEMBERS:
        if name not in arrays:
            raise DatasetError(f"{path}: the dataset has no {name!r} array")
    for name, dtype in _DTYPES.items():
        if name in arrays and arrays[name].dtype != dtype:
            raise DatasetError(
                f"{path}: array {name!r} has dtype {arrays[name].dtype}, expected {np.dtype(dtype)}"
            )
    ds = Dataset(
        arrays["offsets"],
        arrays["parents"],
        arrays["labels"],
        arrays["rule_offsets"],
        arrays["rules"],
        arrays["hashes"],
        arrays.get("contacts"),
        meta,
    )
    if validate:
        _validate(path, ds)
    return ds


def _check_contacts(path: Path, contacts: np.ndarray | None) -> None:
    """Contact features are finite numbers (a NaN would train a model to NaN weights)."""
    if contacts is None or np.isfinite(contacts).all():
        return
    row, col = (int(x[0]) for x in np.nonzero(~np.isfinite(contacts)))
    raise DatasetError(
        f"{path}: 'contacts' of design {row} has a non-finite value ({contacts[row, col]} at column "
        f"{col}); training on it would give NaN weights"
    )


def _validate(path: Path, ds: Dataset) -> None:
    def fail(message: str) -> DatasetError:
        return DatasetError(f"{path}: {message}")

    n = len(ds)
    if ds.offsets.ndim != 1 or n < 0 or ds.offsets[0] != 0 or np.any(np.diff(ds.offsets) < 1):
        raise fail("'offsets' must start at 0 and give every design at least one link")
    if ds.offsets[-1] != len(ds.flat_parents) or len(ds.flat_parents) != len(ds.flat_labels):
        raise fail("'offsets', 'parents' and 'labels' disagree in length")
    if len(ds.rule_offsets) != n + 1 or ds.rule_offsets[0] != 0 or np.any(np.diff(ds.rule_offsets) < 0):
        raise fail("'rule_offsets' must have one entry per design plus one and never decrease")
    if ds.rule_offsets[-1] != len(ds.flat_rules):
        raise fail("'rule_offsets' and 'rules' disagree in length")
    if len(ds.hashes) != n:
        raise fail(f"'hashes' has {len(ds.hashes)} entries for {n} designs")
    if ds.metadata.get("designs") != n:
        raise fail(f"the metadata says {ds.metadata.get('designs')} designs, the arrays hold {n}")
    if bool(ds.metadata.get("has_contacts")) != (ds.contacts is not None):
        raise fail("'has_contacts' in the metadata does not match the 'contacts' array")
    if ds.contacts is not None and ds.contacts.shape != (n, CONTACT_SIZE):
        raise fail(f"'contacts' has shape {ds.contacts.shape}, expected ({n}, {CONTACT_SIZE})")
    _check_contacts(path, ds.contacts)
    try:
        vocab_size = ds.vocabulary.size
    except (KeyError, GlsoError) as exc:
        raise fail(f"bad vocabulary in the metadata ({exc})") from None
    if len(ds.flat_labels) and (ds.flat_labels.min() < 0 or ds.flat_labels.max() >= vocab_size):
        raise fail(f"a label is outside the vocabulary (size {vocab_size})")
    # parents: -1 exactly at each design's first link, else an earlier link of the same design
    local = np.arange(len(ds.flat_parents), dtype=np.int64) - np.repeat(ds.offsets[:-1], np.diff(ds.offsets))
    p = ds.flat_parents.astype(np.int64)
    root = local == 0
    if np.any(p[root] != -1) or np.any((p[~root] < 0) | (p[~root] >= local[~root])):
        raise fail("'parents' does not describe trees (root -1, every other parent an earlier link)")


__all__ = [
    "CONTACT_SIZE",
    "FORMAT",
    "VERSION",
    "Dataset",
    "DatasetError",
    "Ragged",
    "concatenate",
    "dataset_summary",
    "from_records",
    "load_dataset",
    "read_npz",
    "save_dataset",
    "write_npz",
]
