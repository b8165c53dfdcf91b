"""Simulation and evaluation harnesses: one subpackage per harness.

- :mod:`sim_replay.datasets` - benchmark dataset readers (UAV123, GOT-10k, LaSOT, ... and synthetic sequences);
- :mod:`sim_replay.evaluation` - scoring of tracker results (one-pass evaluation, result files, reports);
- :mod:`sim_replay.benchmarking` - the tracker benchmark runner (local processes, Ray, through the mock);
- :mod:`sim_replay.synthetic` - the synthetic aerial camera and its scenarios;
- :mod:`sim_replay.mock_autopilot` - the mocked ArduPilot / PX4 vehicle on loopback MAVLink;
- :mod:`sim_replay.flights` - closed-loop and link-replay flights, the follow-quality matrix, SITL processes,
  calibration of the mock, MAVLink fuzzing and the simulation-only arm / takeoff / mode commands;
- :mod:`sim_replay.report` - the flight report of a flight record;
- :mod:`sim_replay.tuning` - gain tuning (Optuna, locally or on Ray);
- :mod:`sim_replay.training` - the training file and training data of ``sglafollow train``;
- :mod:`sim_replay.worker_process` - set-up of the worker processes and Ray tasks the harnesses share.

``sim_replay`` may use ``common``, ``tracker``, ``control`` and ``app``; of the project, only ``app/commands``
(the composition root of the command line) imports ``sim_replay`` back.
"""
