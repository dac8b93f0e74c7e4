"""Library settings as the command line names them: the one place where an error's setting names
(``GlsoError.fields``: ``seed``, ``max_stall``) become flags (``--seed``, ``--max-stall``)."""

from __future__ import annotations

import re

from glso.errors import GlsoError

#: Settings whose flag is not ``--`` + the name with dashes for underscores.
FLAGS = {"ppn": "--no-ppn", "sets": "--set"}


def flag(field: str) -> str:
    """The flag of a library setting (``max_stall`` -> ``--max-stall``; ``config.hidden``, a model
    file's architecture setting, -> ``--hidden``)."""
    name = field.removeprefix("config.")
    return FLAGS.get(name, "--" + name.replace("_", "-"))


def flag_message(exc: GlsoError) -> str:
    """``exc``'s message with the first mention of each of its settings written as the flag."""
    text = str(exc)
    for field in getattr(exc, "fields", ()):
        # the word itself: not inside a longer name (seeds, max_stall_x) nor a path (runs/seed/x)
        pattern = rf"(?<![\w./-]){re.escape(field)}(?![\w/-])"
        text = re.sub(pattern, lambda _m, f=field: flag(f), text, count=1)
    return text


__all__ = ["FLAGS", "flag", "flag_message"]
