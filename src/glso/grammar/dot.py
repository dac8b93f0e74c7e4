"""Reader for RoboGrammar's ``.dot`` grammar files.

A grammar file is a sequence of Graphviz graphs; each ``digraph NAME { ... }`` is one rewrite rule whose
subgraphs ``L`` and ``R`` hold the left- and right-hand sides. This module is a small hand-written
tokenizer plus a recursive-descent parser for the Graphviz subset RoboGrammar understands, with
RoboGrammar's semantics:

* several graphs per file, in order; keywords (``graph digraph strict subgraph node edge``) are
  case-insensitive; ``strict`` is accepted and ignored;
* ids are bare identifiers, numerals or double-quoted strings. Inside a quoted string ``\\"`` does not
  end the string, but escapes are **not** processed: the value keeps the backslash (as RoboGrammar);
* comments ``// ...``, ``# ...`` and ``/* ... */``;
* ``->`` and ``--`` are the same operator; the left operand is always the tail (parent);
* ``node [...]`` / ``edge [...]`` set defaults for the current (sub)graph scope; a subgraph copies its
  parent's defaults when it opens; graph attributes are parsed and discarded;
* nodes are identified by name: every mention starts from the node's current attributes and applies
  the new attribute list on top, so a node's L and R mentions merge into one attribute set; every
  mention adds the node to every subgraph currently open (so nodes inside a subgraph nested in ``L``
  are in ``L``);
* edge chains ``a -> b -> c [attrs]`` and subgraph operands (``{a b} -> c``: an edge from every node
  mentioned in the block); every edge is added to every subgraph currently open;
* node order is the order of first mention, edge order is file order.

Unlike RoboGrammar, which silently drops a graph that fails to parse (and every graph after it), any
syntax error or bad attribute value raises :class:`~glso.errors.GrammarError` with a one-line message
``path:line:col: what is wrong``. Unknown attribute keys are ignored, as in the original, but one
:class:`GrammarWarning` per file lists them. Ports (``a:p``) and HTML strings (``<...>``) are rejected
with a clear error.

``write_dot`` writes any grammar that the format can express as ``.dot`` text that this reader reads
back to the same ``content_hash``: every node is declared once with its attributes, in rule order,
at the top of its rule's graph, and the ``L`` and ``R`` subgraphs then mention it by name (the
semantics above, RoboGrammar's, make those mentions add it to a side without changing it).
"""

from __future__ import annotations

import itertools
import math
import re
import warnings
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

from glso.errors import GrammarError, GrammarWarning, located
from glso.grammar.grammar import Grammar, collection_paused, read_grammar_text
from glso.grammar.graph import (
    ControlMode,
    EdgeAttrs,
    JointType,
    NodeAttrs,
    Shape,
    attr_value_error,
    axis_angle_to_quat,
)
from glso.grammar.native import _axis_angle_for, _degrees_for, _rule_nodes, _same
from glso.grammar.rules import Rule, make_rule

__all__ = ["GrammarWarning", "parse_dot", "read_dot", "write_dot"]


KEYWORDS = frozenset({"graph", "digraph", "strict", "subgraph", "node", "edge"})


def read_dot(path: str | Path) -> Grammar:
    """Read a RoboGrammar ``.dot`` grammar file. The grammar is named after the file stem."""
    return parse_dot(read_grammar_text(path), path=str(path))


def parse_dot(text: str, path: str = "<string>") -> Grammar:
    """Parse the text of a ``.dot`` grammar; ``path`` is used in messages and for the grammar name."""
    with collection_paused():
        parser = _Parser(text, path)
        rules = parser.parse_file()
        unknown = parser.unknown
        del parser  # its tokens are freed before the collector is back (it would scan them)
    if unknown:
        listed = ", ".join(f"{key!r} (line {line})" for key, line in unknown.items())
        warnings.warn(f"{path}: ignored unknown attribute key(s): {listed}", GrammarWarning, stacklevel=2)
    name = Path(path).stem if path and not path.startswith("<") else path.strip("<>")
    return Grammar(name, tuple(rules), source=path)


# --------------------------------------------------------------------------------------------------
# Tokenizer


#: A statement token's parts: tail, head (None for a node), attribute list (None if none) and the
#: offset of the list.
_Stmt = tuple[str, str | None, str | None, int]


class _Tok(NamedTuple):
    kind: str  # "id", "num", "str", "op" (punctuation and edge operators), "attrs" (a list),
    # "stmt" (a whole node or edge statement), "open" (``subgraph ID {`` or ``digraph ID {``), "eof"
    text: str  # for "str": the content between the quotes, escapes kept as written; for "stmt" and
    # "open": the text of its first token (an id; the keyword as written)
    pos: int  # offset of the token's first character in ``src``
    src: str  # the whole text (shared): line and column are computed from it only when asked
    is_id: bool  # an id (identifier, numeral or quoted string) and not a keyword
    tag: str  # what the parser compares: an operator's text, a keyword in lower case, for "open" the
    # keyword in lower case and "{", else ``kind``
    parts: _Stmt | str | None  # for "stmt": the statement; for "open": the graph's or subgraph's name

    @property
    def line(self) -> int:
        return self.src.count("\n", 0, self.pos) + 1

    @property
    def col(self) -> int:
        return self.pos - self.src.rfind("\n", 0, self.pos)

    def is_kw(self, word: str) -> bool:
        return self.tag == word

    def describe(self) -> str:
        """The token as messages name it; a statement or open token is named by its first token, the
        token that reading token by token finds at the same place."""
        kind = self.kind
        if kind == "eof":
            return "end of file"
        if kind == "str" or (kind == "stmt" and self.src[self.pos] == '"'):
            return f'string "{self.text}"'
        if kind == "attrs":
            return "'['"
        return f"'{self.text}'"


#: A token (``_Tok(...)`` without the named tuple's Python-level ``__new__``: a tokenizer makes many).
_new_tok = tuple.__new__


_ID_CHAR = r"A-Za-z0-9_\u0080-\U0010ffff"
_ID = rf"[A-Za-z_\u0080-\U0010ffff][{_ID_CHAR}]*+"


def _keyword(word: str) -> str:
    """A pattern of keyword ``word`` in any ASCII case, not followed by an id character. (Only the
    ASCII letters have a lower case among the keywords' letters: ``str.lower`` maps no other
    character, or characters, to one of these words.)"""
    return "".join(f"[{c}{c.upper()}]" for c in word) + rf"(?![{_ID_CHAR}])"


#: Any keyword (what the tokenizer takes for one: its lower case is one). The lookahead for the first
#: letters of the keywords fails at once at most ids, which are then tried against no keyword.
_KEYWORD = (
    "(?=[" + "".join(sorted({c for word in KEYWORDS for c in word[0] + word[0].upper()})) + "])"
    "(?:" + "|".join(_keyword(word) for word in sorted(KEYWORDS)) + ")"
)
#: An identifier that is not a keyword.
_NAME = rf"(?!{_KEYWORD}){_ID}"
#: The content of a quoted string: any characters but a double quote, which a backslash before it
#: keeps in (as ``(?:\\"|[^"])*+``, written as runs of plain characters: the regex engine takes a run
#: at once, where it would try two alternatives at every character).
_STR_CONTENT = r'[^"\\]*+(?:\\"?[^"\\]*+)*+'
_STR = rf'"{_STR_CONTENT}"'
#: A quoted string, its content in group ``NAME``.
_STR_IN = '"(?P<{}>' + _STR_CONTENT + ')"'
#: A numeral not followed by what would make it a bad one (``_tokenize`` reports those).
_NUM_ALONE = rf"-?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?![{_ID_CHAR}.])"
_WS = r"[ \t\r\f\v\n]*+"
_VALUE = rf"{_NAME}|{_NUM_ALONE}"
#: One ``key = value`` of a well-formed attribute list, with its optional separator; groups: the key,
#: an unquoted value or a quoted one (with its quotes). A keyword is no key or value: a list with one
#: is not well-formed (reading it token by token reports it).
_ITEMS = re.compile(rf"({_NAME}){_WS}={_WS}(?:({_VALUE})|({_STR})){_WS}(?:[;,]{_WS})?")
_ITEM_PLAIN = rf"{_NAME}{_WS}={_WS}(?:{_VALUE}|{_STR}){_WS}(?:[;,]{_WS})?"
_LIST = rf"\[{_WS}(?:{_ITEM_PLAIN})*+\]"
#: Layout: white space and comments (``# ...`` and ``// ...`` to the end of the line, ``/* ... */``
#: to the first ``*/``, written as runs of characters other than ``*`` and runs of ``*``).
_LAYOUT = r"[ \t\r\f\v\n]*+(?:(?:(?:#|//)[^\n]*+|/\*[^*]*+\*++(?:[^/*][^*]*+\*++)*+/)[ \t\r\f\v\n]*+)*+"
_TOKEN = (
    rf"(?P<id>{_ID})"
    r"|(?P<op>[{}\[\]=;,:]|->|--)"
    r"|(?P<num>-?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?))"
    rf"|(?P<str>{_STR})"
    r"|(?P<open_block>/\*)"
    r'|(?P<open_str>")'
    r"|(?P<end>\Z)"
    r"|(?P<other>(?s:.))"
)
#: A node or edge statement in its most common form: a node id with one well-formed attribute list,
#: or one edge ``tail -> head`` with at most one, and the layout after it; groups: the tail
#: (unquoted, or a quoted string's content), the head (likewise, none for a node), the list of a
#: node or of an edge. What follows may not extend it (an edge operator, a port, another list): a
#: statement that is followed by one of those is read token by token.
_STMT = (
    rf"(?P<stmt>(?:(?P<tail>{_VALUE})|{_STR_IN.format('tail_q')}){_LAYOUT}"
    rf"(?:(?:->|--){_LAYOUT}(?:(?P<head>{_VALUE})|{_STR_IN.format('head_q')})"
    rf"{_LAYOUT}(?P<edge_list>{_LIST})?+|(?P<node_list>{_LIST})){_LAYOUT})"
    r"(?!->|--|[:\[])"
)
_STMT_GROUPS = ("tail", "tail_q", "head", "head_q", "edge_list", "node_list")
#: ``subgraph ID {`` or ``digraph ID {``; groups: the keyword as written, the id (unquoted, or a quoted
#: string's content).
_OPEN = (
    rf"(?P<open>(?P<open_kw>{_keyword('subgraph')}|{_keyword('digraph')}){_LAYOUT}"
    rf"(?:(?P<open_name>{_VALUE})|{_STR_IN.format('open_q')}){_LAYOUT}\{{)"
)

# One scanner for the whole file: each match skips layout and comments, then takes one token: a whole
# statement (above: most of a grammar's statements, one token instead of up to ten, its list
# converted once per distinct text, see ``_Parser.apply_list``), the opening of a named subgraph or
# graph (one token instead of three), a whole attribute list when it is well-formed and has no
# comment inside (a ``node`` or ``edge`` default list, or one of a statement that is not in the
# common form), an identifier, punctuation or edge operator, numeral, quoted string, what is
# malformed (an unterminated comment or string, any other character), or the end of the text. What
# fails an alternative is scanned by the next ones, so a list that is not well-formed is read token
# by token. Repetitions are possessive, so nothing is scanned more than a fixed number of times (an
# unterminated string never backtracks onto an escaped quote, an identifier is never cut short) and
# the scan is one linear pass over the text.
_SCAN = re.compile(rf"{_LAYOUT}(?:{_STMT}|{_OPEN}|(?P<attrs>{_LIST})|{_TOKEN})")
#: The scanner without the statement and opening alternatives: what a statement that is not where
#: a statement may begin (see ``_STMT_AFTER``) is read with.
_SCAN_LISTS = re.compile(rf"{_LAYOUT}(?:(?P<attrs>{_LIST})|{_TOKEN})")
#: The scanner without the compound alternatives: everything token by token.
_SCAN_TOKENS = re.compile(rf"{_LAYOUT}(?:{_TOKEN})")
#: The tags of the tokens after which a statement token may be taken. A statement begins after
#: ``{``, ``}``, ``;`` or the end of a statement (an id, a list, a statement); after an id that does
#: not end a statement (a graph, subgraph or attribute name) the parser finds an error at the
#: statement token where it would at its first id, with the same message. After anything else
#: (``->``, ``=``, ``[``, ``,``, a keyword, nothing) the parser would take the id as an operand,
#: name or value, so the statement is read token by token there. (An opening token needs no such
#: care: where the parser does not open a subgraph or graph it finds an error at the keyword.)
_STMT_AFTER = frozenset({"{", "}", ";", "id", "num", "str", "attrs", "]", "stmt", "subgraph{", "digraph{"})


def _tokenize(text: str, path: str, span: tuple[int, int] | None = None) -> list[_Tok]:
    """The tokens of ``text``, in time linear in its length, then three end-of-file tokens; with
    ``span`` (start, end), the tokens of that part of it one by one, without end-of-file tokens."""
    toks: list[_Tok] = []
    append = toks.append
    n = len(text)
    new = _new_tok

    def fail(i: int, message: str) -> GrammarError:
        line = text.count("\n", 0, i) + 1
        return GrammarError(located(path, line, i - text.rfind("\n", 0, i), message))

    def scan(matches: Iterator[re.Match[str]]) -> None:
        for m in matches:
            kind = m.lastgroup
            if kind == "stmt":
                if not toks or toks[-1].tag not in _STMT_AFTER:
                    scan(_SCAN_LISTS.finditer(text, m.start(kind), m.end(kind)))
                    continue
                tail, tail_q, head, head_q, edge_list, node_list = m.group(*_STMT_GROUPS)
                if tail is None:
                    tail = tail_q
                if node_list is not None:
                    stmt = (tail, None, node_list, m.start("node_list"))
                else:
                    stmt = (tail, head_q if head is None else head, edge_list, m.start("edge_list"))
                append(new(_Tok, ("stmt", tail, m.start(kind), text, False, "stmt", stmt)))
            elif kind == "open":
                word, name, name_q = m.group("open_kw", "open_name", "open_q")
                tag = word.lower() + "{"
                name = name_q if name is None else name
                append(new(_Tok, ("open", word, m.start(kind), text, False, tag, name)))
            elif kind == "op":
                word = m.group(kind)
                append(new(_Tok, ("op", word, m.start(kind), text, False, word, None)))
            elif kind == "attrs":
                append(new(_Tok, ("attrs", m.group(kind), m.start(kind), text, False, "attrs", None)))
            elif kind == "id":
                word = m.group(kind)
                lower = word.lower()
                if lower in KEYWORDS:
                    append(new(_Tok, ("id", word, m.start(kind), text, False, lower, None)))
                else:
                    append(new(_Tok, ("id", word, m.start(kind), text, True, "id", None)))
            elif kind == "str":
                i = m.start(kind)
                append(new(_Tok, ("str", text[i + 1 : m.end() - 1], i, text, True, "str", None)))
            elif kind == "num":
                i, j = m.start(kind), m.end()
                if j < n and (_ID_CHAR_RE.match(text, j) or text[j] == "."):
                    raise fail(i, f"bad numeral {text[i : j + 1]!r}")
                append(new(_Tok, ("num", m.group(kind), i, text, True, "num", None)))
            elif kind == "end":
                return
            elif kind == "open_block":
                raise fail(m.start(kind), "unterminated /* comment")
            elif kind == "open_str":
                raise fail(m.start(kind), "unterminated quoted string")
            else:
                ch = m.group(kind)
                if ch == "<":
                    raise fail(m.start(kind), "HTML strings (<...>) are not supported")
                raise fail(m.start(kind), f"unexpected character {ch!r}")

    if span is not None:
        scan(_SCAN_TOKENS.finditer(text, *span))
        return toks
    scan(_SCAN.finditer(text))
    eof = new(_Tok, ("eof", "", n, text, False, "eof", None))
    toks += [eof, eof, eof]  # looking two tokens ahead at the end needs no bounds check
    return toks


_ID_CHAR_RE = re.compile(f"[{_ID_CHAR}]")


# --------------------------------------------------------------------------------------------------
# Attribute conversion


class _Item(NamedTuple):
    """One ``key = value`` of an attribute list, with the positions of both."""

    key: str
    value: str
    key_tok: _Tok
    value_tok: _Tok


_FLOAT = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NODE_FLOATS = frozenset({"length", "radius", "density", "friction"})
_EDGE_FLOATS = frozenset({"offset", "kp", "kd", "torque", "scale"})
_SHAPES = {"capsule": Shape.CAPSULE, "cylinder": Shape.CYLINDER}
_JOINT_TYPES = {t.value: t for t in JointType}
_CONTROL_MODES = {m.value: m for m in ControlMode}
_TRUE = frozenset({"true", "yes", "1"})
_FALSE = frozenset({"false", "no", "0"})

NODE_KEYS = frozenset({"label", "require_label", "shape", "base", "color"} | _NODE_FLOATS)
EDGE_KEYS = frozenset(
    {"id", "label", "require_label", "type", "axis_angle", "joint_axis", "limits"}
    | {"control_mode", "mirror", "color"}
    | _EDGE_FLOATS
)


class _BadValue(Exception):
    pass


def _floats(value: str, count: int, what: str) -> tuple[float, ...]:
    parts = value.split()
    if len(parts) != count:
        raise _BadValue(f"expected {count} numbers ({what}), got {value!r}")
    return tuple(_float(p) for p in parts)


def _float(value: str) -> float:
    # Like a C++ stream read: leading whitespace skipped, a decimal number with optional exponent.
    # Unlike a stream read, trailing garbage is an error rather than ignored.
    s = value.strip()
    if not _FLOAT.fullmatch(s):
        raise _BadValue(f"expected a number, got {value!r}")
    return float(s)


def _bool(value: str) -> bool:
    s = value.strip()
    if s in _TRUE:
        return True
    if s in _FALSE:
        return False
    raise _BadValue(f"expected a boolean (true/yes/1 or false/no/0), got {value!r}")


def _choice(value: str, table: dict, what: str):
    try:
        return table[value]
    except KeyError:
        expected = ", ".join(table)
        raise _BadValue(f"unknown {what} {value!r} (expected one of: {expected})") from None


def _in_range(key: str, value: Any) -> Any:
    """``value`` if attribute ``key`` may take it (the ranges design files are checked against)."""
    problem = attr_value_error(key, value)
    if problem is not None:
        raise _BadValue(problem)
    return value


def _node_change(key: str, value: str) -> dict[str, object]:
    if key in ("label", "require_label"):
        return {key: value}
    if key in _NODE_FLOATS:
        return {key: _in_range(key, _float(value))}
    if key == "shape":
        return {"shape": _choice(value, _SHAPES, "shape")}
    if key == "base":
        return {"base": _bool(value)}
    if key == "color":
        return {"color": _in_range(key, _floats(value, 3, "r g b"))}
    raise AssertionError(key)


def _edge_change(key: str, value: str) -> dict[str, object]:
    if key in ("id", "label", "require_label"):
        return {key: value}
    if key in _EDGE_FLOATS:
        return {key: _in_range(key, _float(value))}
    if key == "type":
        return {"type": _choice(value, _JOINT_TYPES, "joint type")}
    if key == "control_mode":
        return {"control_mode": _choice(value, _CONTROL_MODES, "control mode")}
    if key == "mirror":
        return {"mirror": _bool(value)}
    if key == "axis_angle":
        ax, ay, az, deg = _floats(value, 4, "axis x y z and angle in degrees")
        if not (ax or ay or az):
            raise _BadValue(f"the rotation axis (x y z) must not be zero, got {value!r}")
        return {"joint_rot": axis_angle_to_quat(ax, ay, az, deg)}
    if key == "joint_axis":
        return {"joint_axis": _in_range(key, _floats(value, 3, "x y z"))}
    if key == "color":
        return {"color": _in_range(key, _floats(value, 3, "r g b"))}
    if key == "limits":
        lo, hi = _in_range(key, _floats(value, 2, "lower and upper limit in degrees"))
        return {"limits": (math.radians(lo), math.radians(hi))}
    raise AssertionError(key)


# --------------------------------------------------------------------------------------------------
# Parser


_Attrs = TypeVar("_Attrs", NodeAttrs, EdgeAttrs)
_NODE_DEFAULTS = NodeAttrs()
_EDGE_DEFAULTS = EdgeAttrs()


@dataclass(slots=True)
class _Scope:
    name: str | None  # None for the root graph and anonymous subgraphs
    node_defaults: NodeAttrs
    edge_defaults: EdgeAttrs
    members: dict[str, None] = field(default_factory=dict)  # nodes mentioned in this block, ordered


@dataclass(slots=True)
class _NodeState:
    """A node being read: a ``RuleNode`` whose attributes and sides may still change (``make_rule``
    reads the same four fields)."""

    name: str
    attrs: NodeAttrs
    in_lhs: bool = False
    in_rhs: bool = False


class _EdgeState(NamedTuple):
    """An edge read: the five fields of a ``RuleEdge`` that ``make_rule`` reads, as a tuple (a grammar
    has many; made by ``_new_tok``, without the frozen dataclass's per-field ``__init__``)."""

    tail: str
    head: str
    attrs: EdgeAttrs
    in_lhs: bool
    in_rhs: bool


class _Parser:
    def __init__(self, text: str, path: str) -> None:
        self.path = path
        self.src = text
        self.toks = _tokenize(text, path)
        self.pos = 0
        self.unknown: dict[str, int] = {}  # unknown attribute key -> first line
        # (node?, id(attrs), list text) -> attrs with the list applied: see apply_list
        self.converted: dict[tuple[bool, int, str], Any] = {}
        self.kept: list[Any] = []
        # per-graph state
        self.nodes: dict[str, _NodeState] = {}
        self.edges: list[_EdgeState] = []  # made once: an edge is never changed after its statement
        self.shared: dict[tuple[Any, ...], Any] = {}  # equal nodes of the rules: see make_rule
        self.scopes: list[_Scope] = []
        self.members: list[dict[str, None]] = []  # the ``members`` of the open subgraphs
        self.subgraph_names: set[str] = set()
        self.in_lhs = self.in_rhs = False

    # -- token helpers ---------------------------------------------------------------------------

    def peek(self, ahead: int = 0) -> _Tok:
        return self.toks[self.pos + ahead]  # ahead is 0 or 1; the list ends in three eof tokens

    def next(self) -> _Tok:
        tok = self.toks[self.pos]
        if tok.kind != "eof":
            self.pos += 1
        return tok

    def error(self, tok: _Tok, msg: str) -> GrammarError:
        return GrammarError(located(self.path, tok.line, tok.col, msg))

    def at_op(self, text: str) -> bool:
        return self.toks[self.pos].tag == text

    def expect_op(self, text: str, context: str) -> _Tok:
        tok = self.next()
        if tok.kind != "op" or tok.text != text:
            raise self.error(tok, f"expected '{text}' {context}, found {tok.describe()}")
        return tok

    def expect_id(self, context: str) -> _Tok:
        tok = self.next()
        if not tok.is_id:
            raise self.error(tok, f"expected {context}, found {tok.describe()}")
        return tok

    # -- file and graphs -------------------------------------------------------------------------

    def parse_file(self) -> list[Rule]:
        rules: list[Rule] = []
        while self.peek().kind != "eof":
            rules.append(self.parse_graph())
        if not rules:
            raise GrammarError(located(self.path, None, None, "no graphs (rules) found"))
        return rules

    def parse_graph(self) -> Rule:
        first = self.next()
        kw = first
        if kw.is_kw("strict"):
            kw = self.next()
        if kw.tag == "digraph{":  # the keyword, name and '{' in one token
            name: str = kw.parts  # type: ignore[assignment]
        else:
            if not (kw.is_kw("digraph") or kw.is_kw("graph")):
                raise self.error(kw, f"expected 'digraph', found {kw.describe()}")
            name_tok = self.peek()
            if not name_tok.is_id:
                raise self.error(name_tok, f"expected a rule name after '{kw.text}'")
            self.next()
            name = name_tok.text
            self.expect_op("{", f"after graph name {name!r}")
        self.nodes, self.edges, self.subgraph_names = {}, [], set()
        self.scopes = [_Scope(None, _NODE_DEFAULTS, _EDGE_DEFAULTS)]  # shared: see apply_list
        self.members = []
        self.in_lhs = self.in_rhs = False  # inside a subgraph named L (R), at any depth
        self.parse_stmt_list()
        self.expect_op("}", "to close the graph")  # parse_stmt_list stops only at '}' or errors
        return self.build_rule(name, first)

    def build_rule(self, name: str, at: _Tok) -> Rule:
        for side in ("L", "R"):
            if side not in self.subgraph_names:
                raise self.error(at, f"rule {name!r} has no subgraph {side}")
        try:
            return make_rule(name, self.nodes.values(), self.edges, self.shared)  # type: ignore[arg-type]
        except GrammarError as exc:
            raise self.error(at, str(exc)) from None

    # -- statements ------------------------------------------------------------------------------

    def parse_stmt_list(self) -> None:
        toks = self.toks
        while True:
            tok = toks[self.pos]
            tag = tok.tag
            if tag == "stmt":
                self.pos += 1
                self.read_stmt(tok.parts)  # type: ignore[arg-type]
            elif tag == "}":
                return
            elif tag == "eof":
                raise self.error(tok, "unexpected end of file, expected '}'")
            else:
                self.parse_stmt()
            if toks[self.pos].tag == ";":
                self.pos += 1

    def read_stmt(self, stmt: _Stmt) -> None:
        """A statement token (see ``_STMT``): what ``parse_stmt`` does with the same statement (with
        ``mention`` written out, for the tail and the head: most of a grammar is statements)."""
        tail, head, text, at = stmt
        nodes, members, in_lhs, in_rhs = self.nodes, self.members, self.in_lhs, self.in_rhs
        state = nodes.get(tail)
        if state is None:
            state = nodes[tail] = _NodeState(tail, self.scopes[-1].node_defaults)
        for block in members:
            block[tail] = None
        if in_lhs:
            state.in_lhs = True
        if in_rhs:
            state.in_rhs = True
        if head is None:  # a node and its list
            state.attrs = self.apply_list(state.attrs, text, at, True)  # type: ignore[arg-type]
            return
        state = nodes.get(head)
        if state is None:
            state = nodes[head] = _NodeState(head, self.scopes[-1].node_defaults)
        for block in members:
            block[head] = None
        if in_lhs:
            state.in_lhs = True
        if in_rhs:
            state.in_rhs = True
        attrs = self.scopes[-1].edge_defaults
        if text is not None:
            attrs = self.apply_list(attrs, text, at, False)
        self.edges.append(_new_tok(_EdgeState, (tail, head, attrs, in_lhs, in_rhs)))

    def parse_stmt(self) -> None:
        tok = self.toks[self.pos]
        kind = tok.tag
        if kind in ("graph", "node", "edge"):
            self.next()
            if not self.at_attrs():
                raise self.error(self.peek(), f"expected '[' after '{tok.text}'")
            scope = self.scopes[-1]
            if kind == "node":
                scope.node_defaults = self.parse_attrs(scope.node_defaults, True)
            elif kind == "edge":
                scope.edge_defaults = self.parse_attrs(scope.edge_defaults, False)
            else:
                self.parse_attrs(NodeAttrs(), None)  # graph attributes are discarded
            return
        if kind in ("subgraph{", "subgraph", "{"):
            operand = self.parse_subgraph()
            if self.at_edge_op():
                self.parse_edge_rest(operand)
            return
        if tok.is_id:
            if self.toks[self.pos + 1].tag == "=":
                self.next()
                self.next()
                self.expect_id("a value after '='")
                return  # a graph attribute: discarded
            name = self.parse_node_id()
            if self.at_edge_op():
                self.parse_edge_rest([name])
                return
            state = self.nodes[name]
            state.attrs = self.parse_attrs(state.attrs, True)
            return
        raise self.error(tok, f"expected a statement, found {tok.describe()}")

    def at_attrs(self) -> bool:
        return self.toks[self.pos].tag in ("attrs", "[")

    def at_edge_op(self) -> bool:
        return self.toks[self.pos].tag in ("->", "--")

    def parse_node_id(self) -> str:
        """A node mention: the node (made with the scope's defaults if new) joins every open
        subgraph, and L or R when one of them is L or R."""
        name = self.toks[self.pos].text  # an id: the callers checked
        self.pos += 1
        if self.toks[self.pos].tag == ":":
            raise self.error(self.peek(), "ports (node:port) are not supported")
        self.mention(name)
        return name

    def mention(self, name: str) -> _NodeState:
        """Node ``name`` mentioned: made with the scope's defaults if new, added to every open
        subgraph and to L or R when one of them is L or R; returns its state."""
        state = self.nodes.get(name)
        if state is None:
            state = self.nodes[name] = _NodeState(name, self.scopes[-1].node_defaults)
        for members in self.members:
            members[name] = None  # (a node already there keeps its place)
        if self.in_lhs:
            state.in_lhs = True
        if self.in_rhs:
            state.in_rhs = True
        return state

    def parse_subgraph(self) -> Collection[str]:
        """Parse ``[subgraph [ID]] { stmts }``; returns the nodes mentioned inside, in order (the keys
        of the block's ``members``, which nothing changes once the block is closed)."""
        name: str | None = None
        tok = self.toks[self.pos]
        if tok.tag == "subgraph{":  # the keyword, name and '{' in one token
            self.pos += 1
            name = tok.parts  # type: ignore[assignment]
            self.subgraph_names.add(name)  # type: ignore[arg-type]
        else:
            if tok.is_kw("subgraph"):
                self.next()
                if self.peek().is_id:
                    name = self.next().text
                    self.subgraph_names.add(name)
            self.expect_op("{", "to open the subgraph")
        parent = self.scopes[-1]
        scope = _Scope(name, parent.node_defaults, parent.edge_defaults)
        self.scopes.append(scope)
        self.members.append(scope.members)
        outer = self.in_lhs, self.in_rhs
        self.in_lhs = self.in_lhs or name == "L"
        self.in_rhs = self.in_rhs or name == "R"
        self.parse_stmt_list()
        self.expect_op("}", "to close the subgraph")
        self.scopes.pop()
        self.members.pop()
        self.in_lhs, self.in_rhs = outer
        return scope.members.keys()

    def parse_edge_rest(self, first: Collection[str]) -> None:
        operands = [first]
        while self.at_edge_op():
            self.next()
            tok = self.peek()
            if tok.tag in ("subgraph{", "subgraph", "{"):
                operands.append(self.parse_subgraph())
            elif tok.is_id:
                operands.append([self.parse_node_id()])
            else:
                raise self.error(tok, f"expected a node or subgraph after '->', found {tok.describe()}")
        attrs = self.parse_attrs(self.scopes[-1].edge_defaults, False)
        in_lhs, in_rhs = self.in_lhs, self.in_rhs
        for tails, heads in itertools.pairwise(operands):
            for tail in tails:
                for head in heads:
                    self.edges.append(_new_tok(_EdgeState, (tail, head, attrs, in_lhs, in_rhs)))

    # -- attributes ------------------------------------------------------------------------------

    def parse_attrs(self, attrs: _Attrs, node: bool | None) -> _Attrs:
        """``attrs`` with every attribute list that follows applied in order (none: ``attrs``), as
        node attributes, edge attributes, or (``node`` None) only checked, for graph attributes."""
        while True:
            tok = self.toks[self.pos]
            if tok.tag == "attrs":
                self.pos += 1
                attrs = self.apply_list(attrs, tok.text, tok.pos, node)
            elif tok.tag == "[":
                items = self.parse_attr_list()
                if node is not None:
                    attrs = self.apply_node(attrs, items) if node else self.apply_edge(attrs, items)
            else:
                return attrs

    def apply_list(self, attrs: _Attrs, text: str, at: int, node: bool | None) -> _Attrs:
        """``attrs`` with the well-formed attribute list ``text`` (at offset ``at``) applied. A grammar
        repeats its lists (the same link or joint, the same defaults), so each distinct (``attrs``,
        list text) pair is converted once per file; the first conversion also records unknown keys
        and raises on bad values, with the positions of the key and value."""
        if node is None:
            return attrs
        key = (node, id(attrs), text)
        found = self.converted.get(key)
        if found is not None:
            return found
        changes = self.quick_changes(text, node)
        if changes is not None:
            result = attrs.replace(**changes) if changes else attrs
        else:
            items = self.list_items(text, at)
            result = self.apply_node(attrs, items) if node else self.apply_edge(attrs, items)  # type: ignore[arg-type]
        self.converted[key] = result
        self.kept.append(attrs)  # alive, so that no other attribute set takes its id
        return result

    def quick_changes(self, text: str, node: bool) -> dict[str, object] | None:
        """The changes the well-formed list ``text`` makes, read without positions; None if a value is
        bad or a key unknown and not yet recorded (``apply_node``/``apply_edge`` say where)."""
        changes: dict[str, object] = {}  # later items win, as if applied one by one
        keys, change = (NODE_KEYS, _node_change) if node else (EDGE_KEYS, _edge_change)
        unknown = self.unknown
        for name, plain, quoted in _ITEMS.findall(text, 1, len(text) - 1):
            if name in keys:
                try:
                    changes.update(change(name, plain or quoted[1:-1]))
                except _BadValue:
                    return None
            elif name not in unknown:
                return None
        return changes

    def list_items(self, text: str, at: int) -> list[_Item]:
        """The items of the well-formed attribute list ``text`` at offset ``at``, with positions."""
        src, items, new = self.src, [], _new_tok
        for m in _ITEMS.finditer(src, at + 1, at + len(text) - 1):
            name = new(_Tok, ("id", m.group(1), m.start(1), src, True, "id", None))
            if m.group(3) is None:
                value = new(_Tok, ("id", m.group(2), m.start(2), src, True, "id", None))
            else:
                value = new(_Tok, ("str", m.group(3)[1:-1], m.start(3), src, True, "str", None))
            items.append(_Item(name.text, value.text, name, value))
        return items

    def parse_attr_list(self) -> list[_Item]:
        """The items of one attribute list ``[ ... ]`` read token by token."""
        items: list[_Item] = []
        if self.at_op("["):
            opened = self.next()
            last: _Tok | None = None  # the last token of the previous item
            toks = self.toks
            while not self.at_op("]"):
                pos = self.pos
                key_tok, after, value_tok = toks[pos], toks[pos + 1], toks[pos + 2]
                starts_item = key_tok.is_id and after.kind == "op" and after.text == "="
                if starts_item and value_tok.is_id:  # the common case, without the checks below
                    items.append(_Item(key_tok.text, value_tok.text, key_tok, value_tok))
                    self.pos = pos + 3
                    last = value_tok
                    if self.at_op(";") or self.at_op(","):
                        last = self.next()
                    continue
                if last is not None and not starts_item:
                    # After an item only ']' or another item may follow: what does not is reported
                    # where the list should have been closed, not where the next statement begins.
                    end = last.col + len(last.text) + (2 if last.kind == "str" else 0)
                    raise GrammarError(
                        located(
                            self.path,
                            last.line,
                            end,
                            f"missing ']' to close the attribute list opened at line {opened.line} "
                            f"(found {key_tok.describe()} next)",
                        )
                    )
                if key_tok.kind == "eof":
                    raise self.error(key_tok, "unexpected end of file, expected ']'")
                key_tok = self.expect_id("an attribute name or ']'")
                self.expect_op("=", f"after attribute name {key_tok.text!r}")
                value_tok = self.expect_id(f"a value for attribute {key_tok.text!r}")
                items.append(_Item(key_tok.text, value_tok.text, key_tok, value_tok))
                last = value_tok
                if self.at_op(";") or self.at_op(","):
                    last = self.next()
            self.next()
        return items

    def apply_node(self, attrs: NodeAttrs, items: list[_Item]) -> NodeAttrs:
        changes: dict[str, object] = {}  # later items win, as if applied one by one
        for item in items:
            if item.key not in NODE_KEYS:
                if item.key not in self.unknown:  # (a token's line is counted when asked for)
                    self.unknown[item.key] = item.key_tok.line
                continue
            try:
                changes.update(_node_change(item.key, item.value))
            except _BadValue as exc:
                raise self.error(item.value_tok, f"node attribute {item.key!r}: {exc}") from None
        return attrs.replace(**changes) if changes else attrs

    def apply_edge(self, attrs: EdgeAttrs, items: list[_Item]) -> EdgeAttrs:
        changes: dict[str, object] = {}  # later items win, as if applied one by one
        for item in items:
            if item.key not in EDGE_KEYS:
                if item.key not in self.unknown:  # (a token's line is counted when asked for)
                    self.unknown[item.key] = item.key_tok.line
                continue
            try:
                changes.update(_edge_change(item.key, item.value))
            except _BadValue as exc:
                raise self.error(item.value_tok, f"edge attribute {item.key!r}: {exc}") from None
        return attrs.replace(**changes) if changes else attrs


# --------------------------------------------------------------------------------------------------
# Writer


def write_dot(grammar: Grammar) -> str:
    """``grammar`` as RoboGrammar ``.dot`` text; ``parse_dot`` of it has the same ``content_hash``.

    The file's name gives the grammar's name when it is read. What ``.dot`` cannot say raises
    ``GrammarError`` naming the rule and the attribute: a start label other than ``robot``, a joint
    rotation that no ``axis_angle`` reproduces exactly, limits that no degree values reproduce, or a
    string with a double quote that is not preceded by a backslash or ending in one (the format keeps
    backslashes and has no other escape).
    """

    if grammar.start_label != DEFAULT_START:
        raise GrammarError(
            f"grammar {grammar.name!r}: start label {grammar.start_label!r}; a .dot grammar always starts "
            f"from {DEFAULT_START!r} (write it as a native .toml grammar instead)"
        )
    out = [f"// {grammar.name}: written by glso.grammar.dot.write_dot"]
    for rule in grammar.rules:
        where = f"rule {rule.name!r}"
        try:
            nodes = _rule_nodes(rule)
        except ValueError as exc:
            raise GrammarError(str(exc)) from None
        out += ["", f"digraph {_dot_str(rule.name, where)} {{"]
        for name, _side, attrs in nodes:
            items = _dot_node_items(attrs, f"{where}, node {name!r}")
            out.append(f"  {_dot_str(name, where)}{_dot_attrs(items)};")
        for side, graph in (("L", rule.lhs), ("R", rule.rhs)):
            out.append(f"  subgraph {side} {{")
            for node in graph.nodes:
                out.append(f"    {_dot_str(node.name, where)};")
            for edge in graph.edges:
                tail, head = graph.nodes[edge.tail].name, graph.nodes[edge.head].name
                items = _dot_edge_items(edge.attrs, f"{where}, edge {tail} -> {head}")
                out.append(f"    {_dot_str(tail, where)} -> {_dot_str(head, where)}{_dot_attrs(items)};")
            out.append("  }")
        out.append("}")
    return "\n".join(out) + "\n"


#: The label RoboGrammar's ``.dot`` grammars start from (``Grammar.start_label``'s default).
DEFAULT_START = "robot"


def _dot_str(value: str, where: str) -> str:
    """``value`` as a quoted ``.dot`` id that reads back as exactly ``value``."""
    unquoted = any(ch == '"' and (i == 0 or value[i - 1] != "\\") for i, ch in enumerate(value))
    if unquoted or value.endswith("\\") or "\n" in value:
        raise GrammarError(
            f"{where}: {value!r} cannot be written in .dot (a double quote not preceded by a backslash, "
            "a trailing backslash or a line break); write the grammar as a native .toml grammar instead"
        )
    return f'"{value}"'


def _dot_attrs(items: list[tuple[str, str]]) -> str:
    if not items:
        return ""
    return " [" + ", ".join(f'{key}="{value}"' for key, value in items) + "]"


def _dot_float(x: float) -> str:
    return repr(float(x))


def _dot_floats(xs: Any) -> str:
    return " ".join(_dot_float(x) for x in xs)


def _dot_node_items(attrs: NodeAttrs, where: str) -> list[tuple[str, str]]:

    d = NodeAttrs()
    items: list[tuple[str, str]] = []
    for key in ("label", "require_label"):
        if getattr(attrs, key) != getattr(d, key):
            items.append((key, _dot_str(getattr(attrs, key), where)[1:-1]))
    if attrs.shape is not d.shape:
        if attrs.shape not in _SHAPES.values():
            raise GrammarError(f"{where}: shape {attrs.shape.value!r} cannot be written in .dot")
        items.append(("shape", attrs.shape.value))
    for key in ("length", "radius", "density", "friction"):
        if not _same(getattr(attrs, key), getattr(d, key)):
            items.append((key, _dot_float(getattr(attrs, key))))
    if attrs.base:
        items.append(("base", "true"))
    if not _same(attrs.color, d.color):
        items.append(("color", _dot_floats(attrs.color)))
    return items


def _dot_edge_items(attrs: EdgeAttrs, where: str) -> list[tuple[str, str]]:

    d = EdgeAttrs()
    items: list[tuple[str, str]] = []
    for key in ("id", "label", "require_label"):
        if getattr(attrs, key) != getattr(d, key):
            items.append((key, _dot_str(getattr(attrs, key), where)[1:-1]))
    if attrs.type is not d.type:
        items.append(("type", attrs.type.value))
    if not _same(attrs.offset, d.offset):
        items.append(("offset", _dot_float(attrs.offset)))
    if not _same(attrs.joint_rot, d.joint_rot):
        axis_angle = _axis_angle_for(attrs.joint_rot)
        if axis_angle is None:
            raise GrammarError(
                f"{where}: joint rotation {attrs.joint_rot} has no exact axis_angle; "
                "write the grammar as a native .toml grammar (quaternion) instead"
            )
        items.append(("axis_angle", _dot_floats(axis_angle)))
    if not _same(attrs.joint_axis, d.joint_axis):
        items.append(("joint_axis", _dot_floats(attrs.joint_axis)))
    for key in ("kp", "kd", "torque"):
        if not _same(getattr(attrs, key), getattr(d, key)):
            items.append((key, _dot_float(getattr(attrs, key))))
    if not _same(attrs.limits, d.limits):
        degrees = [_degrees_for(r) for r in attrs.limits]
        if None in degrees:
            raise GrammarError(
                f"{where}: limits {attrs.limits} (radians) have no exact degree values; "
                "write the grammar as a native .toml grammar (limits_rad) instead"
            )
        items.append(("limits", _dot_floats(degrees)))
    if attrs.control_mode is not d.control_mode:
        items.append(("control_mode", attrs.control_mode.value))
    if not _same(attrs.scale, d.scale):
        items.append(("scale", _dot_float(attrs.scale)))
    if attrs.mirror:
        items.append(("mirror", "true"))
    if not _same(attrs.color, d.color):
        items.append(("color", _dot_floats(attrs.color)))
    return items
