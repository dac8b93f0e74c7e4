"""The report as one page that opens from disk: ``index.html`` beside ``report.md``.

``write_index`` writes, from the same data ``report.md`` is made of, a self-contained HTML page (no
script, no stylesheet or font from elsewhere, every path relative to the report folder, so the folder
can be moved or zipped): per task and fidelity the curve figures, the best-reward table and the
head-to-head table (the report's own Markdown tables, turned into HTML tables cell by cell), the best
design's gait video (``best.mp4``), its still and its files, the command that opens it in 3D in the
browser (``glso view``, replaying its stored inputs), and the best design of each series; then every
run, and the warnings. The statistics, re-scoring and incumbents tables stay in ``report.md`` and
their CSV files (the page links the statistics'). Without headless rendering there are no videos or
stills, and the page says so where they would be.
"""

from __future__ import annotations

import html
import re
import shlex
import time
from pathlib import Path
from typing import Any

from glso.sim.version import SIM_VERSION, sim_version_of

#: Style of the page (inline: the page loads nothing from elsewhere).
STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1, h2, h3 { line-height: 1.2; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
img.figure { max-width: 100%; }
.media { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start; }
.media video, .media img { max-width: 460px; width: 100%; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; }
.note { color: #666; font-size: 0.9em; }
"""

#: Figures beside a group's main curve, with what they show (as in report.md).
EXTRA_FIGURES = (
    ("-ablations", "ablations"),
    ("-variants", "changed options"),
    ("-proposals", "every proposal counted"),
    ("-rescore", "recorded and re-scored"),
)

_PIPE = re.compile(r"(?<!\\)\|")
_ESCAPE = re.compile(r"\\(.)")


def unescape_md(text: str) -> str:
    """Undo ``glso.report.report.md``: the backslash escapes it puts before Markdown characters."""
    return _ESCAPE.sub(r"\1", text)


def _inline(text: str) -> str:
    """HTML of one line of the report's Markdown: escapes undone, then escaped for HTML; the report's
    ``code`` spans kept as ``<code>``."""
    parts = re.split(r"(?<!\\)`", text)
    out = []
    for i, part in enumerate(parts):
        shown = html.escape(unescape_md(part))
        out.append(f"<code>{shown}</code>" if i % 2 else shown)
    return "".join(out)


def markdown_tables_html(lines: list[str]) -> str:
    """HTML of the lines that ``report.py`` writes for a table block (``curve_table_markdown``,
    ``head_to_head_markdown``): pipe tables (header, ``|---|`` rule, rows) and paragraphs of prose."""
    out: list[str] = []
    table: list[list[str]] = []

    def flush() -> None:
        if not table:
            return
        head, *body = table
        out.append("<table><thead><tr>" + "".join(f"<th>{c}</th>" for c in head) + "</tr></thead>")
        out.append(
            "<tbody>"
            + "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in body)
            + "</tbody></table>"
        )
        table.clear()

    for line in lines:
        text = line.strip()
        if text.startswith("|"):
            cells = [c.strip() for c in _PIPE.split(text.strip("|"))]
            if all(set(c) <= {"-", ":"} and c for c in cells):
                continue  # the header rule
            table.append([_inline(c) for c in cells])
            continue
        flush()
        if text:
            out.append(f"<p>{_inline(text)}</p>")
    flush()
    return "\n".join(out)


def _rel(path: Any, base: Path) -> str:
    """``path`` relative to ``base`` with forward slashes (what a page's ``src`` wants)."""
    try:
        return Path(path).resolve().relative_to(base.resolve()).as_posix()
    except ValueError:
        return Path(path).as_posix()


def _src(path: Any, base: Path) -> str:
    return html.escape(_rel(path, base), quote=True)


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def view_command(files: dict[str, Any], run: Any, base: Path) -> str | None:
    """The shell command, run in the report folder, that opens a best design in ``glso view``:
    its stored inputs replayed on its task, under the simulator version it was scored with."""
    if "json" not in files:
        return None

    words = ["glso", "view", _rel(files["json"], base), "--task", str(run.task)]
    if "inputs" in files:
        words += ["--inputs", _rel(files["inputs"], base)]
    else:
        words += ["--fidelity", str(run.fidelity)]
    command = " ".join(shlex.quote(w) for w in words)
    try:
        version = sim_version_of(run.glso_version)
    except Exception:  # an unreadable version string: the default physics
        version = SIM_VERSION
    return command if version == SIM_VERSION else f"GLSO_SIM_VERSION={version} {command}"


def _best_html(group: Any, files: dict[str, Any], out: Path) -> list[str]:
    rec, run = files["record"], files["run"]
    validity = "valid" if rec.valid else f"invalid: {rec.reason}"
    parts = [
        f"<h3>Best design</h3><p>Reward {_fmt(rec.reward)} ({html.escape(validity)}), run {run.id} "
        f"({html.escape(str(run.series))}, seed {run.seed}), evaluation {rec.eval_index}, canonical hash "
        f"<code>{html.escape(str(rec.design_hash))}</code>.</p>"
    ]
    media = []
    if "video" in files:
        poster = f' poster="{_src(files["image"], out)}"' if "image" in files else ""
        media.append(
            f'<video controls loop muted playsinline preload="metadata"{poster} '
            f'src="{_src(files["video"], out)}">gait video: {_src(files["video"], out)}</video>'
        )
    if "image" in files:
        media.append(
            f'<img src="{_src(files["image"], out)}" alt="best design on {html.escape(group.task)}">'
        )
    if media:
        parts.append('<div class="media">' + "".join(media) + "</div>")
    else:
        parts.append('<p class="note">No video or still: rendering was off or unavailable.</p>')
    links = [
        f'<a href="{_src(files[key], out)}">{what}</a>'
        for key, what in (
            ("json", "design JSON"),
            ("mjcf", "MJCF"),
            ("inputs", "stored inputs (.npy)"),
            ("video", "gait video"),
        )
        if key in files
    ]
    if links:
        parts.append("<p>Files: " + ", ".join(links) + ".</p>")
    command = view_command(files, run, out)
    if command is not None:
        how = "replays its stored gait" if "inputs" in files else "computes a gait with MPPI"
        parts.append(
            f"<p>In 3D in the browser (from this folder; {how}, then prints the address to open):</p>"
            f"<pre>{html.escape(command)}</pre>"
        )
    return parts


def _series_html(series_best: dict[str, dict[str, Any]], out: Path) -> list[str]:
    rows = []
    for name, files in series_best.items():
        rec, run = files.get("record"), files["run"]
        if rec is None:
            continue
        still = f'<img src="{_src(files["image"], out)}" width="160" alt="">' if "image" in files else ""
        links = " ".join(
            f'<a href="{_src(files[key], out)}">{what}</a>'
            for key, what in (("json", "JSON"), ("mjcf", "MJCF"))
            if key in files
        )
        validity = "" if rec.valid else f" ({html.escape(str(rec.reason))})"
        rows.append(
            f"<tr><td>{html.escape(name)}</td><td>{_fmt(rec.reward)}{validity}</td>"
            f"<td>{run.id} ({run.seed}), {rec.eval_index}</td><td>{still} {links}</td></tr>"
        )
    if not rows:
        return []
    return [
        "<h3>Best design of each series</h3>",
        "<table><thead><tr><th>series</th><th>reward</th><th>run (seed), evaluation</th>"
        "<th>design</th></tr></thead><tbody>",
        *rows,
        "</tbody></table>",
    ]


def write_index(
    store: Any,
    out: Path,
    groups: list[Any],
    tables: dict[str, list[str]],
    figures: dict[str, Path],
    best_files: dict[str, dict[str, Any]],
    warnings: list[str],
    series_best: dict[str, dict[str, dict[str, Any]]],
) -> Path:
    """Write ``out/index.html`` (module docstring) from ``build_report``'s data (``tables``: each
    group's best-reward and head-to-head tables, the Markdown lines ``report.md`` has); returns its
    path."""

    stamp = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    body = [
        "<h1>glso search report</h1>",
        f"<p>Database: <code>{html.escape(str(store.path))}</code>; generated {stamp}. The same report "
        'as <a href="report.md">report.md</a>, which also holds the statistics (<a href="statistics.csv">'
        'statistics.csv</a>, <a href="paired.csv">paired.csv</a>); the data behind the curves: '
        '<a href="evaluations.csv">evaluations.csv</a>, <a href="summary.csv">summary.csv</a>.</p>',
        '<p class="note">Curves: best reward so far against evaluations (repeats and resampled invalid '
        "designs excluded), the mean over seeds as a line and the min-max as a band; the dashed line at "
        "4.0 is a design that stands still. Table cells: mean [min, max] of the best reward after that "
        "many evaluations over the seeds that reached it.</p>",
    ]
    if groups:
        body.append(
            "<p>"
            + " · ".join(
                f'<a href="#{html.escape(g.name)}">{html.escape(g.task)} ({html.escape(g.fidelity)})</a>'
                for g in groups
            )
            + "</p>"
        )
    else:
        body.append("<p>No run has any evaluation yet.</p>")
    for group in groups:
        body.append(f'<section id="{html.escape(group.name)}">')
        body.append(f"<h2>{html.escape(group.task)} ({html.escape(group.fidelity)} fidelity)</h2>")
        if group.name in figures:
            body.append(
                f'<img class="figure" src="{_src(figures[group.name], out)}" '
                f'alt="best so far on {html.escape(group.task)}">'
            )
        for suffix, what in EXTRA_FIGURES:
            if group.name + suffix in figures:
                body.append(
                    f'<img class="figure" src="{_src(figures[group.name + suffix], out)}" '
                    f'alt="{what} on {html.escape(group.task)}">'
                )
        body.append(markdown_tables_html(tables.get(group.name, [])))
        files = best_files.get(group.name)
        if files and files.get("record") is not None:
            body += _best_html(group, files, out)
        body += _series_html(series_best.get(group.name, {}), out)
        body.append("</section>")
    body += [
        "<h2>Runs</h2>",
        "<table><thead><tr><th>id</th><th>series</th><th>task</th><th>fidelity</th><th>seed</th>"
        "<th>evaluations</th><th>records</th><th>best</th><th>status</th></tr></thead><tbody>",
    ]
    for run in store.list_runs():
        cells = (
            run.id,
            run.series,
            run.task,
            run.fidelity,
            run.seed,
            f"{run.n_counted}/{run.budget}",
            run.n_records,
            _fmt(run.best_reward),
            run.status,
        )
        body.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
    body.append("</tbody></table>")
    if warnings:
        body += ["<h2>Warnings</h2>", "<ul>", *(f"<li>{html.escape(w)}</li>" for w in warnings), "</ul>"]
    page = "\n".join(
        [
            "<!doctype html>",
            '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            # no favicon request: a page opened from disk would log a failed fetch
            '<link rel="icon" href="data:,">',
            f"<title>glso search report</title><style>{STYLE}</style></head><body>",
            *body,
            "</body></html>",
            "",
        ]
    )
    path = out / "index.html"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path


__all__ = ["markdown_tables_html", "unescape_md", "view_command", "write_index"]
