"""User-facing errors.

Every error a user can cause (a bad file, a bad argument) is a subclass of ``GlsoError``. The command
line prints its message on one line and exits non-zero; library callers can catch it.

An error about a setting's value speaks of the setting by its library name (``seed -1: ...``,
``budget must be at least 1``) and lists that name in ``fields``; the command line shows the same
message with the name replaced by its flag (``--seed -1: ...``), in one place (``glso.cli.flags``).
"""

from __future__ import annotations


class GlsoError(Exception):
    """Base class of errors caused by user input.

    ``field``: the name, or names, of the settings (config fields, function arguments) whose values
    the message is about, each written in the message as it is named here.
    """

    def __init__(self, *args: object, field: str | tuple[str, ...] | None = None) -> None:
        super().__init__(*args)
        self.fields: tuple[str, ...] = (field,) if isinstance(field, str) else tuple(field or ())


class GrammarError(GlsoError):
    """A grammar file or rule is malformed."""


class GrammarWarning(UserWarning):
    """A grammar file contains something that is ignored or useless (unknown keys, an unusable start)."""


class DerivationError(GlsoError):
    """A rule sequence cannot be applied."""


class DesignError(GlsoError):
    """A design file is malformed or a design cannot be built."""


class SimulationError(GlsoError):
    """A design cannot be simulated with the requested settings."""


class SearchError(GlsoError):
    """A search cannot be set up or continued (bad method, options, model or store)."""


def located(path: object, line: int | None, column: int | None, message: str) -> str:
    """Format ``path:line:column: message`` (parts that are None are left out)."""
    where = str(path)
    if line is not None:
        where += f":{line}"
        if column is not None:
            where += f":{column}"
    return f"{where}: {message}"
