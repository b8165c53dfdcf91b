"""Training data for ``sglafollow train``: :mod:`.config` reads the training file (options, data sources with
weights, validation) and :mod:`.data` builds the sources (synthetic scenes, dataset and detection layouts,
copy-paste videos)."""
