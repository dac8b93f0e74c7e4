"""A dataset collection on Ray (``glso collect --backend ray [--address ADDR]``).

A collection of ``--workers W`` streams (``glso.data.collect``) runs as W chains of Ray tasks, one
task per chunk of a stream (``ChunkTask``: its index, size and the RNG state it starts from), each
chain's next task sent when its previous one returns. The tasks return their chunks; this process
writes every chunk file and the dataset, so no file system is shared with the cluster, and since a
chunk is made by the same code from the same stream state, the file is the local collection's, byte
for byte, for the same seed and W. A worker that dies has its chunk run again by Ray; an
interrupted collection resumes from the chunk files written so far, as a local one does.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from glso.data.collect import CollectSpec, ProgressFn, WorkerJob, chunk_path, collect, next_chunk, run_chunk
from glso.data.store import Dataset, save_dataset

from .base import ExecutorConfig, Submission
from .ray_backend import RayExecutor


def run_chunks_on_ray(
    executor: RayExecutor, jobs: list[WorkerJob], report: Callable[[int, int], None]
) -> None:
    """Every stream of ``jobs`` to its quota, one chunk task in flight per stream (module docstring)."""
    out: dict[int, Submission] = {}
    folders = {job.worker: Path(job.folder) for job in jobs}
    by_worker = {job.worker: job for job in jobs}
    for job in jobs:
        task = next_chunk(folders[job.worker], job)
        if task is not None:
            out[job.worker] = executor.submit_call(run_chunk, task)
    while out:
        for done in executor.wait(list(out.values())):
            task = done.request
            chunk = executor.outcome(done)
            save_dataset(chunk, chunk_path(folders[task.worker], task.worker, task.index))
            report(task.size, int(chunk.metadata["chunk"]["attempts"]))
            del out[task.worker]
            following = next_chunk(folders[task.worker], by_worker[task.worker])
            if following is not None:
                out[task.worker] = executor.submit_call(run_chunk, following)


def collect_on_ray(
    output: str | os.PathLike[str],
    spec: CollectSpec,
    *,
    address: str | None = None,
    progress: ProgressFn | None = None,
    chunk_size: int | None = None,
) -> Dataset:
    """``glso.data.collect.collect`` with its streams' chunks as Ray tasks of one CPU each: on a
    private Ray instance of ``spec.workers`` CPUs bound to 127.0.0.1 (``address`` None), or on the
    cluster at ``address``. Ray is started (or joined) before anything is written."""
    executor = RayExecutor(ExecutorConfig(backend="ray", workers=spec.workers, threads=1, address=address))
    try:
        kwargs = {} if chunk_size is None else {"chunk_size": chunk_size}
        return collect(
            output,
            spec,
            progress=progress,
            runner=lambda jobs, report: run_chunks_on_ray(executor, jobs, report),
            **kwargs,
        )
    finally:
        executor.shutdown()


__all__ = ["collect_on_ray", "run_chunks_on_ray"]
