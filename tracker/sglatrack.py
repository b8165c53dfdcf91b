"""The SGLATrack tracker: crop -> network -> Hann-windowed peak -> box, as the official tracker class.

Frames are H x W x 3 uint8 **RGB**; boxes ``(x, y, w, h)`` in image pixels (top-left + size).
"""
from __future__ import annotations

import os
import time
from typing import Optional, Sequence

import numpy as np
import torch

from tracker.checkpoint import load_into
from tracker.errors import TrackerError
from tracker.interface import BoxXYWH, Tracker, TrackResult, validate_box, validate_frame
from tracker.inference import BackendOptions, create_backend, decode_maps
from tracker.inference.base import MAP_SCORE
from tracker.models import SGLATrack, build_sglatrack
from tracker.postprocessing import clip_box, map_box_back
from tracker.preprocessing import CropBuffer, sample_target
from tracker.sglatrack_config import SGLATrackConfig

__all__ = ["SGLATrackConfig", "SGLATrackTracker", "resolve_device"]


def resolve_device(name: str) -> torch.device:
    """``cpu`` or an available CUDA device; a clear error if CUDA is asked for but absent."""
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise TrackerError(f"unknown device {name!r} (use 'cpu' or 'cuda')") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise TrackerError(f"device {name!r} requested but CUDA is not available on this machine")
    if dev.type not in ("cpu", "cuda"):
        raise TrackerError(f"unsupported device {name!r} (use 'cpu' or 'cuda')")
    return dev


class SGLATrackTracker(Tracker):
    """SGLATrack behind the project's :class:`Tracker` interface."""

    name = "sglatrack"

    def __init__(self, network: SGLATrack, config: Optional[SGLATrackConfig] = None) -> None:
        self.config = config or SGLATrackConfig(variant=network.cfg.name)
        self.config.validate()
        self.device = resolve_device(self.config.device)
        self.network = network
        c = self.config
        self.backend = create_backend(c.backend, network, BackendOptions(
            mode=c.mode, saturation_threshold=c.saturation_threshold, fixed_block=c.fixed_block,
            use_hann_window=c.use_hann_window, fused_attn=c.fused_attn, threads=c.threads),
            self.device)
        vc = network.cfg
        self._vc = vc
        self._search_buf = CropBuffer(vc.search_size_px)
        self._initialized = False
        self.state: Optional[BoxXYWH] = None
        self._frames_since_template = 0

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str], config: Optional[SGLATrackConfig] = None) -> "SGLATrackTracker":
        """Build the configured variant and load ``path`` (official container) strictly."""
        config = config or SGLATrackConfig()
        config.validate()
        network = build_sglatrack(config.variant, fused_attn=config.fused_attn)
        load_into(network, path, variant=config.variant)
        return cls(network, config)

    def _maybe_update_template(self, frame: np.ndarray, box: BoxXYWH, score: float) -> None:
        """``template_update_interval``: every that many frames, a frame scoring at least
        ``template_update_min_score`` gives the template (cropped around its box as the first one was)."""
        interval = self.config.template_update_interval
        if interval <= 0:
            return
        self._frames_since_template += 1
        if self._frames_since_template >= interval and score >= self.config.template_update_min_score:
            crop = sample_target(frame, box, self._vc.template_factor, self._vc.template_size_px)
            self.backend.set_template(crop.image)
            self._frames_since_template = 0

    def initialize(self, frame: np.ndarray, box_xywh: Sequence[float]) -> None:
        frame = validate_frame(frame)
        box = validate_box(box_xywh, frame.shape, "init box")
        crop = sample_target(frame, box, self._vc.template_factor, self._vc.template_size_px)
        self.backend.set_template(crop.image)
        self._initialized = True
        self.state = box
        self._frames_since_template = 0

    def track(self, frame: np.ndarray, prior_box: Optional[Sequence[float]] = None) -> TrackResult:
        self._require_initialized(self._initialized)
        t0 = time.perf_counter()
        frame = validate_frame(frame)
        H, W = frame.shape[:2]
        prior_used = prior_box is not None
        state = validate_box(prior_box, frame.shape, "prior_box") if prior_used else self.state
        vc = self._vc
        crop = sample_target(frame, state, vc.search_factor, vc.search_size_px, out=self._search_buf)
        t1 = time.perf_counter()
        out = self.backend.run(crop.image)
        t2 = time.perf_counter()
        (cx, cy, w, h), score, _ = decode_maps(out.maps)
        # Official: the crop-normalised box (float32) * search size / resize factor, in float32.
        scale = np.float32(vc.search_size_px)
        rf = np.float32(crop.resize_factor)
        pred = [float(np.float32(v) * scale / rf) for v in (cx, cy, w, h)]
        new_state = clip_box(map_box_back(pred, state, crop.resize_factor, vc.search_size_px), H, W,
                             margin=self.config.clip_margin_px)
        self.state = new_state
        self._maybe_update_template(frame, new_state, score)
        t3 = time.perf_counter()
        return TrackResult(
            box_xywh=new_state, score=score, selected_block=out.selected_block, blocks_run=out.blocks_run,
            latency_ms={"preprocess": (t1 - t0) * 1e3, "network": (t2 - t1) * 1e3,
                        "postprocess": (t3 - t2) * 1e3, "total": (t3 - t0) * 1e3},
            prior_used=prior_used, raw_score=float(out.maps[MAP_SCORE].max()),
        )
