"""Shared fixtures: the RoboGrammar grammar files beside the project (../shared/grammars)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

GRAMMARS = Path(__file__).resolve().parents[2] / "shared" / "grammars"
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


@pytest.fixture(scope="session")
def apr30():
    if not APR30.exists():
        _missing_shared(APR30)
    from glso.grammar.dot import read_dot

    return read_dot(APR30)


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
