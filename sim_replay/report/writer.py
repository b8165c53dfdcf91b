"""``write_report``: metrics, plots and the HTML page of one flight record into an output folder."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Union

import cv2

from common.errors import UserError
from app.flight_record import FlightRecord, read_record
from sim_replay.report.html import POSTER_JPG, write_html
from sim_replay.report.metrics import FlightMetrics, compute_metrics, write_metrics_json
from sim_replay.report.plots import write_plots
from sim_replay.report.series import flight_series
from sim_replay.report.verdict import GoalCheck, flight_verdict


@dataclass(frozen=True)
class ReportSummary:
    """What :func:`write_report` wrote: the folder, ``metrics.json``, the PNGs, ``index.html``, the video link
    target (None without video), the video's poster still (None without video or when the video cannot be
    decoded here), the metrics themselves and the verdict shown at the top of the page."""

    out_dir: Path
    metrics: FlightMetrics
    metrics_path: Path
    plots: list[Path]
    html_path: Path
    video_path: Optional[Path]
    poster_path: Optional[Path]
    verdict: list[GoalCheck]


def _prepare_out_dir(out_dir: Path) -> Path:
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"report output {out_dir} exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create report folder {out_dir}: {exc.strerror}") from None
    return out_dir


def write_poster(video: Path, out_dir: Path) -> Optional[Path]:
    """Write the middle frame of ``video`` as ``video_poster.jpg`` into ``out_dir`` (the still the page shows in
    the video element before it plays, or instead when the browser cannot decode the file); returns its path, or
    None when OpenCV cannot read a frame of the video (then any old poster of that name is removed)."""
    path = out_dir / POSTER_JPG
    cap = cv2.VideoCapture(str(video))
    try:
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
        if count > 1:
            cap.set(cv2.CAP_PROP_POS_FRAMES, count // 2)
        ok, image = cap.read() if cap.isOpened() else (False, None)
    finally:
        cap.release()
    if not ok or image is None:
        path.unlink(missing_ok=True)
        return None
    if not cv2.imwrite(str(path), image, [cv2.IMWRITE_JPEG_QUALITY, 85]):
        raise UserError(f"cannot write {path}")
    return path


def write_report(record: Union[str, Path, FlightRecord], out_dir: Union[str, Path],
                 video_path: Optional[Union[str, Path]] = None) -> ReportSummary:
    """Write ``metrics.json``, the plots and ``index.html`` for ``record`` (a path or a read record) into
    ``out_dir`` (created if needed). ``video_path`` (an existing annotated video) is shown and linked from the
    page, not copied; its middle frame is written as the poster still ``video_poster.jpg``. Raises
    :class:`UserError` for an unreadable/malformed record, a missing video or an unwritable folder."""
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
    poster = write_poster(video, out) if video is not None else None
    verdict = flight_verdict(metrics)
    html_path = write_html(metrics.to_dict(), verdict, plots, out, video, poster)
    return ReportSummary(out, metrics, metrics_path, plots, html_path, video, poster, verdict)
