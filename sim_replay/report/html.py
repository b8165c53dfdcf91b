"""The report page: one self-contained ``index.html`` (inline CSS; no scripts, no external resources, only
relative links). In order: the verdict panel (each goal of :mod:`.verdict` with the value, unit, goal and a
pass / fail / not-measured mark), the annotated video (HTML5 ``<video>`` with a plain link, since mp4v-coded
files do not play in every browser), the plots, and the full metric table folded in a ``<details>``, grouped by
section with units."""
from __future__ import annotations

import html as _html
import os
from pathlib import Path
from typing import Any, Optional

from common.errors import UserError
from sim_replay.report.verdict import GoalCheck, Mark

INDEX_HTML = "index.html"
POSTER_JPG = "video_poster.jpg"

#: Unit shown for a metric, by the ending of its (flattened) name; the first match wins.
_UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_of_desired", "fraction of follow distance"), ("_m_s3", "m/s³"), ("_rad_s3", "rad/s³"),
    ("_per_min", "1/min"), ("_crossings", "count"), ("_ms", "ms"), ("_px", "px"),
    ("_fraction", "fraction of image diagonal"), ("_s", "s"), ("_m", "m"), ("ratio", "0..1"),
    ("auc", "0..1"), ("precision_20px", "0..1"), ("mean_iou", "0..1"),
)

#: Unit of the plain counts of a section (``lost_episodes.count`` counts episodes).
_COUNT_UNITS: dict[str, str] = {"lost_episodes": "episodes", "coasting_episodes": "episodes",
                                "lost_outside_occlusion": "episodes", "reacquisitions": "transitions"}

#: Sections of the full metric table: top-level key of ``metrics.json`` -> heading, in page order.
_SECTIONS: tuple[tuple[str, str], ...] = (
    ("overview", "Overview"),
    ("target_in_frame_ratio", "Target in frame (all frames after tracking started)"),
    ("target_in_frame_of_visible", "Target in frame (unoccluded frames)"),
    ("centring_error", "Centring error (true box centre to image centre)"),
    ("distance_error", "Distance error (while following)"),
    ("lost_episodes", "Lost episodes"),
    ("lost_outside_occlusion", "Lost episodes outside occlusions"),
    ("coasting_episodes", "Coasting episodes"),
    ("reacquisitions", "Re-acquisitions"),
    ("tracking", "Tracking against ground truth (raw tracker box)"),
    ("tracking_filtered", "Tracking against ground truth (filtered box)"),
    ("smoothness", "Smoothness and saturation"),
    ("latency", "Latency per stage"),
)

_CSS = """
body { font-family: sans-serif; margin: 1.5em auto; padding: 0 1em; color: #222; max-width: 1100px; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
p.info { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin-bottom: 1.2em; }
td, th { border: 1px solid #ccc; padding: 4px 8px; text-align: left; font-size: 0.9em; vertical-align: top; }
th { background: #f0f0f0; }
td.num { text-align: right; font-family: monospace; white-space: nowrap; }
img, video { max-width: 100%; border: 1px solid #ddd; }
figure { margin: 0 0 1em 0; }
.na { color: #888; }
table.verdict { width: 100%; }
table.verdict td, table.verdict th { font-size: 1em; padding: 6px 10px; }
table.verdict th { white-space: nowrap; }
table.verdict td.value { font-family: monospace; font-size: 1.05em; white-space: nowrap; }
table.verdict td.detail { color: #555; font-size: 0.85em; }
.mark { display: inline-block; min-width: 7.5em; text-align: center; border-radius: 3px; padding: 2px 6px;
        font-weight: bold; white-space: nowrap; }
.mark.pass { background: #d8f0d8; color: #135b13; border: 1px solid #7fbf7f; }
.mark.fail { background: #f8d8d8; color: #8a1414; border: 1px solid #d98080; }
.mark.not-measured { background: #eee; color: #555; border: 1px solid #bbb; }
p.summary { font-size: 1.1em; }
details { margin: 1em 0; }
summary { cursor: pointer; font-size: 1.2em; font-weight: bold; }
h3 { margin: 1em 0 0.3em 0; font-size: 1em; }
details table { width: 44em; }
details td:first-child { width: 50%; }
"""


def _unit(name: str) -> str:
    """Unit of a flattened metric name: from its last part, else from the enclosing parts
    (``overview.time_in_state_s.lost`` is in seconds)."""
    if name.startswith("smoothness.saturation"):
        return "fraction of follow frames"
    parts = name.split(".")
    if parts[-1].endswith("frames") or parts[-1].startswith("frames"):
        return "frames"
    if parts[0] in _COUNT_UNITS and not parts[-1].endswith(("_s", "_end")):
        return _COUNT_UNITS[parts[0]]
    for part in reversed(parts):
        for suffix, unit in _UNIT_SUFFIXES:
            if part.endswith(suffix):
                return unit
    return ""


def _flatten(obj: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(obj, dict):
        rows: list[tuple[str, Any]] = []
        for key, value in obj.items():
            rows += _flatten(value, f"{prefix}.{key}" if prefix else str(key))
        return rows
    return [(prefix, obj)]


def _format(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        shown = ", ".join(_format(v) for v in value[:12])
        return f"[{shown}{', ...' if len(value) > 12 else ''}]"
    return str(value)


def _rows_table(rows: list[tuple[str, str, str, bool]]) -> str:
    """A name / value / unit table; each row ``(name, value, unit, unavailable)``."""
    body = []
    for name, value, unit, missing in rows:
        cls = "num na" if missing else "num"
        body.append(f"<tr><td>{_html.escape(name)}</td><td class=\"{cls}\">{_html.escape(value)}</td>"
                    f"<td>{_html.escape(unit)}</td></tr>")
    return "<table>\n<tr><th>metric</th><th>value</th><th>unit</th></tr>\n" + "\n".join(body) + "\n</table>"


def _metrics_sections(metrics: dict[str, Any]) -> tuple[str, int]:
    """The full metric table, one sub-table per section of :data:`_SECTIONS` (metrics of keys not listed
    there follow under their own name); returns the HTML and the number of metrics shown."""
    shown = {"unavailable", "record", "tracker", "scenario", "image_size_px"}
    sections = list(_SECTIONS) + [(k, k) for k in metrics if k not in shown and k not in dict(_SECTIONS)]
    parts, count = [], 0
    for key, heading in sections:
        if key not in metrics:
            continue
        value = metrics[key]
        if key == "smoothness" and isinstance(value, dict):
            value = {k: v for k, v in value.items() if k != "saturation_unavailable"}
        flat = _flatten({key: value})
        rows = []
        for name, v in flat:
            short = name[len(key) + 1:] if name != key else key
            rows.append((short, _format(v), _unit(name), v is None))
        count += len(rows)
        parts.append(f"<h3>{_html.escape(heading)} <code>{_html.escape(key)}</code></h3>\n{_rows_table(rows)}")
    return "\n".join(parts), count


def _unavailable(metrics: dict[str, Any]) -> str:
    items = metrics.get("unavailable") or {}
    if not items:
        return "<p>All metrics are available for this record.</p>"
    lis = "\n".join(f"<li><b>{_html.escape(k)}</b>: {_html.escape(v)}</li>" for k, v in items.items())
    return f"<p>Not available for this record:</p>\n<ul>\n{lis}\n</ul>"


def _relative(target: Path, out_dir: Path) -> str:
    """``target`` as a link relative to ``out_dir`` (forward slashes)."""
    try:
        rel = os.path.relpath(Path(target).resolve(), Path(out_dir).resolve())
    except ValueError:  # another drive (Windows): no relative path exists, link the local file
        return Path(target).resolve().as_uri()
    return Path(rel).as_posix()


def _verdict_panel(verdict: list[GoalCheck]) -> str:
    """The verdict table: goal, measured value, the goal it should meet, mark, and what was counted."""
    counts = {mark: sum(1 for c in verdict if c.mark is mark) for mark in Mark}
    summary = (f"{counts[Mark.PASS]} of {len(verdict)} goals met, {counts[Mark.FAIL]} failed, "
               f"{counts[Mark.NOT_MEASURED]} not measured.")
    rows = []
    for check in verdict:
        css = check.mark.value.replace(" ", "-")
        rows.append(
            f"<tr><th>{_html.escape(check.goal.label)}</th>"
            f"<td class=\"value\">{_html.escape(check.measurement.shown)}</td>"
            f"<td>{_html.escape(check.goal.shown)}</td>"
            f"<td><span class=\"mark {css}\">{_html.escape(check.mark.value)}</span></td>"
            f"<td class=\"detail\">{_html.escape(check.measurement.detail)}</td></tr>")
    return (f"<p class=\"summary\"><b>{_html.escape(summary)}</b></p>\n<table class=\"verdict\">\n"
            "<tr><th>goal</th><th>this flight</th><th>should be</th><th>result</th><th>measured over</th></tr>\n"
            + "\n".join(rows) + "\n</table>")


def _video_section(video: Optional[Path], poster: Optional[Path], out_dir: Path) -> str:
    if video is None:
        return "<p>No annotated video was given.</p>"
    link = _html.escape(_relative(video, out_dir), quote=True)
    name = _html.escape(Path(video).name)
    kind = ' type="video/mp4"' if Path(video).suffix.lower() in (".mp4", ".m4v") else ""
    still = "" if poster is None else f' poster="{_html.escape(_relative(poster, out_dir), quote=True)}"'
    return (f"<video controls preload=\"metadata\" width=\"960\"{still}>\n<source src=\"{link}\"{kind}>\n"
            f"<a href=\"{link}\">{name}</a>\n</video>\n"
            f"<p>Annotated video: <a href=\"{link}\">{name}</a> (if it does not play here, open the file in a video "
            "player: mp4v-coded files do not play in every browser).</p>")


def _duration(metrics: dict[str, Any]) -> str:
    overview = metrics.get("overview") or {}
    duration = overview.get("duration_s")
    return "n/a" if duration is None else f"{duration:.1f} s"


def render_html(metrics: dict[str, Any], verdict: list[GoalCheck], plots: list[Path], out_dir: Path,
                video: Optional[Path] = None, poster: Optional[Path] = None) -> str:
    """The page as a string: ``metrics`` as in ``metrics.json``, ``verdict`` from
    :func:`sim_replay.report.verdict.flight_verdict`, ``poster`` a still of the video; plot, video and poster
    links are relative to ``out_dir`` (where the page lives)."""
    title = f"Flight report: {Path(str(metrics.get('record', ''))).name}"
    overview = metrics.get("overview") or {}
    size = metrics.get("image_size_px")
    info = (f"scenario {_format(metrics.get('scenario'))} · tracker {_format(metrics.get('tracker'))} · "
            f"{_format(overview.get('frames'))} frames, {_duration(metrics)} · "
            f"image {size[0]} × {size[1]} px · ended: {_format(overview.get('ended'))}" if size else "")
    figures = "\n".join(
        f"<figure><img src=\"{_html.escape(_relative(p, out_dir), quote=True)}\" alt=\"{_html.escape(p.stem)}\">"
        f"<figcaption>{_html.escape(p.name)}</figcaption></figure>" for p in plots)
    table, count = _metrics_sections(metrics)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{_html.escape(title)}</title>
<style>{_CSS}</style>
</head>
<body>
<h1>{_html.escape(title)}</h1>
<p class="info">{_html.escape(info)}<br>record: <code>{_html.escape(str(metrics.get('record', '')))}</code></p>
<h2 id="verdict">Verdict</h2>
{_verdict_panel(verdict)}
<h2 id="video">Annotated video</h2>
{_video_section(video, poster, out_dir)}
<h2 id="plots">Plots</h2>
{figures}
<details id="metrics">
<summary>All metrics ({count}), by section</summary>
{table}
{_unavailable(metrics)}
</details>
</body>
</html>
"""


def write_html(metrics: dict[str, Any], verdict: list[GoalCheck], plots: list[Path], out_dir: Path,
               video: Optional[Path] = None, poster: Optional[Path] = None) -> Path:
    """Write ``index.html`` into ``out_dir`` (see :func:`render_html`); returns its path."""
    path = Path(out_dir) / INDEX_HTML
    try:
        path.write_text(render_html(metrics, verdict, plots, out_dir, video, poster), encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror}") from None
    return path
