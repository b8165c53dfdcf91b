"""Pieces every package of the project may import: the user-error base (:mod:`common.errors`) and the strict
reader of configuration files into dataclasses (:mod:`common.strict_config`).

Why a package of its own: ``tracker`` and ``control`` import nothing of the project but need a shared base for
the errors the command line reports, and one loader for the configuration files they and ``sim_replay`` read.
Neither may import the other, and neither may import ``app`` or ``sim_replay``, so the shared pieces live below
all four: ``common`` imports nothing of the project, and every package (``tracker``, ``control``, ``app``,
``sim_replay``, ``benchmarks``) may import it. The import direction stays app -> control / tracker -> common and
sim_replay -> everything.
"""
