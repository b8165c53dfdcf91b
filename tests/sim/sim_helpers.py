"""Helpers of the closed-loop tests: a short bridge scenario and a flight with the MIL tracker."""
from __future__ import annotations

from pathlib import Path

from control.config import ControlConfig
from sim_replay.flights.closed_loop import FlightOptions, FlightResult, control_for_scenario, fly
from sim_replay.synthetic.scenario import Scenario
from tracker.factory import create_tracker

BRIDGE_SCENARIO = """
description = "test: a car drives under a bridge 45 m ahead"
duration_s = 14.0
seed = 21

[ground]
textures = ["gravel", "grass"]

[[targets]]
kind = "car"
color_rgb = [220, 40, 40]
waypoints = [[0, 0], [200, 0]]
speeds = [[0, 0.0], [1, 0.0], [5, 6.0]]

[[occluders]]
kind = "bridge"
center_ne_m = [45, 0]
size_m = [12.0, 40.0]
height_m = 6.0
"""


def replay_control(scenario: Scenario) -> ControlConfig:
    import dataclasses

    base = ControlConfig()
    base = dataclasses.replace(base, follow=dataclasses.replace(base.follow, distance_source="ground_plane"))
    return control_for_scenario(base, scenario)


def flight(scenario: Scenario, tmp: Path, **options) -> FlightResult:
    opts = FlightOptions(record_path=tmp / "record.jsonl", **options)
    return fly(scenario, create_tracker("mil"), "mil", replay_control(scenario), opts)


