"""Shared fixtures of the model tests: tiny models run on one torch thread (faster, and immune to a
busy second core)."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True, scope="module")
def _one_thread_per_module(one_torch_thread):
    """Every model test module runs with ``one_torch_thread`` (tests/conftest.py)."""
    yield
