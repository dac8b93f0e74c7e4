"""Dataset commands: ``glso collect``, ``glso dataset info``, ``glso dataset sample``."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table
from rich.text import Text

from glso.errors import GlsoError

from .address_option import AddressOpt
from .app import app

dataset_app = typer.Typer(help="Design datasets: summary statistics, records back to design files.")
app.add_typer(dataset_app, name="dataset")


class _RateColumn(ProgressColumn):
    """Designs per second over the whole run (steadier than rich's windowed speed)."""

    def __init__(self, started: float, initial: int) -> None:
        super().__init__()
        self.started = started
        self.initial = initial

    def render(self, task) -> Text:  # type: ignore[no-untyped-def]
        elapsed = time.perf_counter() - self.started
        done = task.completed - self.initial
        rate = done / elapsed if elapsed > 0 and done > 0 else 0.0
        return Text(f"{rate:,.1f} designs/s", style="progress.data.speed")


def _check_output(output: Path) -> None:
    """Refuse an -o that cannot be written before any work is done (a directory, a name that is not
    .npz, an unwritable folder)."""
    if output.is_dir():
        raise GlsoError(f"-o: {output}: is a directory, expected a dataset file name (.npz)")
    if output.suffix.lower() != ".npz":
        raise GlsoError(f"-o: {output}: expected a dataset file name ending in .npz")
    folder = output.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent  # collect creates the missing folders
    if not folder.is_dir():
        raise GlsoError(f"-o: {output}: {folder} is not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise GlsoError(f"-o: {output}: cannot write in {folder} (permission denied)")


@app.command()
def collect(
    n: Annotated[int, typer.Option("--n", help="Number of designs to collect.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Dataset file to write (.npz).")],
    seed: Annotated[int, typer.Option("--seed", help="Random seed (with --workers, fixes the file).")] = 0,
    grammar: Annotated[
        Path | None, typer.Option("--grammar", "-g", help="Grammar file; default: the shipped grammar.")
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", "-w", help="Worker processes (default: all cores).")
    ] = None,
    random_topology: Annotated[
        bool, typer.Option("--random-topology", help="GLSO's nogram data: random trees, no physics.")
    ] = False,
    min_links: Annotated[int, typer.Option("--min-links", help="Minimum links per grammar design.")] = 11,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    chunk_size: Annotated[
        int, typer.Option("--chunk-size", hidden=True, help="Designs per chunk file (resume granularity).")
    ] = 500,
    backend: Annotated[
        str,
        typer.Option("--backend", help="local (worker processes) or ray (each chunk a Ray task; same file)."),
    ] = "local",
    address: AddressOpt = None,
) -> None:
    """Collect N designs (grammar-guided with contact features, or random topologies) into FILE.

    An interrupted run resumes when rerun with the same options (its chunks wait in FILE.parts/).
    With --backend ray the W streams (--workers) run as Ray tasks: the same file, byte for byte.
    """
    from glso.data.collect import CollectSpec, default_workers
    from glso.data.collect import collect as collect_here
    from glso.exec import check_backend

    check_backend(backend, address)
    if backend == "ray":
        from glso.exec.ray_collect import collect_on_ray

        def run_collect(output: Path, spec: CollectSpec, **kwargs):  # type: ignore[no-untyped-def]
            return collect_on_ray(output, spec, address=address, **kwargs)
    else:
        run_collect = collect_here

    if chunk_size < 1:
        raise GlsoError(f"--chunk-size must be at least 1, got {chunk_size}")
    _check_output(output)

    if grammar is not None and not grammar.exists():
        raise GlsoError(f"{grammar}: no such file")
    spec = CollectSpec(
        n=n,
        seed=seed,
        workers=workers if workers is not None else default_workers(),
        random_topology=random_topology,
        grammar=str(grammar) if grammar is not None else None,
        min_links=min_links,
    )
    console = Console(stderr=True)
    started = time.perf_counter()
    if quiet:
        dataset = run_collect(output, spec, chunk_size=chunk_size)
    else:
        progress = None
        task = None

        def update(done: int, total: int, attempts: int) -> None:
            nonlocal progress, task
            if progress is None:
                progress = Progress(
                    TextColumn("[bold]collect[/bold]"),
                    BarColumn(),
                    MofNCompleteColumn(),
                    _RateColumn(time.perf_counter(), done),
                    TimeElapsedColumn(),
                    TextColumn("ETA"),
                    TimeRemainingColumn(),
                    console=console,
                    transient=False,
                )
                progress.start()
                task = progress.add_task("collect", total=total, completed=done)
            progress.update(task, completed=done)  # type: ignore[arg-type]

        try:
            dataset = run_collect(output, spec, progress=update, chunk_size=chunk_size)
        finally:
            if progress is not None:
                progress.stop()
    elapsed = time.perf_counter() - started
    info = dataset.metadata["collection"]
    rejected = sum(info.get("rejections", {}).values())
    console.print(
        f"wrote {output}: {len(dataset)} designs ({dataset.unique_count()} unique), "
        f"{info['attempts']} attempts, {rejected} rejected, {elapsed:.1f} s"
    )


def _load(path: Path):
    from glso.data.store import load_dataset

    return load_dataset(path)


@dataset_app.command("info")
def dataset_info(
    file: Annotated[Path, typer.Argument(help="Dataset file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Size, unique designs, label and node-count histograms, rejection counts."""
    from glso.data.store import dataset_summary

    ds = _load(file)
    vocab = ds.vocabulary
    summary = dataset_summary(ds, file)
    if as_json:
        print(json.dumps(summary))
        return
    console = Console()
    grammar = summary["grammar"] or {}
    console.print(f"[bold]{file}[/bold]: glso-dataset v{summary['version']}, {summary['kind']} data")
    console.print(
        f"designs {summary['designs']}, unique {summary['unique']}, vocabulary {vocab.size} "
        f"({vocab.n_links} links x {vocab.n_joints} joints, {vocab.numbering} numbering), "
        f"contacts {'yes' if ds.has_contacts else 'no'}"
    )
    console.print(
        f"grammar {grammar.get('name')} ({grammar.get('hash')}), seed {summary['seed']}, "
        f"workers {summary['workers']}, attempts {summary['attempts']}"
    )
    if summary["subset"]:
        sub = summary["subset"]
        console.print(
            f"the first {sub['first']} of {sub['of']} designs of {sub['file']} (counts: the whole source)"
        )
    links = summary["links"]
    console.print(f"links per design: min {links['min']}, mean {links['mean']:.2f}, max {links['max']}")
    if summary["rejections"]:
        table = Table(title="rejections (filter order)")
        table.add_column("reason")
        table.add_column("count", justify="right")
        for reason, count in summary["rejections"].items():
            table.add_row(reason, str(count))
        console.print(table)
    table = Table(title="node counts")
    table.add_column("links", justify="right")
    table.add_column("designs", justify="right")
    for k, v in summary["node_count_histogram"].items():
        table.add_row(k, str(v))
    console.print(table)
    table = Table(title="labels")
    for col in ("label", "link x joint", "count"):
        table.add_column(col)
    for label, count in enumerate(summary["label_histogram"]):
        if count:
            table.add_row(str(label), vocab.describe(label), str(int(count)))
    console.print(table)


@dataset_app.command("merge")
def dataset_merge(
    files: Annotated[list[Path], typer.Argument(help="Dataset files to merge, in order.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Merged dataset file to write.")],
) -> None:
    """Concatenate datasets collected separately (same grammar, vocabulary and filters)."""
    from glso.data.store import merge, save_dataset

    if len(files) < 2:
        raise GlsoError("give at least two dataset files to merge")
    if output.exists():
        raise GlsoError(f"{output}: exists; choose another output file or remove it")
    merged = merge([_load(f) for f in files], [str(f) for f in files])
    save_dataset(merged, output)
    print(f"wrote {output} ({len(merged)} designs from {len(files)} files)")


@dataset_app.command("head")
def dataset_head(
    file: Annotated[Path, typer.Argument(help="Dataset file.")],
    n: Annotated[int, typer.Option("--n", help="Designs to keep: the file's first N.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Dataset file to write (.npz).")],
) -> None:
    """Write the first N designs of a dataset as a dataset of their own (e.g. for data-size curves)."""
    from glso.data.store import head, save_dataset

    _check_output(output)
    if output.exists():
        raise GlsoError(f"-o: {output}: exists; choose another output file or remove it")
    part = head(_load(file), n, str(file))
    save_dataset(part, output)
    print(f"wrote {output} (the first {len(part)} of {part.metadata['subset']['of']} designs of {file})")


@dataset_app.command("sample")
def dataset_sample(
    file: Annotated[Path, typer.Argument(help="Dataset file.")],
    index: Annotated[int, typer.Option("--index", "-i", help="Record index (0-based).")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Design file to write (.json).")],
) -> None:
    """Write record INDEX as a design file (its tree, explicit joints; its rule sequence if known)."""
    from glso.design.design_file import Design, save_design
    from glso.design.encoding import decode_tree
    from glso.design.mjcf import robot_to_mjcf
    from glso.design.robot import build_robot

    ds = _load(file)
    if not 0 <= index < len(ds):
        raise GlsoError(f"--index {index} is out of range ({file} has {len(ds)} designs, 0..{len(ds) - 1})")
    parents, labels = ds.tree(index)
    graph = decode_tree(parents, labels, ds.vocabulary)
    robot_to_mjcf(build_robot(graph))  # the design must compile
    rules = ds.rule_sequence(index) or None
    grammar = ds.metadata.get("grammar") or {}
    design = Design(graph, rules, grammar.get("name"), grammar.get("hash"))
    save_design(design, output)
    Console(stderr=True).print(f"wrote {output}: record {index}, {len(parents)} links, hash {design.hash}")
