"""How a search method declares its options: one frozen dataclass, checked in one place.

A method's options are a frozen dataclass that subclasses ``MethodOptions``, with one field per
option, each declared with ``option(default, constraint)``::

    @dataclass(frozen=True)
    class GAOptions(MethodOptions):
        method: ClassVar[str] = "ga"
        pop_size: int = option(50, Integer(min=1), "designs kept between generations")
        ridge: float = option(1.0, Number(min=0, min_open=True), "the surrogate's ridge penalty")

The field's type, default, constraint and description are written there once. Building an instance
(``GAOptions(pop_size=0)`` or ``GAOptions.from_dict({"pop_size": 0})``) checks every value, and a bad
one raises ``MethodOptionError`` with one uniform line naming the option and the value::

    option 'ga.pop_size': must be an integer >= 1, got 0

The value types are those of the command line's ``--set KEY=VALUE`` (``parse_value``: JSON, else the
text) and of a plan's ``set`` table: an ``Integer`` takes an int (not a bool, not 3.0), a ``Number``
takes an int or a float and stores a finite float (``3`` becomes ``3.0``), a ``Flag`` takes a bool. A
bound of a constraint may name another option of the same method (``Integer(min=1, max="raw_samples")``).

What a run stores follows from the instance: ``to_dict`` (``resolved_options``: every option in
force) and ``changed`` (``options``, part of the run's key: those that differ from the defaults).
An option added after runs were stored declares ``compatible=`` the value that does what the method did
before it existed; such a stored run is taken to have run with that value (``stored``).

This module imports neither numpy nor torch, so that the command line and the registry
(``glso.search.registry``) can read every method's options without loading a method.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar, Self

from glso.errors import SearchError
from glso.limits import OptionError

#: A run stops ("stalled") after this many consecutive records that do not count
#: (``glso.search.runner``; ``--max-stall`` and a plan's ``max_stall``). Not a method option: the
#: runner's, declared here because this module is cheap to import. Longer than any searcher's own
#: retry loop (MCTS tries up to 1000 rollouts per iteration).
DEFAULT_MAX_STALL = 1000


class MethodOptionError(SearchError, OptionError):
    """A method option that does not exist, or whose value is of the wrong type or out of range."""

    def __init__(self, method: str, name: str, requirement: str, value: Any = MISSING) -> None:
        self.method, self.name, self.requirement, self.value = method, name, requirement, value
        got = "" if value is MISSING else f", got {_show(value)}"
        super().__init__(f"option '{method}.{name}': {requirement}{got}")


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    return str(value)


class _Invalid(Exception):
    """A value that a constraint refuses (``MethodOptions`` turns it into a ``MethodOptionError``)."""


Bound = int | float | str | None


def _bound(value: Bound, options: Any) -> float | None:
    """A constraint's bound: a number, or the value of the option it names."""
    return getattr(options, value) if isinstance(value, str) else value


@dataclass(frozen=True)
class Flag:
    """``true`` or ``false``."""

    def coerce(self, value: Any) -> bool:
        if not isinstance(value, bool):
            raise _Invalid
        return value

    def admits(self, value: Any, options: Any) -> bool:
        return True

    def describe(self) -> str:
        return "true or false"


@dataclass(frozen=True)
class Integer:
    """An integer (not a bool), ``min <= value <= max`` where given."""

    min: Bound = None
    max: Bound = None

    def coerce(self, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _Invalid
        return value

    def admits(self, value: Any, options: Any) -> bool:
        low, high = _bound(self.min, options), _bound(self.max, options)
        return (low is None or value >= low) and (high is None or value <= high)

    def describe(self) -> str:
        if self.min is not None and self.max is not None:
            return f"an integer from {self.min} to {self.max}"
        if self.min is not None:
            return f"an integer >= {self.min}"
        if self.max is not None:
            return f"an integer <= {self.max}"
        return "an integer"


@dataclass(frozen=True)
class Number:
    """A finite number (an int is taken as a float), within ``min`` and ``max`` where given; an open
    end (``min_open``, ``max_open``) excludes the bound itself."""

    min: Bound = None
    max: Bound = None
    min_open: bool = False
    max_open: bool = False

    def coerce(self, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _Invalid
        value = float(value)
        if not math.isfinite(value):
            raise _Invalid
        return value

    def admits(self, value: Any, options: Any) -> bool:
        low, high = _bound(self.min, options), _bound(self.max, options)
        if low is not None and (value <= low if self.min_open else value < low):
            return False
        return high is None or (value < high if self.max_open else value <= high)

    def describe(self) -> str:
        if self.min is not None and self.max is not None:
            if not (self.min_open or self.max_open):
                return f"a finite number from {self.min} to {self.max}"
            left, right = "(" if self.min_open else "[", ")" if self.max_open else "]"
            return f"a finite number in {left}{self.min}, {self.max}{right}"
        if self.min is not None:
            return f"a finite number {'>' if self.min_open else '>='} {self.min}"
        if self.max is not None:
            return f"a finite number {'<' if self.max_open else '<='} {self.max}"
        return "a finite number"


Constraint = Flag | Integer | Number


def option(default: Any, check: Constraint, doc: str = "", *, compatible: Any = MISSING) -> Any:
    """Declare one option of a ``MethodOptions`` dataclass: its default, its constraint, what it does
    (``doc``) and, for an option added after runs were stored, ``compatible``: the value that does what
    the method did before the option existed (module docstring)."""
    return field(default=default, metadata={"check": check, "doc": doc, "compatible": compatible})


@dataclass(frozen=True)
class MethodOptions:
    """Base class of a method's options (module docstring): building an instance checks it."""

    #: The method's name, for the messages (``option 'METHOD.NAME': ...``).
    method: ClassVar[str] = ""

    def __post_init__(self) -> None:
        name = self.method or type(self).__name__
        declared = fields(self)
        for f in declared:  # types first, so that a bound naming another option compares numbers
            check = f.metadata.get("check")
            if check is None:
                raise TypeError(f"{type(self).__name__}.{f.name} is not declared with option()")
            try:
                object.__setattr__(self, f.name, check.coerce(getattr(self, f.name)))
            except _Invalid:
                raise MethodOptionError(
                    name, f.name, f"must be {check.describe()}", getattr(self, f.name)
                ) from None
        for f in declared:
            check = f.metadata["check"]
            if not check.admits(getattr(self, f.name), self):
                raise MethodOptionError(name, f.name, f"must be {check.describe()}", getattr(self, f.name))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any] | None = None, method: str | None = None) -> Self:
        """The options with ``values`` changed from the defaults; an unknown name, a value of the
        wrong type or out of range raises ``MethodOptionError`` (``method`` names the method in it)."""
        name = method or cls.method or cls.__name__
        known = cls.names()
        for key in values or {}:
            if key not in known:
                listed = ", ".join(sorted(known)) or "none"
                raise MethodOptionError(name, str(key), f"no such option ({name}'s options: {listed})")
        try:
            return cls(**dict(values or {}))
        except MethodOptionError as exc:  # named after the method it was registered as
            if exc.method == name:
                raise
            raise MethodOptionError(name, exc.name, exc.requirement, exc.value) from None

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Every option at its default."""
        return cls().to_dict()

    @classmethod
    def compatible(cls) -> dict[str, Any]:
        """The options added after runs were stored, each with its ``compatible`` value."""
        return {
            f.name: f.metadata["compatible"] for f in fields(cls) if f.metadata["compatible"] is not MISSING
        }

    @classmethod
    def describe(cls) -> list[tuple[str, Any, str, str]]:
        """(name, default, constraint, description) of every option, in declaration order."""
        return [(f.name, f.default, f.metadata["check"].describe(), f.metadata["doc"]) for f in fields(cls)]

    @classmethod
    def stored(cls, resolved: Mapping[str, Any]) -> dict[str, Any]:
        """A stored run's ``resolved_options``, completed with the ``compatible`` values it predates."""
        return {**{k: v for k, v in cls.compatible().items() if k not in resolved}, **resolved}

    def to_dict(self) -> dict[str, Any]:
        """Every option in force (a run's ``resolved_options``)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def changed(self) -> dict[str, Any]:
        """The options that differ from the defaults, by name (a run's ``options``, part of its key)."""
        return changed_options(self.to_dict(), self.defaults())


def changed_options(options: Mapping[str, Any], defaults: Mapping[str, Any]) -> dict[str, Any]:
    """The items of ``options`` that differ from ``defaults`` (or are not among them), by name."""
    return {k: v for k, v in sorted(options.items()) if defaults.get(k, MISSING) != v}


@dataclass(frozen=True)
class NoOptions(MethodOptions):
    """The options of a method that has none."""


def parse_value(text: str) -> Any:
    """The value of ``--set KEY=VALUE``: JSON (``3``, ``0.5``, ``true``, ``"x"``), else the text."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


__all__ = [
    "DEFAULT_MAX_STALL",
    "Flag",
    "Integer",
    "MethodOptionError",
    "MethodOptions",
    "NoOptions",
    "Number",
    "changed_options",
    "option",
    "parse_value",
]
