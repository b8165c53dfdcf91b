"""The follow-quality matrix: every scenario x autopilot personality x seed flown closed loop, one table row per
scenario and personality, one column per goal of :data:`sim_replay.report.verdict.MATRIX_GOALS`.

Each flight is :func:`sim_replay.flights.closed_loop.fly` exactly as ``sglafollow replay`` flies it (mocked autopilot on
its own loopback port, synthetic camera with the flight's seed, the app's follow loop, a flight record) and is
scored with the report metrics (:func:`sim_replay.report.compute_metrics`) against the report's goals. A row
meets a goal when every seed meets it, except ``reacquired`` whose goal is a share of the seeds (the mean of the
per-seed 100 / 0). A seed that equals a scenario's own ``seed`` is the seed the tuner flies that scenario with
(``sglafollow tune`` keeps every scenario's fixed seed), so it is not held out; the table says so.
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import multiprocessing as mp
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

from control.config import ControlConfig
from sim_replay.report.verdict import MATRIX_GOALS, Goal, Mark
from tracker.spec import TrackerSpec

MATRIX_JSON = "matrix.json"
MATRIX_MD = "matrix.md"
#: Held-out seeds used by ``--seeds N``: 101, 102, ... (no built-in scenario file uses a seed above 10).
FIRST_HELD_OUT_SEED = 101


@dataclass(frozen=True)
class FlightJob:
    """One flight of the matrix (picklable: it travels to a worker process).

    Attributes:
        scenario: built-in scenario name or scenario file.
        seed: seed of textures, sprites and noise.
        personality: ``ardupilot`` or ``px4``.
        out_dir: folder of the flight's ``record.jsonl`` and ``metrics.json``.
        base: control configuration (the scenario sets the mission geometry on top of it).
        tracker: the tracker flown.
        duration_s: flight length cap, simulated seconds (None: the scenario's).
        speedup: the mock's maximum simulated-time rate.
        mock_latency_s: :class:`sim_replay.flights.closed_loop.FlightOptions` ``mock_latency_s`` (0: none; None:
            the loop's measured latency).
    """

    scenario: str
    seed: int
    personality: str
    out_dir: Path
    base: ControlConfig
    tracker: TrackerSpec
    duration_s: Optional[float] = None
    speedup: float = 20.0
    mock_latency_s: Optional[float] = 0.0


@dataclass(frozen=True)
class FlightOutcome:
    """What one flight measured: per goal key ``(value or None, shown, mark)``; ``error`` when it failed."""

    scenario: str
    seed: int
    personality: str
    own_seed: int
    goals: dict[str, tuple[Optional[float], str, str]] = field(default_factory=dict)
    error: Optional[str] = None
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "seed": self.seed, "personality": self.personality,
                "held_out": self.seed != self.own_seed, "wall_s": round(self.wall_s, 1), "error": self.error,
                "goals": {k: {"value": v, "shown": s, "mark": m} for k, (v, s, m) in self.goals.items()}}


def fly_job(job: FlightJob) -> FlightOutcome:
    """Fly one matrix flight and measure it (runs in a worker process; failures come back as ``error``)."""
    from sim_replay.flights.closed_loop import FlightOptions, control_for_scenario, fly
    from sim_replay.report.metrics import compute_metrics, write_metrics_json
    from sim_replay.report.verdict import flight_verdict
    from sim_replay.synthetic.scenario import load_scenario
    from sim_replay.worker_process import cached_tracker
    from app.flight_record import read_record

    started = time.monotonic()
    scenario = load_scenario(job.scenario)
    own = scenario.seed
    try:
        scenario = dataclasses.replace(scenario, seed=job.seed)
        control = control_for_scenario(job.base, scenario)
        job.out_dir.mkdir(parents=True, exist_ok=True)
        record = job.out_dir / "record.jsonl"
        fly(scenario, cached_tracker(job.tracker), job.tracker.name, control,
            FlightOptions(personality=job.personality, speedup=job.speedup, duration_s=job.duration_s,
                          record_path=record, mock_latency_s=job.mock_latency_s))
        flown = read_record(record)
        metrics = compute_metrics(flown)
        write_metrics_json(metrics, job.out_dir)
        checks = flight_verdict(metrics, MATRIX_GOALS)
        aborted = abort_of(flown.frames)
    except Exception as exc:  # one failed flight must not lose the others: it fails its row
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        return FlightOutcome(job.scenario, job.seed, job.personality, own, error=detail,
                             wall_s=time.monotonic() - started)
    return FlightOutcome(job.scenario, job.seed, job.personality, own,
                         goals={c.goal.key: (c.measurement.value, c.measurement.shown, c.mark.value) for c in checks},
                         error=aborted, wall_s=time.monotonic() - started)


def abort_of(frames: Sequence[dict[str, Any]]) -> Optional[str]:
    """``"follow aborted at T s: REASON"`` for the first transition into ``aborted`` in a record's frames, else
    None. No matrix scenario has a pilot, link or camera fault, so an abort means the flight did not measure
    what it is for (its goals would be scored on the few frames before it; a distance error of 0 % over 8
    frames is no pass): the matrix fails the flight and says why."""
    for frame in frames:
        for tr in (frame.get("follow") or {}).get("transitions") or ():
            if tr.get("to") == "aborted":
                return f"follow aborted at {float(tr.get('t_s', float('nan'))):.2f} s: {tr.get('reason')}"
    return None


@dataclass(frozen=True)
class Cell:
    """One goal of one row: mean and worst measured value over the seeds, how many seeds measured it, mark."""

    mean: Optional[float]
    worst: Optional[float]
    measured: int
    mark: Mark


@dataclass(frozen=True)
class Row:
    """One scenario x personality over its seeds."""

    scenario: str
    personality: str
    seeds: list[int]
    cells: dict[str, Cell]
    errors: list[str]

    @property
    def passed(self) -> bool:
        return not self.errors and all(c.mark is not Mark.FAIL for c in self.cells.values())


def _cell(goal: Goal, outcomes: Sequence[FlightOutcome]) -> Cell:
    values = [o.goals[goal.key][0] for o in outcomes if not o.error and o.goals[goal.key][0] is not None]
    if not values:
        return Cell(None, None, 0, Mark.NOT_MEASURED)
    mean = sum(values) / len(values)
    worst = min(values) if goal.comparison == ">=" else max(values)
    if goal.key == "reacquired":  # a share of the seeds
        mark = Mark.PASS if goal.met_by(mean) else Mark.FAIL
    else:
        mark = Mark.PASS if all(goal.met_by(v) for v in values) else Mark.FAIL
    return Cell(mean, worst, len(values), mark)


def rows_of(outcomes: Sequence[FlightOutcome], goals: tuple[Goal, ...] = MATRIX_GOALS) -> list[Row]:
    """Group the flights by scenario and personality (first-seen order) into rows."""
    groups: dict[tuple[str, str], list[FlightOutcome]] = {}
    for o in outcomes:
        groups.setdefault((o.scenario, o.personality), []).append(o)
    return [Row(s, p, [o.seed for o in group], {g.key: _cell(g, group) for g in goals},
                [f"seed {o.seed}: {o.error}" for o in group if o.error]) for (s, p), group in groups.items()]


def _number(goal: Goal, value: float) -> str:
    if goal.key == "reacquired":
        return f"{value:.0f} %"
    if goal.key == "engage_transient":
        return f"{value:g}"
    return f"{value:.3f}" if abs(value) < 10 else f"{value:.1f}"


def _shown(goal: Goal, cell: Cell, seeds: int) -> str:
    if cell.mean is None:
        return "n/a"
    text = _number(goal, cell.mean)
    if seeds > 1 and goal.key != "reacquired":
        text += f" (worst {_number(goal, cell.worst)})"
    mark = {Mark.PASS: "pass", Mark.FAIL: "**FAIL**", Mark.NOT_MEASURED: "n/a"}[cell.mark]
    return f"{text} {mark}"


def markdown_table(rows: Sequence[Row], goals: tuple[Goal, ...] = MATRIX_GOALS) -> str:
    """The matrix as a Markdown table: a goal row, then one row per scenario x personality; each cell the mean
    over the seeds (the worst seed in brackets) and pass / FAIL / n/a."""
    head = ["scenario", "personality", "seeds", *(f"{g.label} ({g.unit})" for g in goals), "verdict"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
             "| **goal** | | | " + " | ".join(g.shown for g in goals) + " | |"]
    for r in rows:
        cells = [_shown(g, r.cells[g.key], len(r.seeds)) for g in goals]
        verdict = "pass" if r.passed else ("**FAIL** (flight error)" if r.errors else "**FAIL**")
        lines.append("| " + " | ".join([r.scenario, r.personality, ",".join(map(str, r.seeds)), *cells, verdict]) + " |")
    return "\n".join(lines)


@dataclass(frozen=True)
class MatrixResult:
    """All flights and rows of a matrix run, and where they were written."""

    outcomes: list[FlightOutcome]
    rows: list[Row]
    json_path: Path
    markdown_path: Path
    markdown: str


def fly_matrix(jobs: Sequence[FlightJob], out_dir: Path, workers: int, settings: dict[str, Any],
               on_flight: Optional[Callable[[FlightOutcome, int, int], None]] = None) -> MatrixResult:
    """Fly ``jobs`` (``workers`` processes; 1 = in this process), write ``matrix.json`` and ``matrix.md`` into
    ``out_dir`` and return the result. ``settings`` (tracker, seeds, duration, ...) go into the JSON;
    ``on_flight(outcome, done, total)`` is called as each flight finishes."""
    outcomes: list[Optional[FlightOutcome]] = [None] * len(jobs)
    done = 0

    def finished(i: int, outcome: FlightOutcome) -> None:
        nonlocal done
        outcomes[i] = outcome
        done += 1
        if on_flight is not None:
            on_flight(outcome, done, len(jobs))

    if workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            finished(i, fly_job(job))
    else:
        from sim_replay.worker_process import init_quiet_worker

        with cf.ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                                    initializer=init_quiet_worker) as pool:
            futures = {pool.submit(fly_job, job): i for i, job in enumerate(jobs)}
            for future in cf.as_completed(futures):
                finished(futures[future], future.result())
    flown = [o for o in outcomes if o is not None]
    rows = rows_of(flown)
    table = markdown_table(rows)
    not_held_out = sorted({f"{o.scenario} seed {o.seed}" for o in flown if o.seed == o.own_seed})
    note = ("\n\nNot held out (the scenario's own seed, which the tuner flies): " + ", ".join(not_held_out)
            if not_held_out else "")
    out_dir.mkdir(parents=True, exist_ok=True)
    md_path, json_path = out_dir / MATRIX_MD, out_dir / MATRIX_JSON
    md_path.write_text(table + note + "\n", encoding="utf-8")
    data = {"settings": settings,
            "goals": [{"key": g.key, "label": g.label, "unit": g.unit, "comparison": g.comparison,
                       "threshold": g.threshold, "definition": g.definition} for g in MATRIX_GOALS],
            "rows": [{"scenario": r.scenario, "personality": r.personality, "seeds": r.seeds, "passed": r.passed,
                      "errors": r.errors,
                      "cells": {k: {"mean": c.mean, "worst": c.worst, "seeds_measured": c.measured,
                                    "mark": c.mark.value} for k, c in r.cells.items()}} for r in rows],
            "flights": [o.to_dict() for o in flown]}
    json_path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return MatrixResult(flown, rows, json_path, md_path, table + note)
