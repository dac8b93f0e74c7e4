"""Dataset collection: grammar-guided designs with contact features, or random topologies.

Grammar-guided (GLSO's ``collect_data.py``): each attempt is one random derivation (uniform choice among
the applicable rules, first match, at most ``max_depth`` rules), then the filters in order:

1. ``nonterminal``: the derivation did not finish;
2. ``too_few_links``: the built robot has fewer than ``min_links`` links;
3. ``self_collision``: penetration at rest (see ``glso.data.contacts``);
4. ``unstable``: the settle produced non-finite state (never seen; kept as a guard);
5. ``too_few_contacts`` / ``midline_contact``: GLSO's contact validity on flat ground.

A rejected attempt restarts from scratch; every accepted one is a record. Designs are not de-duplicated.

Parallelism, determinism, resume
--------------------------------
``n`` designs are split over ``workers`` streams: worker w makes ``n // workers`` designs, plus one if
``w < n % workers``, from its own ``random.Random`` seeded with ``worker_seed(seed, w)``. The dataset is
worker 0's records, then worker 1's, and so on, so ``seed`` and ``workers`` fix the file byte for byte
(whatever the machine load, chunk size or interruptions).

While collecting, ``OUTPUT.parts/`` holds ``spec.json`` (what is being collected) and one chunk file per
``chunk_size`` records and worker, ``wWWW-KKKKKK.npz`` (dataset format), written atomically and carrying
the worker's RNG state after its last record and its rejection counts. A restarted collection with the
same settings loads the finished chunks and continues each worker's stream from its saved state, so an
interruption (even ``kill -9``) neither loses nor duplicates a design, and the result equals an
uninterrupted run. The final merge writes ``OUTPUT`` atomically, then removes the folder.

Elsewhere than in local processes (``glso collect --backend ray``, ``glso.exec.ray_collect``), each
chunk is a task (``ChunkTask``: the stream, the chunk's index and size, the RNG state it starts from)
whose result the collecting process writes (``run_chunk`` makes the same records and metadata as a
local worker), so the chunk files, and the dataset, are the same bytes as a local collection's.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import multiprocessing as mp
import os
import queue as queue_module
import random
import re
import shutil
import signal
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

import glso
from glso.data.contacts import REJECT_REASONS, ContactConfig, RestSim
from glso.data.random_topology import TopologySpec, random_tree
from glso.data.store import (
    Dataset,
    DatasetError,
    concatenate,
    from_records,
    load_dataset,
    save_dataset,
)
from glso.design.canonical import robot_hash
from glso.design.encoding import Vocabulary, decode_tree, encode_robot, vocabulary_for_grammar
from glso.design.robot import build_robot, link_count
from glso.errors import GlsoError
from glso.grammar.derive import MAX_DEPTH, Derivation, compiled_walker, random_walk
from glso.grammar.grammar import Grammar
from glso.grammar.loader import load_grammar
from glso.limits import check_seed

#: GLSO's ``--prune_length``: designs need at least this many links.
MIN_LINKS = 11
CHUNK_SIZE = 500
_CHUNK_RE = re.compile(r"^w(\d{3})-(\d{6})\.npz$")
_PROGRESS_EVERY = 10


def worker_seed(seed: int, worker: int) -> int:
    """The seed of worker ``worker``'s stream: 128 bits of ``SeedSequence(seed, spawn_key=(worker,))``."""
    words = np.random.SeedSequence(seed, spawn_key=(worker,)).generate_state(4, dtype=np.uint32)
    return sum(int(w) << (32 * k) for k, w in enumerate(words))


def worker_quota(n: int, workers: int, worker: int) -> int:
    return n // workers + (1 if worker < n % workers else 0)


@dataclass(frozen=True)
class CollectSpec:
    """Everything that determines a dataset's content."""

    n: int
    seed: int = 0
    workers: int = 1
    random_topology: bool = False
    grammar: str | None = None  # grammar file, None = the shipped default
    min_links: int = MIN_LINKS
    max_depth: int = MAX_DEPTH
    contact: ContactConfig = field(default_factory=ContactConfig)

    def __post_init__(self) -> None:
        if self.n < 1:
            raise GlsoError(f"n must be at least 1, got {self.n}", field="n")
        if self.workers < 1:
            raise GlsoError(f"workers must be at least 1, got {self.workers}", field="workers")
        if self.min_links < 1:
            raise GlsoError(f"min_links must be at least 1, got {self.min_links}", field="min_links")
        check_seed(self.seed)

    @property
    def kind(self) -> str:
        return "random" if self.random_topology else "grammar"

    def to_dict(self, grammar: Grammar) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": self.kind,
            "n": self.n,
            "seed": self.seed,
            "workers": self.workers,
            "worker_seeds": [str(worker_seed(self.seed, w)) for w in range(self.workers)],
            "grammar": {"name": grammar.name, "hash": grammar.content_hash, "source": grammar.source},
        }
        if self.random_topology:
            out["topology"] = TopologySpec(vocabulary_for_grammar(grammar).size).to_dict()
        else:
            out["filters"] = {
                "order": list(REJECT_REASONS),
                "max_depth": self.max_depth,
                "min_links": self.min_links,
                "self_collision": "presimulate: penetration after one step at rest, no terrain",
                "contacts": self.contact.to_dict(),
            }
        return out


@dataclass
class ChunkStats:
    attempts: int = 0
    rejections: dict[str, int] = field(default_factory=dict)

    def reject(self, reason: str) -> None:
        self.attempts += 1
        self.rejections[reason] = self.rejections.get(reason, 0) + 1

    def reject_many(self, counts: Iterable[tuple[str, int]]) -> None:
        """``reject(reason)`` ``count`` times for each pair, in order (reasons first seen first)."""
        for reason, count in counts:
            if count:
                self.attempts += count
                self.rejections[reason] = self.rejections.get(reason, 0) + count


@dataclass(frozen=True, slots=True)
class Record:
    rules: tuple[int, ...]
    parents: np.ndarray
    labels: np.ndarray
    hash: int
    contacts: np.ndarray | None


# ----------------------------------------------------------------------------------------------
# Record streams


#: Rejected attempts in a row after which a collection gives up (see ``grammar_record``).
MAX_CONSECUTIVE_REJECTIONS = 200_000


def _hopeless(stats: ChunkStats, before: dict[str, int], spec: CollectSpec) -> GlsoError:
    recent = {k: v - before.get(k, 0) for k, v in stats.rejections.items()}
    reason, count = max(recent.items(), key=lambda kv: kv[1])
    hint = {
        "nonterminal": f"no derivation ended terminal within {spec.max_depth} rules; check the grammar",
        "too_few_links": f"lower min_links (now {spec.min_links})",
    }.get(reason, "the designs fail the physics filters")
    return GlsoError(
        f"no design passed the filters in {MAX_CONSECUTIVE_REJECTIONS} attempts in a row "
        f"({count} rejected as {reason}): {hint}",
        field="min_links" if reason == "too_few_links" else None,
    )


def grammar_record(
    grammar: Grammar,
    vocab: Vocabulary,
    sim: RestSim,
    rng: random.Random,
    spec: CollectSpec,
    stats: ChunkStats,
) -> Record:
    """Attempts until one design passes every filter (rejections counted in ``stats``).

    Gives up with a GlsoError after ``MAX_CONSECUTIVE_REJECTIONS`` rejected attempts in a row (the
    default grammar needs about 36 per design), naming the filter that rejected most of them."""
    first = stats.attempts
    before = dict(stats.rejections)
    compiled = compiled_walker(grammar)
    while True:
        if stats.attempts - first >= MAX_CONSECUTIVE_REJECTIONS:
            raise _hopeless(stats, before, spec)
        if compiled is not None:
            # The walks up to the next one that passes the first two filters, in one compiled call
            # (the same walks, random numbers and counts as the loop below).
            found = compiled.search(
                rng, spec.max_depth, spec.min_links, MAX_CONSECUTIVE_REJECTIONS - (stats.attempts - first)
            )
            stats.reject_many(
                (("nonterminal", found.nonterminal), ("too_few_links", found.too_small))
                if found.first_rejection != "too_small"
                else (("too_few_links", found.too_small), ("nonterminal", found.nonterminal))
            )
            if found.graph is None:
                continue
            derivation = Derivation(found.rules, found.graph)  # type: ignore[arg-type]
        else:
            derivation = random_walk(grammar, rng, spec.max_depth)
        if not derivation.graph.is_terminal():
            stats.reject("nonterminal")
            continue
        # Most attempts end here (73% with the default grammar): count the links without building.
        if link_count(derivation.graph, spec.min_links) < spec.min_links:
            stats.reject("too_few_links")
            continue
        robot = build_robot(derivation.graph)
        result = sim.evaluate(robot)
        if result.reason is not None:
            stats.reject(result.reason)
            continue
        stats.attempts += 1
        parents, labels = encode_robot(robot, vocab)
        return Record(
            derivation.rules,
            parents.astype(np.int16),
            labels.astype(np.int16),
            int(robot_hash(robot), 16),
            result.features,
        )


def random_record(vocab: Vocabulary, topology: TopologySpec, rng: random.Random, stats: ChunkStats) -> Record:
    parents, labels = random_tree(rng, topology)
    stats.attempts += 1
    robot = build_robot(decode_tree(parents, labels, vocab))
    return Record((), parents, labels, int(robot_hash(robot), 16), None)


def records_to_dataset(records: list[Record], metadata: dict[str, Any]) -> Dataset:
    contacts = None
    if records and records[0].contacts is not None:
        contacts = np.stack([r.contacts for r in records])  # type: ignore[misc]
    return from_records(
        [(r.parents, r.labels) for r in records],
        [r.rules for r in records],
        [r.hash for r in records],
        contacts,
        metadata,
    )


# ----------------------------------------------------------------------------------------------
# Chunks and the parts folder


def parts_dir(output: Path) -> Path:
    return output.with_name(output.name + ".parts")


def _state_to_json(state: tuple) -> list:
    version, internal, gauss = state
    return [version, list(internal), gauss]


def _state_from_json(data: list) -> tuple:
    version, internal, gauss = data
    return (version, tuple(internal), gauss)


@dataclass(frozen=True, slots=True)
class WorkerProgress:
    """What a worker's finished chunks hold."""

    chunks: int
    done: int
    rng_state: tuple | None


def scan_worker(folder: Path, worker: int) -> WorkerProgress:
    """The contiguous finished chunks of one worker (a chunk after a gap is ignored and rewritten)."""
    indices = sorted(
        int(m.group(2))
        for p in folder.iterdir()
        if (m := _CHUNK_RE.match(p.name)) and int(m.group(1)) == worker
    )
    k = 0
    while k < len(indices) and indices[k] == k:
        k += 1
    if k == 0:
        return WorkerProgress(0, 0, None)
    meta = load_dataset(chunk_path(folder, worker, k - 1), validate=False).metadata["chunk"]
    return WorkerProgress(k, int(meta["done_after"]), _state_from_json(meta["rng_state"]))


def chunk_path(folder: Path, worker: int, index: int) -> Path:
    return folder / f"w{worker:03d}-{index:06d}.npz"


@dataclass(frozen=True)
class WorkerJob:
    folder: str
    worker: int
    quota: int
    spec: CollectSpec
    grammar_hash: str
    chunk_size: int
    orphan_check: bool = False  # stop (without writing) once the collector process is gone


@dataclass(frozen=True)
class _Stream:
    """What a worker's stream draws its designs with (``rng`` is the stream's state)."""

    spec: CollectSpec
    grammar: Grammar
    vocab: Vocabulary
    sim: RestSim | None
    topology: TopologySpec | None
    rng: random.Random


def _stream(spec: CollectSpec, grammar_hash: str, worker: int, rng_state: tuple | None) -> _Stream:
    grammar = load_grammar(spec.grammar)
    if grammar.content_hash != grammar_hash:
        raise GlsoError(f"grammar {spec.grammar or 'default'} changed during the collection")
    vocab = vocabulary_for_grammar(grammar)
    rng = random.Random(worker_seed(spec.seed, worker))
    if rng_state is not None:
        rng.setstate(rng_state)
    sim = None if spec.random_topology else RestSim(spec.contact)
    topology = TopologySpec(vocab.size) if spec.random_topology else None
    return _Stream(spec, grammar, vocab, sim, topology, rng)


def _chunk(
    stream: _Stream,
    worker: int,
    index: int,
    done_after: int,
    size: int,
    report: Callable[[int, int], None] | None,
) -> Dataset:
    """The next ``size`` records of ``stream`` as chunk ``index`` of ``worker`` (its file's content)."""
    stats = ChunkStats()
    records: list[Record] = []
    reported_attempts = 0
    for _ in range(size):
        if stream.topology is not None:
            records.append(random_record(stream.vocab, stream.topology, stream.rng, stats))
        else:
            records.append(
                grammar_record(stream.grammar, stream.vocab, stream.sim, stream.rng, stream.spec, stats)
            )  # type: ignore[arg-type]
        if report is not None and len(records) % _PROGRESS_EVERY == 0:
            report(_PROGRESS_EVERY, stats.attempts - reported_attempts)
            reported_attempts = stats.attempts
    meta = {
        "kind": stream.spec.kind,
        "vocabulary": stream.vocab.to_dict(),
        "chunk": {
            "worker": worker,
            "index": index,
            "done_after": done_after,
            "attempts": stats.attempts,
            "rejections": stats.rejections,
            "rng_state": _state_to_json(stream.rng.getstate()),
        },
    }
    if report is not None:
        report(len(records) % _PROGRESS_EVERY, stats.attempts - reported_attempts)
    return records_to_dataset(records, meta)


@dataclass(frozen=True)
class ChunkTask:
    """Chunk ``index`` (``size`` records, the stream's ``done_after`` then) of worker ``worker``'s
    stream, from the RNG state a chunk file stores (``rng_state``, JSON form; None: the stream's
    start). ``key``: the worker, the task's name for an executor."""

    spec: CollectSpec
    grammar_hash: str
    worker: int
    index: int
    done_after: int
    size: int
    rng_state: list | None

    @property
    def key(self) -> int:
        return self.worker


def run_chunk(task: ChunkTask) -> Dataset:
    """A chunk made where ``task`` runs, returned instead of written (its file is the caller's)."""
    state = None if task.rng_state is None else _state_from_json(task.rng_state)
    stream = _stream(task.spec, task.grammar_hash, task.worker, state)
    return _chunk(stream, task.worker, task.index, task.done_after, task.size, None)


def next_chunk(folder: Path, job: WorkerJob) -> ChunkTask | None:
    """The chunk task that continues ``job``'s stream from its finished chunks (None: it is done)."""
    progress = scan_worker(folder, job.worker)
    if progress.done >= job.quota:
        return None
    state = None if progress.rng_state is None else _state_to_json(progress.rng_state)
    size = min(job.chunk_size, job.quota - progress.done)
    return ChunkTask(
        job.spec, job.grammar_hash, job.worker, progress.chunks, progress.done + size, size, state
    )


def run_worker(job: WorkerJob, report: Callable[[int, int], None] | None = None) -> None:
    """Produce worker ``job.worker``'s remaining records as chunk files (resuming from the last one).

    ``report(new_records, new_attempts)`` is called every few records.
    """
    folder = Path(job.folder)
    progress = scan_worker(folder, job.worker)
    stream = _stream(job.spec, job.grammar_hash, job.worker, progress.rng_state)
    done, chunk = progress.done, progress.chunks
    parent = os.getppid()
    while done < job.quota:
        size = min(job.chunk_size, job.quota - done)
        dataset = _chunk(stream, job.worker, chunk, done + size, size, report)
        if job.orphan_check and os.getppid() != parent:  # the collector was killed: stop, write nothing
            return
        done += size
        save_dataset(dataset, chunk_path(folder, job.worker, chunk))
        chunk += 1


def _die_with_parent() -> None:
    """Linux: have the kernel kill this worker when the collector dies (even by ``kill -9``)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _worker_process(job: WorkerJob, messages: Any) -> None:
    _die_with_parent()
    try:
        run_worker(job, lambda n, a: messages.put(("progress", job.worker, n, a)))
        messages.put(("done", job.worker, 0, 0))
    except BaseException as exc:
        text = str(exc) if isinstance(exc, GlsoError) else f"{type(exc).__name__}: {exc}"
        messages.put(("error", job.worker, " ".join(text.split()), 0))
        raise SystemExit(1) from None


# ----------------------------------------------------------------------------------------------
# The collector


ProgressFn = Callable[[int, int, int], None]  # (designs done, total, attempts so far)
#: Runs the unfinished workers' streams to their quotas, writing their chunk files (``jobs``, and
#: ``report(new_records, new_attempts)``); ``collect``'s default runs them in local processes.
ChunkRunner = Callable[[list[WorkerJob], Callable[[int, int], None]], None]


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    # POSIX only
    import fcntl

    fh = open(folder / "lock", "w")  # noqa: SIM115 - held for the whole block
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise GlsoError(f"{folder}: another collection is running on this output") from None
        yield
    finally:
        fh.close()


def _write_json_atomic(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)


def collect(
    output: str | os.PathLike[str],
    spec: CollectSpec,
    *,
    progress: ProgressFn | None = None,
    chunk_size: int = CHUNK_SIZE,
    in_process: bool | None = None,
    runner: ChunkRunner | None = None,
) -> Dataset:
    """Collect (or resume collecting) ``spec`` into the dataset file ``output``; returns the dataset.

    Workers run as processes unless ``in_process`` (default: only when ``spec.workers == 1``), in which
    case the streams run one after another in this process, or ``runner`` runs them (a Ray cluster's
    tasks, ``glso.exec.ray_collect``); all give the same file.
    """
    output = Path(output)
    grammar = load_grammar(spec.grammar)
    vocab = vocabulary_for_grammar(grammar)
    spec_dict = spec.to_dict(grammar)
    folder = parts_dir(output)
    folder.mkdir(parents=True, exist_ok=True)
    with _locked(folder):
        spec_file = folder / "spec.json"
        if spec_file.exists():
            try:
                saved = json.loads(spec_file.read_text())
            except (OSError, json.JSONDecodeError):
                saved = None
            if saved != spec_dict:
                raise GlsoError(
                    f"{folder} holds an interrupted collection with other settings; "
                    "rerun it with the same options, or delete the folder"
                )
        else:
            _write_json_atomic(spec_file, spec_dict)
        jobs = [
            WorkerJob(
                str(folder), w, worker_quota(spec.n, spec.workers, w), spec, grammar.content_hash, chunk_size
            )
            for w in range(spec.workers)
        ]
        done = [scan_worker(folder, w).done for w in range(spec.workers)]
        counters = {"done": sum(done), "attempts": 0}

        def report(n: int, attempts: int) -> None:
            counters["done"] += n
            counters["attempts"] += attempts
            if progress is not None:
                progress(counters["done"], spec.n, counters["attempts"])

        if progress is not None:
            progress(counters["done"], spec.n, 0)
        pending = [job for job, d in zip(jobs, done, strict=True) if d < job.quota]
        if in_process is None:
            in_process = spec.workers == 1 and runner is None
        if runner is not None and pending:
            runner(pending, report)
        elif in_process:
            for job in pending:
                run_worker(job, report)
        elif pending:
            _run_processes(pending, report)
        save_dataset(_merge(folder, spec, grammar, vocab, spec_dict), output)
    shutil.rmtree(folder, ignore_errors=True)
    return load_dataset(output)


def _run_processes(jobs: list[WorkerJob], report: Callable[[int, int], None]) -> None:
    ctx = mp.get_context("spawn")
    messages = ctx.Queue()
    procs = {
        job.worker: ctx.Process(
            target=_worker_process, args=(replace(job, orphan_check=True), messages), daemon=True
        )
        for job in jobs
    }
    for p in procs.values():
        p.start()
    running = set(procs)
    try:
        while running:
            try:
                kind, worker, n, attempts = messages.get(timeout=0.2)
            except queue_module.Empty:
                for w in list(running):
                    p = procs[w]
                    if not p.is_alive() and p.exitcode not in (None, 0):
                        raise GlsoError(f"collection worker {w} died (exit code {p.exitcode})") from None
                continue
            if kind == "progress":
                report(n, attempts)
            elif kind == "done":
                running.discard(worker)
            else:
                raise GlsoError(f"collection worker {worker} failed: {n}")
        for p in procs.values():
            p.join()
    finally:
        for p in procs.values():
            if p.is_alive():
                p.kill()
                p.join()


def _merge(folder: Path, spec: CollectSpec, grammar: Grammar, vocab: Vocabulary, spec_dict: dict) -> Dataset:
    parts: list[Dataset] = []
    rejections = dict.fromkeys(() if spec.random_topology else REJECT_REASONS, 0)
    attempts = 0
    for w in range(spec.workers):
        progress = scan_worker(folder, w)
        quota = worker_quota(spec.n, spec.workers, w)
        if progress.done != quota:
            raise DatasetError(f"{folder}: worker {w} has {progress.done} of its {quota} designs")
        for k in range(progress.chunks):
            part = load_dataset(chunk_path(folder, w, k))
            meta = part.metadata["chunk"]
            attempts += int(meta["attempts"])
            for reason, count in meta["rejections"].items():
                rejections[reason] = rejections.get(reason, 0) + int(count)
            parts.append(part)
    collection = dict(spec_dict)
    collection.pop("kind")
    grammar_info = collection.pop("grammar")
    collection["attempts"] = attempts
    collection["rejections"] = rejections
    collection["acceptance"] = spec.n / attempts if attempts else None
    collection["glso_version"] = glso.__version__
    metadata = {
        "kind": spec.kind,
        "vocabulary": vocab.to_dict(),
        "grammar": grammar_info,
        "collection": collection,
    }
    dataset = concatenate(parts, metadata)
    if len(dataset) != spec.n:
        raise DatasetError(f"{folder}: merged {len(dataset)} designs, expected {spec.n}")
    return dataset


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


__all__ = [
    "CHUNK_SIZE",
    "MIN_LINKS",
    "ChunkRunner",
    "ChunkStats",
    "ChunkTask",
    "CollectSpec",
    "Record",
    "collect",
    "default_workers",
    "grammar_record",
    "next_chunk",
    "parts_dir",
    "random_record",
    "run_chunk",
    "run_worker",
    "scan_worker",
    "worker_quota",
    "worker_seed",
]
