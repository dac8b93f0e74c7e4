"""Shared fixtures: grammars, as ``.dot`` files the project writes itself or as RoboGrammar's originals.

RoboGrammar's ``grammar_apr30.dot`` and ``grammar_apr24.dot`` may lie beside the project
(``../shared/grammars``); a clone without them still runs nearly every test:

* ``apr30`` is the original when it is there, else the shipped default grammar (the same 20 rules in
  the same order, the same ``content_hash``) written as ``grammar_apr30.dot`` by
  ``glso.grammar.dot.write_dot`` and read back;
* ``node_replacement`` is the project's own small grammar ``tests/grammar/data/segments.toml``, whose
  rules replace nodes in the middle of a chain as apr24's do, written as ``.dot`` and read back;
* ``apr24`` and the tests marked ``robogrammar_originals`` read RoboGrammar's files themselves (their
  exact rules, line numbers, native conversions): they skip without them, and fail instead when
  ``GLSO_REQUIRE_SHARED=1`` (CI) says the files must be there.

``GLSO_SHARED_GRAMMARS=DIR`` looks for the originals in DIR instead (an empty folder: a clone
without them).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

GRAMMARS = Path(
    os.environ.get("GLSO_SHARED_GRAMMARS") or Path(__file__).resolve().parents[2] / "shared" / "grammars"
)
SEGMENTS = Path(__file__).resolve().parent / "grammar" / "data" / "segments.toml"
ORIGINALS_MARK = "robogrammar_originals"
APR30 = GRAMMARS / "grammar_apr30.dot"
APR24 = GRAMMARS / "grammar_apr24.dot"

# RoboGrammar's README showcase designs (grammar_apr30 rule sequences).
_README = {
    "ridged": "0, 7, 1, 13, 1, 2, 16, 12, 13, 6, 4, 19, 4, 17, 5, 3, 2, 16, 4, 5, 18, 9, 8, 9, 9, 8",
    "flat": "0, 12, 7, 1, 12, 3, 10, 1, 3, 1, 12, 12, 1, 3, 10, 2, 16, 8, 1, 3, 12, 4, 1, 3, 2, 12, 18, 9, "
    "18, 8, 5, 5, 1, 12, 6, 3",
    "gap": "0, 1, 1, 7, 1, 6, 10, 3, 2, 4, 10, 10, 3, 16, 4, 16, 18, 2, 5, 16, 8, 4, 8, 8, 18, 4, 5, 15, 9, "
    "8, 8",
    "frozen": "0, 1, 1, 1, 6, 7, 10, 11, 13, 2, 4, 3, 4, 16, 8, 14, 4, 8, 3, 15, 15, 5, 3, 9, 8",
}
README_SEQUENCES = {task: [int(x) for x in seq.split(",")] for task, seq in _README.items()}

# Headless rendering backend for the render tests.
os.environ.setdefault("MUJOCO_GL", "egl")
# CI sets GLSO_REQUIRE_SHARED=1 so the grammar tests fail, rather than skip, without ../shared.
REQUIRE_SHARED = os.environ.get("GLSO_REQUIRE_SHARED") == "1"


def _missing_shared(path: Path) -> None:
    message = f"shared grammars not available ({path.name} missing beside the project)"
    if REQUIRE_SHARED:
        pytest.fail(message)
    pytest.skip(message)


def pytest_configure(config) -> None:
    config.addinivalue_line(
        "markers", f"{ORIGINALS_MARK}: reads RoboGrammar's own grammar files from ../shared/grammars"
    )


def pytest_runtest_setup(item) -> None:
    if item.get_closest_marker(ORIGINALS_MARK) is not None:
        for path in (APR30, APR24):
            if not path.exists():
                _missing_shared(path)


def written_dot(grammar, path: Path):
    """``grammar`` written as a ``.dot`` file at ``path`` by the project's writer, and read back."""
    from glso.grammar.dot import read_dot, write_dot

    path.write_text(write_dot(grammar), encoding="utf-8")
    back = read_dot(path)
    assert back.content_hash == grammar.content_hash
    return back


@pytest.fixture(scope="session")
def apr30(tmp_path_factory):
    """RoboGrammar's grammar_apr30: the original if present, else the shipped grammar as its .dot."""
    from glso.grammar.dot import read_dot
    from glso.grammar.loader import load_grammar

    if APR30.exists():
        return read_dot(APR30)
    return written_dot(load_grammar(None), tmp_path_factory.mktemp("grammars") / APR30.name)


@pytest.fixture(scope="session")
def node_replacement(tmp_path_factory):
    """The project's node-replacement test grammar (tests/grammar/data/segments.toml) as .dot."""
    from glso.grammar.native import read_native

    return written_dot(read_native(SEGMENTS), tmp_path_factory.mktemp("grammars") / "segments.dot")


@pytest.fixture(scope="session")
def apr24():
    if not APR24.exists():
        _missing_shared(APR24)
    from glso.grammar.dot import read_dot

    return read_dot(APR24)


@pytest.fixture(scope="session")
def grammar():
    """The default grammar (RoboGrammar's rule set as shipped with glso), loaded once."""
    from glso.grammar.loader import load_grammar

    return load_grammar(None)


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny models: one torch thread is faster (and immune to a busy second core); restored afterwards."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def local_ray():
    """A real local Ray instance (2 CPUs, bound to 127.0.0.1, no dashboard) for one test module, shut
    down after it; the module skips without Ray (the ``ray`` extra)."""
    ray = pytest.importorskip("ray")
    from glso.exec.ray_backend import start_local_ray

    start_local_ray(2)
    assert ray.get_runtime_context().gcs_address.startswith("127.0.0.1:")
    yield
    ray.shutdown()
