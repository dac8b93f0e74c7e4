"""``glso methods``: the search methods ``--method`` accepts (list) and their options (show)."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from .app import app

methods_app = typer.Typer(
    help="Built-in and registered search methods and their options (see docs/search.md).",
    no_args_is_help=True,
)
app.add_typer(methods_app, name="methods")


@methods_app.command("list")
def methods_list_cmd(
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON list.")] = False,
) -> None:
    """List the built-in and registered search methods."""
    from glso.search.registry import describe_method, method_names

    methods = [describe_method(name) for name in method_names()]
    if as_json:
        print(json.dumps(methods, indent=1))
        return
    width = max(len(m["name"]) for m in methods)
    for m in methods:
        origin = "" if m["builtin"] else "  [registered]"
        print(f"{m['name']:<{width}}  {m['description']}{origin}")


@methods_app.command("show")
def methods_show_cmd(
    method: Annotated[str, typer.Argument(help="A method name (glso methods list).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Show a method's accounting and its options: default, constraint and what each does."""
    from glso.search.registry import describe_method

    info = describe_method(method)
    if as_json:
        print(json.dumps(info, indent=1))
        return
    invalid = "counted" if info["counts_invalid"] else "resampled, not counted"
    print(f"{info['name']}: {info['description'] or '(no description)'}")
    print(f"  invalid designs  {info['invalid_policy']} policy, {invalid}")
    print(f"  model            {'--model (a VAE)' if info['uses_model'] else 'none'}")
    if not info["options"]:
        print("  no options")
        return
    rows = []
    for o in info["options"]:
        doc = o["doc"]
        if "compatible" in o:
            doc += f" (a run stored before this option: {json.dumps(o['compatible'])})"
        rows.append((o["name"], json.dumps(o["default"]), o["constraint"], doc))
    widths = [max(len(r[i]) for r in [("option", "default", "constraint", ""), *rows]) for i in range(3)]
    print(
        f"  {'option':<{widths[0]}}  {'default':<{widths[1]}}  {'constraint':<{widths[2]}}  (--set KEY=VALUE)"
    )
    for row in rows:
        print(f"  {row[0]:<{widths[0]}}  {row[1]:<{widths[1]}}  {row[2]:<{widths[2]}}  {row[3]}")
