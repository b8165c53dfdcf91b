"""Simulated and real-autopilot flights of the whole app.

Modules: :mod:`.closed_loop` (the mocked autopilot or a SITL + the synthetic camera + the app's follow loop,
``sglafollow replay``), :mod:`.link_replay` (a benchmark sequence through the mock, open loop,
``sglafollow benchmark --through-link``), :mod:`.matrix` (every scenario x personality x seed,
``sglafollow fly-matrix``), :mod:`.loopback` (a mock and the app's link on 127.0.0.1),
:mod:`.simulation_commands` (arm, take off, change mode: simulations only), :mod:`.calibration` (the mock
against a SITL, ``sglafollow calibrate-mock``), :mod:`.sitl_process` (start and stop an ArduPilot or PX4 SITL)
and :mod:`.mavlink_fuzz` (hostile values in well-formed frames against the mock and the follow loop).
"""
