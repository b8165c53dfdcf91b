"""The report page: one self-contained ``index.html`` (inline CSS, no scripts or external resources) with the
metrics table, the plots (relative links to the PNGs beside it) and, when given, the annotated video as an
HTML5 ``<video>`` plus a plain link (mp4v-coded files do not play in every browser)."""
from __future__ import annotations

import html as _html
import os
from pathlib import Path
from typing import Any, Optional

from app.errors import UserError

INDEX_HTML = "index.html"

#: Unit shown for a metric, by the ending of its (flattened) name; the first match wins.
_UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_m_s3", "m/s³"), ("_rad_s3", "rad/s³"), ("_per_min", "1/min"), ("_ms", "ms"), ("_px", "px"),
    ("_fraction", "fraction of image diagonal"), ("_s", "s"), ("_m", "m"), ("ratio", "0..1"),
    ("auc", "0..1"), ("precision_20px", "0..1"), ("mean_iou", "0..1"),
)

_CSS = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1100px; }
table { border-collapse: collapse; margin-bottom: 1.5em; }
td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: left; font-size: 0.9em; }
th { background: #f0f0f0; }
td.num { text-align: right; font-family: monospace; }
img, video { max-width: 100%; border: 1px solid #ddd; margin-bottom: 1em; }
.na { color: #999; }
"""


def _unit(name: str) -> str:
    """Unit of a flattened metric name: from its last part, else from the enclosing parts
    (``overview.time_in_state_s.lost`` is in seconds)."""
    if name.startswith("smoothness.saturation"):
        return "fraction of follow frames"
    parts = name.split(".")
    if parts[-1] in ("frames", "follow_frames"):
        return "frames"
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


def _metrics_table(metrics: dict[str, Any]) -> str:
    skip = {"unavailable", "record", "tracker", "scenario", "image_size_px", "smoothness"}
    rows = [(k, v) for k, v in _flatten({k: v for k, v in metrics.items() if k not in skip})]
    smooth = {k: v for k, v in metrics.get("smoothness", {}).items() if k != "saturation_unavailable"}
    rows += _flatten({"smoothness": smooth})
    body = []
    for name, value in rows:
        cls = "num na" if value is None else "num"
        body.append(f"<tr><td>{_html.escape(name)}</td><td class=\"{cls}\">{_html.escape(_format(value))}</td>"
                    f"<td>{_html.escape(_unit(name))}</td></tr>")
    return ("<table><tr><th>metric</th><th>value</th><th>unit</th></tr>\n" + "\n".join(body) + "\n</table>")


def _unavailable(metrics: dict[str, Any]) -> str:
    items = metrics.get("unavailable") or {}
    if not items:
        return "<p>All metrics are available for this record.</p>"
    lis = "\n".join(f"<li><b>{_html.escape(k)}</b>: {_html.escape(v)}</li>" for k, v in items.items())
    return f"<p>Not available for this record:</p>\n<ul>\n{lis}\n</ul>"


def _relative(target: Path, out_dir: Path) -> str:
    try:
        rel = os.path.relpath(Path(target).resolve(), Path(out_dir).resolve())
    except ValueError:  # another drive (Windows): fall back to an absolute file URL
        return Path(target).resolve().as_uri()
    return Path(rel).as_posix()


def render_html(metrics: dict[str, Any], plots: list[Path], out_dir: Path, video: Optional[Path] = None) -> str:
    """The page as a string; plot and video links are relative to ``out_dir`` (where the page lives)."""
    title = f"Flight report: {Path(str(metrics.get('record', ''))).name}"
    info = [("record", metrics.get("record")), ("tracker", metrics.get("tracker")),
            ("scenario", metrics.get("scenario")), ("image size (px)", metrics.get("image_size_px"))]
    info_rows = "\n".join(f"<tr><th>{_html.escape(k)}</th><td>{_html.escape(_format(v))}</td></tr>" for k, v in info)
    figures = "\n".join(
        f"<figure><img src=\"{_html.escape(_relative(p, out_dir), quote=True)}\" alt=\"{_html.escape(p.stem)}\">"
        f"<figcaption>{_html.escape(p.name)}</figcaption></figure>" for p in plots)
    if video is not None:
        link = _html.escape(_relative(video, out_dir), quote=True)
        video_html = (f"<video controls preload=\"metadata\" src=\"{link}\">Your browser cannot play this video."
                      f"</video>\n<p>Annotated video: <a href=\"{link}\">{_html.escape(Path(video).name)}</a> "
                      "(if it does not play here, open the file in a video player: mp4v-coded files do not play in "
                      "every browser).</p>")
    else:
        video_html = "<p>No annotated video was given.</p>"
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{_html.escape(title)}</title>
<style>{_CSS}</style>
</head>
<body>
<h1>{_html.escape(title)}</h1>
<table>
{info_rows}
</table>
<h2>Metrics</h2>
{_metrics_table(metrics)}
{_unavailable(metrics)}
<h2>Plots</h2>
{figures}
<h2>Annotated video</h2>
{video_html}
</body>
</html>
"""


def write_html(metrics: dict[str, Any], plots: list[Path], out_dir: Path, video: Optional[Path] = None) -> Path:
    """Write ``index.html`` into ``out_dir``; returns its path."""
    path = Path(out_dir) / INDEX_HTML
    try:
        path.write_text(render_html(metrics, plots, out_dir, video), encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror}") from None
    return path
