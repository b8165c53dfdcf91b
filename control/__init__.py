"""Pure follow logic: box Kalman filter, controllers, follow state machine, safety limits.

No MAVLink, no camera, no torch here; ``control`` imports nothing from ``app`` or ``sim_replay``.
"""
