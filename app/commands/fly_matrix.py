"""``sglafollow fly-matrix``: fly every scenario x personality x seed closed loop (as ``replay`` flies one) and
print the follow-quality table of issue 16 with the goal of every column and pass / FAIL.

    sglafollow fly-matrix --scenarios all --seeds 5 --personality both --out results/matrix
    sglafollow fly-matrix --scenarios default,turns --seeds 101,102 --tracker mil --duration 20

``--seeds N`` flies the held-out seeds 101 .. 100+N (``--seeds 101,102`` or ``101-105`` name seeds); the tuner flies every scenario with the scenario's own
fixed seed (1 .. 10 for the built-ins), which the table marks as not held out when given. Writes
``matrix.json`` and ``matrix.md`` to ``--out``, and each flight's ``record.jsonl`` and ``metrics.json`` to
``--out/<scenario>/<personality>/seed<N>/``.
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

from app.commands.control_options import simulation_base_config
from app.commands.number_options import add_mock_latency_option, mock_latency_s
from app.commands.tracker_options import FOLLOW_TEMPLATE_UPDATE_FRAMES, add_tracker_options, tracker_spec
from common.errors import UserError

#: Largest seed count ``--seeds N`` accepts (a larger single number is refused, not read as a seed).
MAX_SEEDS = 100


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fly-matrix", help="fly all scenarios x personalities x seeds and print the goal table",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenarios", default="all", metavar="all|NAMES",
                   help="'all' (the built-in scenarios) or built-in names / scenario .toml files, comma separated")
    p.add_argument("--seeds", default="5", metavar="N|LIST",
                   help="a count N <= 100 (held-out seeds 101 .. 100+N), or seeds and ranges: 101,103 / 101-105 / "
                        "'7,' (one seed) (default 5)")
    p.add_argument("--personality", default="both", choices=("ardupilot", "px4", "both"),
                   help="mocked autopilot(s) (default both)")
    add_tracker_options(p, FOLLOW_TEMPLATE_UPDATE_FRAMES)
    p.add_argument("--config", metavar="FILE", help="control configuration (default: replay's defaults)")
    p.add_argument("--duration", type=float, metavar="S", help="cap every flight at S simulated seconds")
    p.add_argument("--out", metavar="DIR", default="results/matrix", help="output folder (default results/matrix)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="parallel flight processes (default: the CPU cores, at most 8)")
    p.add_argument("--speedup", type=float, default=20.0, help="mock's maximum time rate (default 20)")
    add_mock_latency_option(p)
    p.set_defaults(func=run)


def parse_seeds(text: str) -> list[int]:
    """``N`` (a single number, 1..MAX_SEEDS) -> the held-out seeds ``101 .. 100+N``; a comma-separated list of
    seeds and ``a-b`` ranges (``101,105``, ``101-105``, ``7,``) -> those seeds. Raises :class:`UserError`."""
    from sim_replay.flights.matrix import FIRST_HELD_OUT_SEED

    items = [x.strip() for x in text.split(",") if x.strip()]
    if not items:
        raise UserError("--seeds: give a count or a list of seeds")
    if len(items) == 1 and "," not in text and "-" not in text:
        try:
            n = int(items[0])
        except ValueError:
            raise UserError(f"--seeds: {text!r} is not a count or a comma-separated list of seeds") from None
        if not 1 <= n <= MAX_SEEDS:
            raise UserError(f"--seeds: a count must be 1..{MAX_SEEDS}, got {n} (one particular seed: write '{n},')")
        return list(range(FIRST_HELD_OUT_SEED, FIRST_HELD_OUT_SEED + n))
    seeds: list[int] = []
    for item in items:
        try:
            lo, _, hi = item.partition("-")
            first, last = int(lo), int(hi) if hi else int(lo)
        except ValueError:
            raise UserError(f"--seeds: {item!r} is not a seed or a range a-b of seeds") from None
        if first > last or last - first >= 10 * MAX_SEEDS:
            raise UserError(f"--seeds: range {item!r} is empty or too long")
        seeds.extend(range(first, last + 1))
    bad = [s for s in seeds if not 0 <= s < 2 ** 32]
    if bad:
        raise UserError(f"--seeds: seed {bad[0]} is out of range (must be >= 0 and < 2^32)")
    if len(set(seeds)) != len(seeds):
        raise UserError(f"--seeds: {text!r} repeats a seed")
    return seeds


def parse_scenarios(text: str) -> list[str]:
    """``all`` -> the built-in names; else the listed names/files, each checked to load."""
    from sim_replay.synthetic.scenario import ScenarioError, builtin_scenarios, load_scenario

    names = [x.strip() for x in text.split(",") if x.strip()]
    if [n.lower() for n in names] == ["all"]:
        return builtin_scenarios()
    if not names:
        raise UserError("--scenarios: give 'all' or scenario names")
    for name in names:
        try:
            load_scenario(name)
        except ScenarioError as exc:
            raise UserError(f"--scenarios: {exc}") from None
    return names


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(name)s: %(message)s")
    from sim_replay.flights.matrix import FlightJob, fly_matrix

    scenarios = parse_scenarios(args.scenarios)
    seeds = parse_seeds(args.seeds)
    if args.duration is not None and not args.duration > 0:
        raise UserError(f"--duration must be positive, got {args.duration}")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    if not args.speedup > 0:
        raise UserError(f"--speedup must be positive, got {args.speedup}")
    latency = mock_latency_s(args.mock_latency)
    workers = args.workers or min(os.cpu_count() or 1, 8)
    personalities = ("ardupilot", "px4") if args.personality == "both" else (args.personality,)
    base = simulation_base_config(args.config)
    spec = tracker_spec(args)
    out = Path(args.out)
    jobs = [FlightJob(s, seed, p, out / Path(s).stem / p / f"seed{seed}", base, spec, args.duration, args.speedup,
                      latency)
            for s in scenarios for p in personalities for seed in seeds]
    print(f"fly-matrix: {len(scenarios)} scenario(s) x {len(personalities)} personality(ies) x {len(seeds)} "
          f"seed(s) = {len(jobs)} flights, tracker {spec.name}, {workers} worker(s)", file=sys.stderr)
    if spec.note:
        print(spec.note, file=sys.stderr)

    def progress(outcome, done: int, total: int) -> None:
        status = f"error: {outcome.error}" if outcome.error else f"{outcome.wall_s:.0f} s"
        print(f"  [{done}/{total}] {outcome.scenario}/{outcome.personality} seed {outcome.seed}: {status}",
              file=sys.stderr, flush=True)

    settings = {"scenarios": scenarios, "seeds": seeds, "personalities": list(personalities),
                **spec.describe(), "config": args.config, "duration_s": args.duration,
                "mock_latency": "real" if latency is None else f"{latency * 1e3:g} ms"}
    result = fly_matrix(jobs, out, workers, settings, progress)
    print(result.markdown)
    for row in result.rows:
        for error in row.errors:
            print(f"{row.scenario}/{row.personality} {error}")
    passed = sum(r.passed for r in result.rows)
    print(f"\ngoal met on {passed} of {len(result.rows)} rows; table: {result.markdown_path}, "
          f"data: {result.json_path}")
    return 0
