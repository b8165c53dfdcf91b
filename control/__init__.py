"""Pure follow logic: box Kalman filter, controllers, follow state machine, safety limits.

No MAVLink, no camera, no torch here; ``control`` imports nothing from ``app`` or ``sim_replay``.

Modules:

- :mod:`control.follow` — :class:`~control.follow.Follower`, the one ``step(...)`` per camera frame.
- :mod:`control.box_filter` — Kalman filter over the box (pixels, px/s), gating, coasting.
- :mod:`control.camera_model` — pinhole intrinsics and camera/body/NED rotations.
- :mod:`control.controllers` — distance estimate, yaw-rate, gimbal, speed and height loops.
- :mod:`control.pid`, :mod:`control.soft_start` — PID block and the engagement ramp.
- :mod:`control.limits` — speed/yaw/gimbal clamps, height band, geofence.
- :mod:`control.state_machine`, :mod:`control.search` — follow states with reasons; lost yaw search.
- :mod:`control.telemetry`, :mod:`control.command`, :mod:`control.boxes` — input/output data types.
- :mod:`control.config`, :mod:`control.params`, :mod:`control.config_io`, :mod:`control.config_docs` —
  the configuration dataclasses, their metadata, TOML/YAML loading and printing, the docs key table.
"""
