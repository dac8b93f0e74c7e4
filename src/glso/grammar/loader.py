"""Load a grammar from a file, choosing the reader by suffix, or the shipped default grammar."""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path

from glso.errors import GrammarError
from glso.grammar.dot import read_dot
from glso.grammar.grammar import Grammar
from glso.grammar.native import parse_native, read_native

__all__ = ["DEFAULT_GRAMMAR_RESOURCE", "default_grammar", "load_grammar"]

DEFAULT_GRAMMAR_RESOURCE = "data/default.toml"


def load_grammar(path: str | Path | None = None) -> Grammar:
    """Read the grammar at ``path`` (``.dot`` or ``.toml``); ``None`` gives the default grammar.

    The default grammar is glso's native equivalent of RoboGrammar's ``grammar_apr30.dot`` (same
    ``content_hash``). Raises GrammarError for a missing file, an unknown suffix or a bad grammar.
    """
    if path is None:
        return default_grammar()
    p = Path(path)
    if not p.exists():
        raise GrammarError(f"{path}: no such file")
    if p.is_dir():
        raise GrammarError(f"{path}: is a directory, not a grammar file")
    suffix = p.suffix.lower()
    if suffix == ".dot":
        return read_dot(p)
    if suffix == ".toml":
        return read_native(p)
    raise GrammarError(
        f"{path}: unknown grammar format {suffix or '(no suffix)'!r} "
        "(expected .dot for RoboGrammar files or .toml for glso's native format)"
    )


@functools.cache
def default_grammar() -> Grammar:
    """The shipped default grammar (read once, then cached; treat it as read-only)."""
    text = resources.files("glso.grammar").joinpath(DEFAULT_GRAMMAR_RESOURCE).read_text("utf-8")
    grammar = parse_native(text, path="<default grammar>")
    return Grammar(grammar.name, grammar.rules, grammar.start_label, source="default")
