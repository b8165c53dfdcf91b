"""Gain tuning (``sglafollow tune``): an Optuna search over control-configuration keys, each trial a set of
closed-loop simulated flights (or offline re-runs of flight records), locally or on a Ray cluster.

Modules: :mod:`.space` (search-space files), :mod:`.metrics` and :mod:`.objective` (what a flight scores),
:mod:`.trial` (the trial function), :mod:`.flights` (closed-loop trials), :mod:`.offline` (``--records``),
:mod:`.study` (storage, sampler, pruner, local processes), :mod:`.ray_backend` (Ray Tune), :mod:`.outputs`
and :mod:`.comparison` (what lands in the output folder), :mod:`.session` (a whole run). The user guide is
``docs/tuning.md``.
"""
