"""The ``--backend`` / ``--threads`` options shared by the commands that run SGLATrack."""
from __future__ import annotations

import argparse

from tracker.names import BACKEND_NAMES


def add_backend_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", default="auto", choices=BACKEND_NAMES,
                   help="SGLATrack inference backend (default auto: the fastest this machine runs for the mode; "
                        "eager = the bit-exact float32 reference; see the README's speed section)")
    p.add_argument("--threads", type=int, metavar="N",
                   help="CPU threads of the OpenVINO / ONNX Runtime backends (default: torch's, i.e. all cores "
                        "or OMP_NUM_THREADS)")
