"""docs/api.md: the top-level names resolve, and every Python block of the page runs as written."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import glso

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def test_top_level_names_resolve_lazily():
    code = (
        "import sys, glso; assert 'glso.control.evaluate' not in sys.modules; print(glso.evaluate.__module__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "glso.control.evaluate"  # importing glso loads no simulator
    for name in glso.__all__:
        assert getattr(glso, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        glso.nope  # noqa: B018


def test_every_example_of_the_api_page_runs(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    assert len(blocks) >= 5
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for i, block in enumerate(blocks):
        exec(compile(block, f"{DOC.name} block {i + 1}", "exec"), namespace)
    assert namespace["FIDELITY"] == "smoke"  # the page stays quick to test
    assert (tmp_path / "flat.xml").stat().st_size > 0 and (tmp_path / "report" / "report.md").is_file()


def test_every_method_option_is_documented_with_its_default():
    from glso.search import get_method

    docs = DOC.parent
    rows = {}
    for line in (docs / "baselines.md").read_text().splitlines():
        m = re.match(r"\| `(\w+)` \| (`\w+` \(.*)\|$", line)
        if m:
            rows[m.group(1)] = m.group(2)
    for method in ("mcts", "ghs", "ga", "random"):
        for key, value in get_method(method).defaults.items():
            shown = str(value).lower() if isinstance(value, bool) else str(value)
            assert f"`{key}` ({shown})" in rows[method], (method, key)
    search = (docs / "search.md").read_text()
    for key, value in get_method("glso").defaults.items():
        shown = str(value).lower() if isinstance(value, bool) else str(value)
        assert f"`{key}` {shown}" in search, key
