"""Score one or more result folders on a dataset: per sequence, overall and per attribute; tables and JSON.

Every tracker is scored on the same sequences. With ``skip_missing=True`` a sequence lacking a result in any
folder is left out for all trackers (pytracking's ``skip_missing_seq``), and listed in the report.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from sim_replay.datasets.sequence import Dataset
from sim_replay.evaluation.ope import (CENTER_THRESHOLDS_PX, NORM_CENTER_THRESHOLDS, OVERLAP_THRESHOLDS,
                                       InvalidGTPolicy, Scores, average_scores, evaluate_sequence)
from sim_replay.evaluation.results_io import ResultsError, SequenceResult, load_sequence_result

#: Default invalid-ground-truth policy per dataset format: what the toolkit behind each published number does
#: (UAV123 MATLAB toolkit / pytracking 'uav'; pytracking 'lasot'); every other format: ``exclude``.
DEFAULT_INVALID_GT_POLICY: dict[str, InvalidGTPolicy] = {
    "uav123": InvalidGTPolicy.UAV_TOOLKIT,
    "uav123_10fps": InvalidGTPolicy.UAV_TOOLKIT,
    "lasot": InvalidGTPolicy.COUNT_AS_FAILURE,
}


def default_policy(dataset_format: str) -> InvalidGTPolicy:
    """The invalid-GT policy used for ``dataset_format`` unless the user chooses one."""
    return DEFAULT_INVALID_GT_POLICY.get(dataset_format, InvalidGTPolicy.EXCLUDE)


@dataclass
class TrackerReport:
    """Scores of one result folder: ``overall``, ``per_sequence[name]``, ``per_attribute[attribute]``, and how
    many frames of the result files gave no box (each a failed frame in the scores)."""

    name: str
    results_dir: Path
    overall: Scores
    per_sequence: dict[str, Scores]
    per_attribute: dict[str, Scores] = field(default_factory=dict)
    #: Result-file lines that were not four numbers, and frames past the end of their file (scored sequences).
    unreadable_lines: int = 0
    missing_rows: int = 0
    #: Where the first unreadable line is (file, line, why), or "".
    first_problem: str = ""


@dataclass
class EvaluationReport:
    """Evaluation of several trackers on one dataset."""

    dataset: str
    policy: InvalidGTPolicy
    sequences: list[str]
    trackers: list[TrackerReport]
    missing: dict[str, list[str]] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready dict: thresholds, then per tracker summary numbers and curves (fractions in [0, 1])."""
        def scores(s: Scores, curves: bool) -> dict:
            d = dict(s.summary())
            if curves:
                d.update(success_curve=s.success_curve.tolist(), precision_curve=s.precision_curve.tolist(),
                         norm_precision_curve=s.norm_precision_curve.tolist())
            return d

        return {
            "dataset": self.dataset,
            "invalid_gt_policy": self.policy.value,
            "sequences": self.sequences,
            "sequences_without_results": self.missing,
            "thresholds": {"overlap": OVERLAP_THRESHOLDS.tolist(), "center_px": CENTER_THRESHOLDS_PX.tolist(),
                           "norm_center": NORM_CENTER_THRESHOLDS.tolist()},
            "trackers": [{"name": t.name, "results_dir": str(t.results_dir),
                          "unreadable_lines": t.unreadable_lines, "missing_rows": t.missing_rows,
                          "first_problem": t.first_problem,
                          "overall": scores(t.overall, True),
                          "per_attribute": {a: scores(s, False) for a, s in t.per_attribute.items()},
                          "per_sequence": {n: scores(s, False) for n, s in t.per_sequence.items()}}
                         for t in self.trackers],
        }


def evaluate_results(dataset: Dataset, results: dict[str, Path], policy: Optional[InvalidGTPolicy] = None,
                     skip_missing: bool = False) -> EvaluationReport:
    """Score each ``{tracker name: result folder}`` on ``dataset``.

    Raises :class:`ResultsError` naming the file when a result is missing or malformed (unless
    ``skip_missing``, which drops sequences without a result in some folder).
    """
    if not results:
        raise ResultsError("no result folders to evaluate")
    for name, folder in results.items():
        if not Path(folder).is_dir():
            raise ResultsError(f"result folder {folder} (tracker {name}) not found")
    policy = InvalidGTPolicy(policy) if policy is not None else default_policy(dataset.format)
    predictions: dict[str, dict[str, SequenceResult]] = {t: {} for t in results}
    missing: dict[str, list[str]] = {}
    for seq in dataset:
        for tracker, folder in results.items():
            try:
                predictions[tracker][seq.name] = load_sequence_result(Path(folder), seq.name, seq.num_frames)
            except ResultsError as exc:
                if not skip_missing or "no result for sequence" not in str(exc):
                    raise
                missing.setdefault(tracker, []).append(seq.name)
    skipped = {n for names in missing.values() for n in names}
    sequences = [s for s in dataset if s.name not in skipped]
    if not sequences:
        raise ResultsError(f"no sequence of the {dataset.format} dataset has results in every folder")
    reports = []
    for tracker, folder in results.items():
        read = [predictions[tracker][s.name] for s in sequences]
        per_seq = {s.name: evaluate_sequence(r.boxes, s.ground_truth, s.valid, policy)
                   for s, r in zip(sequences, read)}
        per_attr = {}
        for attr in dataset.attribute_names:
            with_attr = [per_seq[s.name] for s in sequences if (s.attributes or {}).get(attr)]
            if with_attr:
                per_attr[attr] = average_scores(with_attr)
        reports.append(TrackerReport(tracker, Path(folder), average_scores(list(per_seq.values())), per_seq,
                                     per_attr, sum(r.unreadable_lines for r in read),
                                     sum(r.missing_rows for r in read),
                                     next((r.first_problem for r in read if r.first_problem), "")))
    return EvaluationReport(dataset.format, policy, [s.name for s in sequences], reports, missing)


def format_tables(report: EvaluationReport, per_sequence: bool = False) -> str:
    """Plain-text tables (percent): overall AUC / P@20 / NP per tracker, per attribute AUC, optionally per
    sequence AUC."""
    names = [t.name for t in report.trackers]
    width = max([len(n) for n in names] + [8]) + 2
    lines = [f"{report.dataset}: {len(report.sequences)} sequences, invalid ground truth: {report.policy.value}",
             f"{'tracker':<{width}}{'AUC':>8}{'P@20':>8}{'NP@0.2':>8}{'mIoU':>8}"]
    for t in sorted(report.trackers, key=lambda r: -r.overall.auc):
        o = t.overall
        lines.append(f"{t.name:<{width}}{o.auc * 100:8.1f}{o.precision_20px * 100:8.1f}"
                     f"{o.norm_precision * 100:8.1f}{o.mean_iou * 100:8.1f}")
    attrs = [a for a in dict.fromkeys(a for t in report.trackers for a in t.per_attribute)]
    if attrs:
        lines += ["", "AUC / P@20 per attribute (sequences)"]
        aw = max(len(a) for a in attrs) + 2
        lines.append(f"{'attribute':<{aw}}" + "".join(f"{n:>{max(len(n), 11) + 2}}" for n in names))
        for a in attrs:
            row = f"{a:<{aw}}"
            for t in report.trackers:
                s = t.per_attribute.get(a)
                cell = f"{s.auc * 100:.1f}/{s.precision_20px * 100:.1f} ({s.num_sequences})" if s else "-"
                row += f"{cell:>{max(len(t.name), 11) + 2}}"
            lines.append(row)
    if per_sequence:
        sw = max(len(s) for s in report.sequences) + 2
        lines += ["", "AUC per sequence", f"{'sequence':<{sw}}" + "".join(f"{n:>{max(len(n), 6) + 2}}" for n in names)]
        for s in report.sequences:
            lines.append(f"{s:<{sw}}" + "".join(f"{t.per_sequence[s].auc * 100:>{max(len(t.name), 6) + 2}.1f}"
                                                for t in report.trackers))
    for t in report.trackers:
        failed = t.overall.num_failed_predictions
        if failed:
            why = []
            if t.unreadable_lines:
                why.append(f"{t.unreadable_lines} unreadable line(s), first {t.first_problem}")
            if t.missing_rows:
                why.append(f"{t.missing_rows} frame(s) past the end of their result file")
            lines.append(f"note: {t.name}: {failed} of {t.overall.num_valid_frames} frames with ground truth have no "
                         "valid box (NaN/inf, non-positive size, unreadable or missing line) and count as failures"
                         + (f" ({'; '.join(why)})" if why else ""))
    for tracker, seqs in report.missing.items():
        lines.append(f"note: {tracker} has no result for {len(seqs)} sequence(s), left out for all: "
                     + ", ".join(seqs[:10]) + (" ..." if len(seqs) > 10 else ""))
    return "\n".join(lines)
