"""Replay harness: benchmark readers and evaluation, mocked autopilot, synthetic aerial camera.

``sim_replay`` may use ``tracker``, ``control`` and ``app``; nothing imports ``sim_replay`` back.
"""
