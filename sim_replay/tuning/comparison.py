"""Base versus tuned configuration on held-out flights (scenarios, or records, that the study did not tune on).

Both configurations fly (or re-run) every held-out flight with the study's scoring; the table shows each
flight's score and the metrics the objective weighs, and the mean over the flights. Written as
``comparison.md`` and ``comparison.json`` in the output folder, and printed.
"""
from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing as mp
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from sim_replay.tuning.trial import FlightScore, TrialSetup, run_trial


@dataclass(frozen=True)
class Comparison:
    """Scores of the base and the tuned configuration on the same held-out flights.

    Attributes:
        what: which flights (e.g. ``held-out scenarios default, speed_changes``).
        columns: metric names shown (those the objective weighs).
        base, tuned: one :class:`FlightScore` per flight, same order.
    """

    what: str
    columns: list[str]
    base: list[FlightScore]
    tuned: list[FlightScore]

    @property
    def base_mean(self) -> float:
        return sum(f.score for f in self.base) / len(self.base)

    @property
    def tuned_mean(self) -> float:
        return sum(f.score for f in self.tuned) / len(self.tuned)

    def to_dict(self) -> dict[str, Any]:
        return {"flights": self.what,
                "base": {"mean_score": self.base_mean, "flights": [f.to_dict() for f in self.base]},
                "tuned": {"mean_score": self.tuned_mean, "flights": [f.to_dict() for f in self.tuned]}}

    def markdown(self) -> str:
        """The comparison as a Markdown table (lower scores are better)."""
        head = ["flight", "gains", "score", *self.columns]
        rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for b, t in zip(self.base, self.tuned):
            for label, f in (("base", b), ("tuned", t)):
                rows.append("| " + " | ".join([b.name if label == "base" else "", label, f"{f.score:.3f}",
                                                *(f"{f.values[c]:.3g}" for c in self.columns)]) + " |")
        for label, flights in (("base", self.base), ("tuned", self.tuned)):
            means = [sum(f.values[c] for f in flights) / len(flights) for c in self.columns]
            mean = sum(f.score for f in flights) / len(flights)
            rows.append("| " + " | ".join(["**mean**" if label == "base" else "", label, f"**{mean:.3f}**",
                                            *(f"{m:.3g}" for m in means)]) + " |")
        change = (self.tuned_mean - self.base_mean) / self.base_mean * 100 if self.base_mean else 0.0
        return (f"Base versus tuned gains on {self.what} (score: weighted objective, lower is better).\n\n"
                + "\n".join(rows) + f"\n\nMean score: base {self.base_mean:.3f}, tuned {self.tuned_mean:.3f} "
                f"({change:+.1f} %).\n")


def _evaluate(setup: TrialSetup, values: Mapping[str, Any]) -> list[FlightScore]:
    return list(run_trial(setup, values).flights)


def compare(holdout: Any, tuned_values: Mapping[str, Any], what: str, workers: int) -> Comparison:
    """Evaluate the base configuration (no values) and ``tuned_values`` on every flight of ``holdout`` (a
    setup with the held-out flights), in ``workers`` processes."""
    jobs = [(one, values) for one in holdout.split() for values in ({}, dict(tuned_values))]
    if workers > 1:
        from sim_replay.worker_process import init_quiet_worker

        with cf.ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                                    initializer=init_quiet_worker) as pool:
            results = list(pool.map(_evaluate, *zip(*jobs)))
    else:
        results = [_evaluate(s, v) for s, v in jobs]
    base = [r[0] for r in results[0::2]]
    tuned = [r[0] for r in results[1::2]]
    columns = list(holdout.objective.weights)
    return Comparison(what, columns, base, tuned)


def write_comparison(comparison: Comparison, out_dir: Path) -> Sequence[Path]:
    """Write ``comparison.md`` and ``comparison.json``."""
    md = out_dir / "comparison.md"
    md.write_text(comparison.markdown(), encoding="utf-8")
    js = out_dir / "comparison.json"
    js.write_text(json.dumps(comparison.to_dict(), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return md, js
