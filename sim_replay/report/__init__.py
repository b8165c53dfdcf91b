"""Flight report of a flight record (``sglafollow report``, and the end of ``sglafollow replay``).

``write_report(record, out_dir, video_path=None)`` writes ``metrics.json`` (:mod:`.metrics`), PNG plots
(:mod:`.plots`) and a self-contained ``index.html`` (:mod:`.html`) that opens with the verdict against the
flight goals (:mod:`.verdict`). Definitions and units: ``docs/report.md``.
"""
from sim_replay.report.metrics import FlightMetrics, compute_metrics, write_metrics_json
from sim_replay.report.verdict import FLIGHT_GOALS, Goal, GoalCheck, Mark, flight_verdict
from sim_replay.report.writer import ReportSummary, write_report

__all__ = ["FLIGHT_GOALS", "FlightMetrics", "Goal", "GoalCheck", "Mark", "ReportSummary", "compute_metrics",
           "flight_verdict", "write_metrics_json", "write_report"]
