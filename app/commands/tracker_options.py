"""The tracker options of every command that selects a tracker (``track``, ``benchmark``, ``replay``, ``run``,
``tune``), and the one function that turns them into a :class:`tracker.spec.TrackerSpec` (not a subcommand).

Adding a tracker option means editing this module (and the spec it fills). Registering the options imports
neither torch nor OpenCV, so commands start fast; the defaults come from
:class:`tracker.sglatrack_config.SGLATrackConfig` and the default-weights rule from
:func:`tracker.spec.choose_tracker`.
"""
from __future__ import annotations

import argparse

from tracker.names import BACKEND_NAMES, INFERENCE_MODES, TRACKER_NAMES, VARIANT_NAMES
from tracker.sglatrack_config import SGLATrackConfig
from tracker.spec import TrackerSpec, choose_tracker
from tracker.weights import SHIPPED_WEIGHTS_SUMMARY

_DEFAULTS = SGLATrackConfig()


#: The follow commands' (``replay``, ``run``, ``fly-matrix``, ``tune``) template refresh, frames: a followed car
#: turns and shows another side within a second (``turns``: in frame 55-100 % with the fixed template, 100 % with
#: this). ``track`` and ``benchmark`` keep the official fixed first-frame template (0), the published protocol.
FOLLOW_TEMPLATE_UPDATE_FRAMES = 5


def add_tracker_options(p: argparse.ArgumentParser, template_update: int = _DEFAULTS.template_update_interval) -> None:
    """``--tracker``, ``--checkpoint``, ``--nano-models`` and SGLATrack's ``--variant``, ``--mode``,
    ``--fixed-block``, ``--saturation-threshold``, ``--device``, ``--backend``, ``--template-update`` (default
    ``template_update`` frames), ``--template-update-score``, ``--threads``."""
    g = p.add_argument_group("tracker", "which tracker and its options (see docs/tracker.md)")
    g.add_argument("--tracker", choices=TRACKER_NAMES, default=None,
                   help="tracker (default: sglatrack with --checkpoint; nano with --nano-models; else sglatrack "
                        "with the project's weights; else the best classical tracker)")
    g.add_argument("--checkpoint", metavar="CKPT",
                   help="SGLATrack weights file (official {'net': ...} format; default: the project's weights, "
                        f"{SHIPPED_WEIGHTS_SUMMARY})")
    g.add_argument("--nano-models", metavar="DIR",
                   help="folder with NanoTrack's nanotrack_backbone_sim.onnx and nanotrack_head_sim.onnx (for "
                        "--tracker nano; not shipped)")
    g.add_argument("--variant", default=_DEFAULTS.variant, choices=VARIANT_NAMES,
                   help=f"SGLATrack variant (default {_DEFAULTS.variant}; the project's weights are deit)")
    g.add_argument("--mode", default=_DEFAULTS.mode, choices=INFERENCE_MODES,
                   help=f"SGLATrack inference mode (default {_DEFAULTS.mode}: block 6 + the selection module)")
    g.add_argument("--fixed-block", type=int, default=_DEFAULTS.fixed_block, metavar="N",
                   help=f"SGLATrack --mode fixed: the one later block run (6..11, default {_DEFAULTS.fixed_block})")
    g.add_argument("--saturation-threshold", type=float, default=_DEFAULTS.saturation_threshold, metavar="MU",
                   help="SGLATrack --mode adaptive: cosine-similarity threshold (0..1, default "
                        f"{_DEFAULTS.saturation_threshold})")
    g.add_argument("--device", default=_DEFAULTS.device, help="SGLATrack device: cpu (default) or cuda")
    g.add_argument("--backend", default=_DEFAULTS.backend, choices=BACKEND_NAMES,
                   help="SGLATrack inference backend (default auto: the fastest this machine runs for the mode; "
                        "eager = the bit-exact float32 reference; see docs/tracker.md)")
    g.add_argument("--template-update", type=int, default=template_update, metavar="N",
                   help="SGLATrack: refresh the template from the tracked box every N frames whose score is at "
                        f"least --template-update-score (default {template_update}; 0 = the official fixed "
                        "first-frame template)")
    g.add_argument("--template-update-score", type=float, default=_DEFAULTS.template_update_min_score,
                   metavar="S", help="SGLATrack --template-update: the score a frame needs to give the template "
                                     f"(default {_DEFAULTS.template_update_min_score})")
    g.add_argument("--threads", type=int, metavar="N",
                   help="CPU threads of the OpenVINO / ONNX Runtime backends (default: torch's, i.e. all cores "
                        "or OMP_NUM_THREADS)")


def tracker_spec(args: argparse.Namespace) -> TrackerSpec:
    """The tracker the options name (:func:`tracker.spec.choose_tracker` takes the defaults). Raises
    :class:`tracker.errors.TrackerError` (the command line prints it, exit 2) for inconsistent options."""
    config = SGLATrackConfig(variant=args.variant, mode=args.mode, fixed_block=args.fixed_block,
                             saturation_threshold=args.saturation_threshold, device=args.device,
                             backend=args.backend, threads=args.threads,
                             template_update_interval=args.template_update,
                             template_update_min_score=args.template_update_score)
    return choose_tracker(args.tracker, args.checkpoint, args.nano_models, config)
