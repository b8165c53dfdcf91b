"""SGLATrack core and the tracker interface shared by every tracker in the project."""
