"""Method options (``glso.search.options``): declared once per method, checked in one place, with one
uniform message; the module and the registry load neither numpy nor torch."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import FrozenInstanceError, dataclass, fields
from typing import ClassVar

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.errors import GlsoError, SearchError
from glso.limits import OptionError
from glso.search.methods import GAOptions, GlsoOptions, TurboOptions
from glso.search.options import (
    Flag,
    Integer,
    MethodOptionError,
    MethodOptions,
    NoOptions,
    Number,
    option,
    parse_value,
)
from glso.search.registry import BUILTIN_METHODS, MethodSpec, get_method, method_names


def test_options_and_registry_import_neither_numpy_nor_torch():
    code = (
        "import sys, glso.search.options, glso.search.registry; from glso.search import get_method;"
        "[get_method(m).defaults for m in ('glso', 'ghs', 'ga')];"
        "print(sorted(m for m in ('numpy', 'torch') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_built_in_method_has_one_options_class_whose_defaults_pass_its_checks():
    assert method_names()[:7] == ["glso", "latent-random", "glso-turbo", "random", "mcts", "ghs", "ga"]
    for spec in BUILTIN_METHODS:
        assert spec.options.method == spec.name and spec.options is not NoOptions
        assert spec.defaults == spec.options().to_dict() == spec.resolve_options({})
        for f in fields(spec.options):  # every field declared with option(): a type, a constraint, a doc
            assert f.metadata["doc"] and f.type in ("int", "float", "bool"), (spec.name, f.name)
            kind = {"int": Integer, "float": Number, "bool": Flag}[f.type]
            assert isinstance(f.metadata["check"], kind), (spec.name, f.name)
            assert type(f.default).__name__ == f.type, (spec.name, f.name)


def test_options_are_frozen_and_typed():
    o = GAOptions.from_dict({"ridge": 2})
    assert o.ridge == 2.0 and isinstance(o.ridge, float) and o.pop_size == 50
    with pytest.raises(FrozenInstanceError):
        o.pop_size = 3  # type: ignore[misc]
    assert o.changed() == {"ridge": 2.0} and GAOptions.from_dict(o.to_dict()) == o


@pytest.mark.parametrize(
    "cls, values, message",
    [
        (GAOptions, {"pop_size": 0}, "option 'ga.pop_size': must be an integer >= 1, got 0"),
        (GAOptions, {"pop_size": 2.0}, "option 'ga.pop_size': must be an integer >= 1, got 2.0"),
        (GAOptions, {"pop_size": True}, "option 'ga.pop_size': must be an integer >= 1, got true"),
        (GAOptions, {"ridge": "x"}, "option 'ga.ridge': must be a finite number > 0, got 'x'"),
        (GAOptions, {"ridge": float("inf")}, "option 'ga.ridge': must be a finite number > 0, got inf"),
        (
            GlsoOptions,
            {"domain_reduction": "no"},
            "option 'glso.domain_reduction': must be true or false, got 'no'",
        ),
        (GlsoOptions, {"xi": float("nan")}, "option 'glso.xi': must be a finite number, got nan"),
        (
            TurboOptions,
            {"raw_samples": 4},
            "option 'glso-turbo.n_starts': must be an integer from 1 to raw_samples, got 8",
        ),
        (
            GAOptions,
            {"pop": 1},
            "option 'ga.pop': no such option (ga's options: ensemble, max_depth, max_links, n_candidates, "
            "n_children, pop_size, ridge, tournament, ucb_beta)",
        ),
    ],
)
def test_bad_values_are_one_uniform_line(cls, values, message):
    with pytest.raises(MethodOptionError) as exc:
        cls.from_dict(values)
    assert str(exc.value) == message
    assert isinstance(exc.value, SearchError) and isinstance(exc.value, OptionError)
    assert isinstance(exc.value, GlsoError)


def test_a_registered_name_names_the_method_in_messages():
    spec = MethodSpec("ga-copy", "glso.search.ga:make_searcher", GAOptions)
    with pytest.raises(
        MethodOptionError, match=r"^option 'ga-copy.pop_size': must be an integer >= 1, got 0$"
    ):
        spec.parse({"pop_size": 0})
    with pytest.raises(
        MethodOptionError, match=r"^option 'mine.x': no such option \(mine's options: none\)$"
    ):
        MethodSpec("mine", "m:f").parse({"x": 1})


def test_a_spec_refuses_what_is_not_an_options_class_or_a_policy():
    with pytest.raises(SearchError, match="options must be a MethodOptions dataclass"):
        MethodSpec("m", "m:f", dict)  # type: ignore[arg-type]
    with pytest.raises(SearchError, match="invalid_policy 'score'"):
        MethodSpec("m", "m:f", invalid_policy="score")


def test_a_field_without_option_is_refused():
    @dataclass(frozen=True)
    class Loose(MethodOptions):
        method: ClassVar[str] = "loose"
        depth: int = 3

    with pytest.raises(TypeError, match=r"Loose\.depth is not declared with option"):
        Loose()


def test_compatible_values_complete_runs_stored_before_an_option():
    assert GlsoOptions.compatible() == {"gp_warm": 0, "novel_tries": 0}
    old = {k: v for k, v in GlsoOptions.defaults().items() if k not in ("gp_warm", "novel_tries")}
    assert GlsoOptions.stored(old) == GlsoOptions.defaults()
    assert GlsoOptions.stored({**old, "gp_warm": 5})["gp_warm"] == 5
    assert get_method("glso").stored_options(old) == GlsoOptions.defaults()


def test_set_values_are_json_or_text():
    assert [parse_value(t) for t in ("3", "0.5", "true", '"x"', "abc", "1e-3")] == [
        3,
        0.5,
        True,
        "x",
        "abc",
        1e-3,
    ]


@dataclass(frozen=True)
class Demo(MethodOptions):
    method: ClassVar[str] = "demo"
    count: int = option(4, Integer(min=1, max=10), "a count")
    share: float = option(0.5, Number(min=0, max=1, max_open=True), "a share")
    upper: int = option(6, Integer(min="count"), "at least count")


@settings(max_examples=200, deadline=None)
@given(
    count=st.one_of(st.integers(-5, 15), st.floats(allow_nan=True), st.booleans()),
    share=st.one_of(st.integers(-2, 2), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=2)),
    upper=st.integers(-5, 15),
)
def test_a_value_is_accepted_exactly_when_its_declaration_allows_it(count, share, upper):
    import math

    count_typed = isinstance(count, int) and not isinstance(count, bool)
    share_typed = isinstance(share, int | float) and not isinstance(share, bool) and math.isfinite(share)
    in_range = {
        "count": count_typed and 1 <= count <= 10,
        "share": share_typed and 0 <= share < 1,
        "upper": count_typed and upper >= count,
    }
    # types are checked first (so that a bound naming another option compares numbers), then ranges
    typed = {"count": count_typed, "share": share_typed, "upper": True}
    first_bad = next((n for n in typed if not typed[n]), None) or next(
        (n for n in in_range if not in_range[n]), None
    )
    ok = first_bad is None
    try:
        o = Demo.from_dict({"count": count, "share": share, "upper": upper})
    except MethodOptionError as exc:
        assert not ok
        assert str(exc).startswith("option 'demo.") and "\n" not in str(exc)
        assert exc.name == first_bad
    else:
        assert ok
        assert isinstance(o.share, float) and o.to_dict() == {
            "count": count,
            "share": float(share),
            "upper": upper,
        }
        assert set(o.changed()) <= {"count", "share", "upper"}
        assert Demo.from_dict(o.changed()) == o  # the changed options rebuild the instance (a run key's)
