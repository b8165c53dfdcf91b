"""Training SGLATrack: pair sampling and augmentation as the official configuration, the official losses
(incl. the layer-wise similarity loss), the trainer with resumable checkpoints in the official format.

Data sources are passed in as :class:`tracker.training.data.TrainingVideo` objects: the readers of the
distributed dataset layouts and the synthetic aerial scenes live in ``sim_replay`` (which builds them for the
``sglafollow train`` command), so ``tracker`` stays free of any dependency on the rest of the project.
"""
