"""index.html: the report as a page that opens from disk, checked in a real browser."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from glso.records.store import Store
from glso.report.html import markdown_tables_html, unescape_md, view_command
from glso.report.report import build_report, md
from glso.search.runner import RunConfig, Runner
from tests.browser import browser
from tests.report.test_report import fake_evaluator


def test_markdown_tables_become_html_tables_with_series_names_intact():
    name = "glso[default_vae.pt](init=20)|x"
    lines = [
        "| series | seeds | 50 evals |",
        "|---|---|---|",
        f"| {md(name)} | 3 | 4.1 [4.0, 4.2] |",
        "",
        f"Note on {md('a*b')}: `code`.",
    ]
    page = markdown_tables_html(lines)
    assert "<th>series</th><th>seeds</th><th>50 evals</th>" in page and "---" not in page
    assert "<td>glso[default_vae.pt](init=20)|x</td><td>3</td><td>4.1 [4.0, 4.2]</td>" in page
    assert "<p>Note on a*b: <code>code</code>.</p>" in page
    assert unescape_md(md(name)) == name
    assert "&lt;b&gt;" in markdown_tables_html([f"| {md('<b>')} |"])  # escaped for HTML too


def test_view_command_replays_stored_inputs_under_the_runs_physics(tmp_path):
    files = {"json": tmp_path / "best" / "b.json", "inputs": tmp_path / "best" / "i.npy"}
    new = SimpleNamespace(task="flat", fidelity="fast", glso_version="0.2.0")
    assert view_command(files, new, tmp_path) == "glso view best/b.json --task flat --inputs best/i.npy"
    old = SimpleNamespace(task="my task.toml", fidelity="fast", glso_version="0.1.4")
    command = view_command({"json": files["json"]}, old, tmp_path)
    assert command == "GLSO_SIM_VERSION=1 glso view best/b.json --task 'my task.toml' --fidelity fast"
    assert view_command({}, new, tmp_path) is None


def _links(page: str) -> list[str]:
    """Every src, href and poster of ``page`` but the favicon stub and anchors (which must exist)."""
    links = re.findall(r'(?:src|href|poster)="([^"]*)"', page)
    for anchor in (link for link in links if link.startswith("#")):
        assert f'id="{anchor[1:]}"' in page, anchor
    return [link for link in links if link != "data:," and not link.startswith("#")]


def test_index_without_rendering_says_so_and_links_only_what_exists(tmp_path):
    with Store(tmp_path / "g.sqlite") as store:
        Runner(store, RunConfig("random", "flat", 6, seed=0, fidelity="smoke", threads=1),
               evaluator=fake_evaluator).run()  # fmt: skip
        result = build_report(store, tmp_path / "r", video=False, image=False)
    page = result.index.read_text()
    assert result.index == tmp_path / "r" / "index.html"
    assert "No video or still" in page and "<video" not in page and "<script" not in page
    for link in _links(page):
        assert (tmp_path / "r" / link).is_file(), link


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A report over real smoke-fidelity episodes, with videos and stills where rendering works."""
    tmp = tmp_path_factory.mktemp("html")
    with Store(tmp / "g.sqlite") as store:
        for seed in (0, 1):
            Runner(store, RunConfig("random", "flat", 3, seed=seed, fidelity="smoke", threads=1)).run()
        result = build_report(store, tmp / "report", video=True)
    return result


def test_index_is_self_contained_and_names_the_view_command(report):
    out = report.out_dir
    page = report.index.read_text()
    assert "http://" not in page and "https://" not in page and "<script" not in page
    for link in _links(page):
        assert not Path(link).is_absolute() and (out / link).is_file(), link
    best = out / "best" / "flat-smoke"
    assert (best / "best-inputs.npy").is_file()
    command = "glso view best/flat-smoke/best.json --task flat --inputs best/flat-smoke/best-inputs.npy"
    assert command in page and "report.md" in page and "<table>" in page


def test_the_view_command_replays_the_recorded_gait(report, monkeypatch):
    from glso.view.show import ViewConfig, show

    monkeypatch.chdir(report.out_dir)
    best = Path("best/flat-smoke")
    seen = {}
    config = ViewConfig(best / "best.json", "flat", inputs=best / "best-inputs.npy", stop_after=0.01)
    show(config, on_gait=lambda gait: seen.setdefault("reward", gait.reward))
    assert seen["reward"] == pytest.approx(report.best_files["flat-smoke"]["record"].reward, abs=1e-9)


def test_index_opens_from_disk_in_chromium_with_every_image_and_video(report):
    with browser(1000, 800) as page:
        page.goto(report.index.resolve().as_uri())
        page.wait_for_load_state("load")
        media = page.evaluate(
            """async () => {
              const images = [...document.images].map(i => [i.getAttribute('src'), i.naturalWidth]);
              const videos = await Promise.all([...document.querySelectorAll('video')].map(v =>
                new Promise(done => {
                  const src = v.getAttribute('src');
                  if (v.readyState >= 1) return done([src, v.videoWidth]);
                  v.addEventListener('loadedmetadata', () => done([src, v.videoWidth]));
                  v.addEventListener('error', () => done([src, -1]));
                  v.load();
                })));
              return {images, videos};
            }"""
        )
        assert page.glso_errors == []
    assert media["images"] and all(width > 0 for _, width in media["images"]), media
    assert all(width > 0 for _, width in media["videos"]), media
    files = report.best_files["flat-smoke"]
    if "video" in files:  # rendering worked here: the page shows the gait video and the still
        assert [src for src, _ in media["videos"]] == ["best/flat-smoke/best.mp4"]
        assert "best/flat-smoke/best.png" in [src for src, _ in media["images"]]
