"""The tracker benchmark (``sglafollow benchmark``): :mod:`.benchmark` runs a tracker over every sequence of a
dataset (in this process, in worker processes, or through the mocked autopilot with ``--through-link``) and
writes toolkit-format results; :mod:`.ray_cluster` runs the sequences as Ray tasks; :mod:`.backend_accuracy`
is the accuracy guard of the inference backends. The datasets are read by :mod:`sim_replay.datasets` and the
results scored by :mod:`sim_replay.evaluation`.
"""
