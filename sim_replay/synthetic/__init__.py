"""The synthetic aerial camera: scenarios as data, ground imagery, target and occluder rendering with exact
ground truth, scripted open-loop camera motion, and randomised training scenes."""
