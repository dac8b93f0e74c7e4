"""Command line interface. ``main`` turns user errors into one-line messages and a non-zero exit.

Each command parses its options, builds the library's config object, calls one library function and
prints; the defaults shown in ``--help`` are the config dataclasses' own, and a library error about
a setting is shown with the setting's flag (``glso.cli.flags``).
"""

from __future__ import annotations

import os
import sys
import warnings

from glso.errors import GlsoError

from .app import app
from .flags import flag_message


def _register_commands() -> None:
    # Each module registers its commands on ``app`` when imported.
    import importlib
    import pkgutil

    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name not in ("app", "flags"):
            importlib.import_module(f"{__name__}.{info.name}")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


def _mro_names(exc: BaseException) -> set[str]:
    return {cls.__name__ for cls in type(exc).__mro__}


def _hide_flag_types(command) -> None:  # type: ignore[no-untyped-def]
    """No ``<bool>`` beside a flag in ``--help``: a flag takes no value (typer shows one for every
    option); applied to every command of the tree."""
    import click

    help_option = command.get_help_option(click.Context(command))  # made once, then cached
    for param in [*getattr(command, "params", ()), help_option]:
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""
    for sub in getattr(command, "commands", {}).values():
        _hide_flag_types(sub)


def command():  # type: ignore[no-untyped-def]
    """The ``glso`` click command with every command registered (what ``main`` runs)."""
    import typer.main

    _register_commands()
    cmd = typer.main.get_command(app)
    _hide_flag_types(cmd)
    return cmd


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``glso`` console script."""
    warnings.showwarning = _show_warning  # one line per warning, no source excerpt
    try:
        code = command().main(args=argv, prog_name="glso", standalone_mode=False)
    except GlsoError as exc:
        print(f"error: {flag_message(exc)}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    except BrokenPipeError:
        os._exit(0)
    except FileNotFoundError as exc:
        print(f"error: {exc.filename or exc}: no such file", file=sys.stderr)
        sys.exit(2)
    except IsADirectoryError as exc:
        print(f"error: {exc.filename or exc}: is a directory", file=sys.stderr)
        sys.exit(2)
    except PermissionError as exc:
        print(f"error: {exc.filename or exc}: permission denied", file=sys.stderr)
        sys.exit(2)
    except Exception as exc:
        # Usage errors. typer may raise click's exceptions or those of its own vendored copy of
        # click, so match by class name rather than by class.
        names = _mro_names(exc)
        if "NoArgsIsHelpError" in names and getattr(exc, "ctx", None) is not None:
            print(exc.ctx.get_help())
            sys.exit(0)
        if "Exit" in names:
            sys.exit(getattr(exc, "exit_code", 0))
        if "Abort" in names:
            print("aborted", file=sys.stderr)
            sys.exit(130)
        if "ClickException" in names:
            message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
            ctx = getattr(exc, "ctx", None)
            hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
            print(f"error: {message}{hint}", file=sys.stderr)
            sys.exit(getattr(exc, "exit_code", 2) or 2)
        raise
    if isinstance(code, int) and code:
        sys.exit(code)


__all__ = ["app", "command", "main"]
