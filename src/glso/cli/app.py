"""The ``glso`` typer application that every command module registers on."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="glso",
    help="glso: sample-efficient robot design automation (GLSO).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
