"""``glso collect --backend ray`` on a real local Ray instance (2 CPUs, localhost, no dashboard): the
dataset is the local collection's, byte for byte, for the same seed and ``--workers``, and a Ray
collection interrupted after its first chunk resumes to the same bytes."""

from __future__ import annotations

import filecmp
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from glso.cli import main  # noqa: E402
from glso.data.collect import CollectSpec, collect, parts_dir  # noqa: E402
from glso.errors import GlsoError  # noqa: E402
from glso.exec import ExecutorConfig  # noqa: E402
from glso.exec.ray_backend import RayExecutor  # noqa: E402
from glso.exec.ray_collect import run_chunks_on_ray  # noqa: E402


def glso(*args: str) -> None:
    try:
        main([*args, "-q"])
    except SystemExit as exc:
        assert exc.code in (0, None), exc.code


@pytest.mark.parametrize("kind", [[], ["--random-topology"]], ids=["grammar", "random-topology"])
def test_a_collection_on_ray_is_the_local_file_byte_for_byte(tmp_path: Path, local_ray, kind) -> None:
    common = ["--n", "7", "--seed", "3", "--workers", "2", "--chunk-size", "2", *kind]
    glso("collect", *common, "-o", str(tmp_path / "local.npz"))  # two local worker processes
    glso("collect", *common, "-o", str(tmp_path / "ray.npz"), "--backend", "ray")
    assert filecmp.cmp(tmp_path / "local.npz", tmp_path / "ray.npz", shallow=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["local.npz", "ray.npz"]  # no parts left
    assert ray.is_initialized()  # the collection joined the running instance and left it running


class Interrupt(Exception):
    pass


def test_an_interrupted_collection_on_ray_resumes_to_the_same_bytes(tmp_path: Path, local_ray) -> None:
    spec = CollectSpec(n=5, seed=8, workers=2, random_topology=True)
    collect(tmp_path / "whole.npz", spec, chunk_size=1, in_process=True)
    executor = RayExecutor(ExecutorConfig(backend="ray", workers=2))
    chunks: list[int] = []

    def stop_after_two(n: int, attempts: int) -> None:
        chunks.append(n)
        if len(chunks) == 2:
            raise Interrupt  # as a killed collector: two chunk files written, the rest not

    def interrupted(jobs, report) -> None:
        run_chunks_on_ray(executor, jobs, lambda n, a: (report(n, a), stop_after_two(n, a)))

    with pytest.raises(Interrupt):
        collect(tmp_path / "ray.npz", spec, chunk_size=1, runner=interrupted)
    assert len(list(parts_dir(tmp_path / "ray.npz").glob("w*.npz"))) == 2
    resumed: list[int] = []
    collect(
        tmp_path / "ray.npz",
        spec,
        chunk_size=1,
        runner=lambda jobs, report: (resumed.append(len(jobs)), run_chunks_on_ray(executor, jobs, report)),
    )
    assert filecmp.cmp(tmp_path / "whole.npz", tmp_path / "ray.npz", shallow=False)
    assert resumed == [2] and not parts_dir(tmp_path / "ray.npz").exists()


def test_an_error_in_a_chunk_task_is_the_collection_s_error(tmp_path: Path, local_ray) -> None:
    """A collection no design can pass (every design needs more links than any has) fails on Ray with
    the error a local collection gives, raised from the task."""
    spec = CollectSpec(n=1, seed=0, workers=1, min_links=10_000)
    executor = RayExecutor(ExecutorConfig(backend="ray", workers=1))
    with pytest.raises(GlsoError, match="lower min_links"):
        collect(
            tmp_path / "x.npz", spec, runner=lambda jobs, report: run_chunks_on_ray(executor, jobs, report)
        )
