"""Success, precision and normalised-precision plots (PNG, matplotlib "Agg" backend, no display needed).

Legends show each tracker's score in brackets, sorted best first, like the toolkits' plots: AUC for the success
plot, precision at 20 px, normalised precision at 0.2.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sim_replay.evaluation.ope import (CENTER_THRESHOLDS_PX, NORM_CENTER_THRESHOLDS,  # noqa: E402
                                       OVERLAP_THRESHOLDS, Scores)
from sim_replay.evaluation.report import EvaluationReport  # noqa: E402

_PLOTS = (
    ("success", "Success plot", "Overlap threshold (IoU)", "Success rate", OVERLAP_THRESHOLDS,
     lambda s: s.success_curve, lambda s: s.auc),
    ("precision", "Precision plot", "Location error threshold (pixels)", "Precision", CENTER_THRESHOLDS_PX,
     lambda s: s.precision_curve, lambda s: s.precision_20px),
    ("norm_precision", "Normalised precision plot", "Normalised location error threshold",
     "Normalised precision", NORM_CENTER_THRESHOLDS, lambda s: s.norm_precision_curve, lambda s: s.norm_precision),
)


def _plot(path: Path, title: str, xlabel: str, ylabel: str, x, curves: list[tuple[str, object, float]]) -> None:
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=100)
    try:
        for label, y, score in sorted(curves, key=lambda c: -c[2]):
            ax.plot(x, y, linewidth=2, label=f"[{score:.3f}] {label}")
        ax.set(title=title, xlabel=xlabel, ylabel=ylabel, xlim=(float(x[0]), float(x[-1])), ylim=(0, 1.0))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower left" if "Success" in title else "lower right", fontsize=8)
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)


def save_plots(report: EvaluationReport, folder: Path, attribute: Optional[str] = None) -> list[Path]:
    """Write ``success.png``, ``precision.png`` and ``norm_precision.png`` (overall, or for ``attribute``:
    ``<kind>_<attribute>.png``) comparing every tracker of ``report``; returns the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    suffix = "" if attribute is None else "_" + "".join(c if c.isalnum() else "_" for c in attribute).strip("_")
    for kind, title, xlabel, ylabel, x, curve, score in _PLOTS:
        curves = []
        for t in report.trackers:
            s: Optional[Scores] = t.overall if attribute is None else t.per_attribute.get(attribute)
            if s is not None:
                curves.append((t.name, curve(s), score(s)))
        if not curves:
            continue
        n = len(report.sequences) if attribute is None else max(
            t.per_attribute[attribute].num_sequences for t in report.trackers if attribute in t.per_attribute)
        what = report.dataset if attribute is None else f"{report.dataset}, {attribute}"
        path = folder / f"{kind}{suffix}.png"
        _plot(path, f"{title}: {what} ({n} sequences)", xlabel, ylabel, x, curves)
        written.append(path)
    return written
