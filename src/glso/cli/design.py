"""Design-space commands: grammar show, derive, sample, inspect, export."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from glso.errors import GlsoError
from glso.limits import check_seed

from .app import app

grammar_app = typer.Typer(help="Grammar files: show rules.", no_args_is_help=True)
app.add_typer(grammar_app, name="grammar")

GrammarOpt = Annotated[
    Path | None,
    typer.Option("--grammar", "-g", help="Grammar file (.dot or .toml); default: the shipped grammar."),
]


def _load_grammar(path: Path | None):
    from glso.grammar.loader import load_grammar

    return load_grammar(path)


def _check_output(path: Path, suffix: str) -> None:
    """``-o`` must name a file ending in ``suffix`` (as render wants .png), not a folder."""
    if path.is_dir():
        raise GlsoError(f"-o: {path}: is a directory, expected a {suffix} file name")
    if path.suffix.lower() != suffix:
        raise GlsoError(f"-o: {path}: expected a {suffix} file name")


def _parse_rules(text: str) -> list[int]:
    parts = [p.strip() for p in text.split(",")] if "," in text else text.split()
    if not parts or not all(parts):
        raise GlsoError(f"--rules: expected a comma-separated list of rule indices, got {text!r}")
    out = []
    for p in parts:
        try:
            out.append(int(p))
        except ValueError:
            raise GlsoError(f"--rules: {p!r} is not a rule index") from None
    return out


@grammar_app.command("show")
def grammar_show(
    grammar: Annotated[Path | None, typer.Argument(help="Grammar file (.dot or .toml).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """List a grammar's rules with their indices and names."""
    g = _load_grammar(grammar)
    rows = []
    for i, rule in enumerate(g.rules):
        lhs = ", ".join(n.attrs.require_label or n.name for n in rule.lhs.nodes)
        rows.append(
            {
                "index": i,
                "name": rule.name,
                "lhs_nodes": len(rule.lhs.nodes),
                "rhs_nodes": len(rule.rhs.nodes),
                "matches": lhs,
            }
        )
    if as_json:
        print(json.dumps({"name": g.name, "hash": g.content_hash, "rules": rows}))
        return
    table = Table(title=f"grammar {g.name} ({len(g.rules)} rules, hash {g.content_hash})")
    for col in ("#", "rule", "L nodes", "R nodes", "matches"):
        table.add_column(col)
    for row in rows:
        table.add_row(
            str(row["index"]), row["name"], str(row["lhs_nodes"]), str(row["rhs_nodes"]), row["matches"]
        )
    Console().print(table)


@app.command()
def derive(
    rules: Annotated[str, typer.Option("--rules", "-r", help='Rule sequence, e.g. "0,12,7".')],
    output: Annotated[Path, typer.Option("--output", "-o", help="Design file to write (.json).")],
    grammar: GrammarOpt = None,
    allow_partial: Annotated[
        bool, typer.Option("--allow-partial", help="Write the design even if it is not terminal.")
    ] = False,
) -> None:
    """Apply a rule sequence (each rule at its first applicable match) and write the design."""
    from glso.design.design_file import design_from_graph, save_design
    from glso.grammar.derive import derive as run

    _check_output(output, ".json")
    g = _load_grammar(grammar)
    seq = _parse_rules(rules)
    graph = run(g, seq)
    if not graph.is_terminal() and not allow_partial:
        raise GlsoError(
            f"the sequence ends in a non-terminal graph after {len(seq)} rules "
            "(pass --allow-partial to write it anyway)"
        )
    design = design_from_graph(graph, g, seq)
    save_design(design, output)
    print(f"wrote {output} ({len(graph.nodes)} nodes, hash {design.hash})")


@app.command()
def sample(
    n: Annotated[int, typer.Option("--n", "-n", min=1, help="Number of designs.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder for the design files.")],
    seed: Annotated[int, typer.Option("--seed", "-s", help="Random seed.")] = 0,
    grammar: GrammarOpt = None,
    depth: Annotated[int, typer.Option("--depth", min=1, help="Maximum rule-sequence length.")] = 40,
) -> None:
    """Write N random terminal designs (uniform rule choice, first match, depth <= 40) as JSON."""
    from rich.progress import Progress

    from glso.design.design_file import design_from_graph, save_design
    from glso.grammar.derive import random_derivation

    rng = random.Random(check_seed(seed))  # random.Random would take -1 as 1
    g = _load_grammar(grammar)
    if output.exists() and not output.is_dir():
        raise GlsoError(f"{output}: exists and is not a folder")
    output.mkdir(parents=True, exist_ok=True)
    width = max(4, len(str(n - 1)))
    console = Console(stderr=True)
    with Progress(transient=True, console=console, disable=not console.is_terminal) as progress:
        task = progress.add_task("sampling", total=n)
        for i in range(n):
            d = random_derivation(g, rng, max_depth=depth)
            save_design(design_from_graph(d.graph, g, d.rules), output / f"design_{i:0{width}d}.json")
            progress.advance(task)
    print(f"wrote {n} designs to {output}")


@app.command()
def inspect(
    design: Annotated[Path, typer.Argument(help="Design JSON file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Summarise a design: nodes, links, hinges (DOFs), total mass, canonical hash."""
    from glso.design.canonical import robot_hash
    from glso.design.design_file import load_design
    from glso.design.robot import build_robot

    d = load_design(design)
    robot = build_robot(d.graph)
    info = {
        "file": str(design),
        "nodes": len(d.graph.nodes),
        "edges": len(d.graph.edges),
        "links": len(robot.links),
        "hinges": robot.n_dofs,
        "fixed": sum(1 for link in robot.links[1:] if link.joint_type.value == "fixed"),
        "mass": round(robot.mass, 9),
        "terminal": d.graph.is_terminal(),
        "hash": robot_hash(robot),
        "rules": list(d.rules) if d.rules is not None else None,
        "grammar": d.grammar_name,
    }
    if as_json:
        print(json.dumps(info))
        return
    console = Console()
    console.print(f"[bold]{design}[/bold]")
    for key in ("nodes", "edges", "links", "hinges", "fixed", "mass", "terminal", "hash", "grammar"):
        value = f"{info[key]:.4f} kg" if key == "mass" else info[key]
        console.print(f"  {key:<9}{value}")
    if info["rules"] is not None:
        console.print(f"  rules    {','.join(map(str, info['rules']))}")


@app.command()
def export(
    design: Annotated[Path, typer.Argument(help="Design JSON file.")],
    fmt: Annotated[str, typer.Option("--format", "-f", help="mjcf or urdf.")],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="File to write (.xml for mjcf, .urdf for urdf).")
    ],
) -> None:
    """Export a design's robot to MJCF (MuJoCo) or URDF."""
    from glso.design.design_file import load_design
    from glso.design.robot import build_robot

    fmt = fmt.lower()
    if fmt not in ("mjcf", "urdf"):
        raise GlsoError(f"--format: expected mjcf or urdf, got {fmt!r}")
    _check_output(output, ".xml" if fmt == "mjcf" else ".urdf")
    d = load_design(design)
    robot = build_robot(d.graph)
    if not robot.is_complete():
        raise GlsoError(f"{design}: the design is not terminal, so it cannot be exported")
    name = design.stem
    if fmt == "mjcf":
        from glso.design.mjcf import robot_to_mjcf
        from glso.sim.version import motor_for

        text = robot_to_mjcf(robot, name=name, motor=motor_for())
    else:
        from glso.design.urdf import robot_to_urdf

        text = robot_to_urdf(robot, name=name)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(text)
    print(f"wrote {output}")
