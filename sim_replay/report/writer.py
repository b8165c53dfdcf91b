"""``write_report``: metrics, plots and the HTML page of one flight record into an output folder."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Union

from app.errors import UserError
from app.flight_record import FlightRecord, read_record
from sim_replay.report.html import write_html
from sim_replay.report.metrics import FlightMetrics, compute_metrics, write_metrics_json
from sim_replay.report.plots import write_plots
from sim_replay.report.series import flight_series


@dataclass(frozen=True)
class ReportSummary:
    """What :func:`write_report` wrote: the folder, ``metrics.json``, the PNGs, ``index.html``, the video link
    target (None without video) and the metrics themselves."""

    out_dir: Path
    metrics: FlightMetrics
    metrics_path: Path
    plots: list[Path]
    html_path: Path
    video_path: Optional[Path]


def _prepare_out_dir(out_dir: Path) -> Path:
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"report output {out_dir} exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create report folder {out_dir}: {exc.strerror}") from None
    return out_dir


def write_report(record: Union[str, Path, FlightRecord], out_dir: Union[str, Path],
                 video_path: Optional[Union[str, Path]] = None) -> ReportSummary:
    """Write ``metrics.json``, the plots and ``index.html`` for ``record`` (a path or a read record) into
    ``out_dir`` (created if needed). ``video_path`` (an existing annotated video) is shown and linked from the
    page, not copied. Raises :class:`UserError` for an unreadable/malformed record, a missing video or an
    unwritable folder."""
    rec = record if isinstance(record, FlightRecord) else read_record(record)
    video = None
    if video_path is not None:
        video = Path(video_path)
        if not video.is_file():
            raise UserError(f"annotated video not found: {video}")
    out = _prepare_out_dir(Path(out_dir))
    series = flight_series(rec)
    metrics = compute_metrics(rec, series)
    metrics_path = write_metrics_json(metrics, out)
    plots = write_plots(series, out)
    html_path = write_html(metrics.to_dict(), plots, out, video)
    return ReportSummary(out, metrics, metrics_path, plots, html_path, video)
