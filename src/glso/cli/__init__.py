"""Command line interface. ``main`` turns user errors into one-line messages and a non-zero exit."""

from __future__ import annotations

import os
import sys
import warnings

import click

from glso.errors import GlsoError

from .app import app


def _register_commands() -> None:
    # Each module registers its commands on ``app`` when imported.
    import importlib
    import pkgutil

    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name not in ("app",):
            importlib.import_module(f"{__name__}.{info.name}")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``glso`` console script."""
    warnings.showwarning = _show_warning  # one line per warning, no source excerpt
    _register_commands()
    try:
        app(args=argv, prog_name="glso", standalone_mode=False)
    except GlsoError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        print("aborted", file=sys.stderr)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except FileNotFoundError as exc:
        print(f"error: {exc.filename or exc}: no such file", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    except BrokenPipeError:
        os._exit(0)


__all__ = ["app", "main"]
