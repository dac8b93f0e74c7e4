"""Command line interface. ``main`` turns user errors into one-line messages and a non-zero exit."""

from __future__ import annotations

import os
import sys
import warnings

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


def _mro_names(exc: BaseException) -> set[str]:
    return {cls.__name__ for cls in type(exc).__mro__}


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``glso`` console script."""
    warnings.showwarning = _show_warning  # one line per warning, no source excerpt
    _register_commands()
    try:
        code = app(args=argv, prog_name="glso", standalone_mode=False)
    except GlsoError as exc:
        print(f"error: {exc}", file=sys.stderr)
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


__all__ = ["app", "main"]
