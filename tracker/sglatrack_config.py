"""Options of the SGLATrack tracker (:class:`tracker.sglatrack.SGLATrackTracker`), in a module without torch.

The defaults here are the project's one source of SGLATrack's defaults (mode ``direct``, saturation
threshold 0.92, ...): the command-line options (:mod:`app.commands.tracker_options`) take theirs from here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from tracker.errors import TrackerError
from tracker.names import BACKEND_NAMES, INFERENCE_MODES, VARIANT_NAMES


@dataclass(frozen=True)
class SGLATrackConfig:
    """Options of :class:`SGLATrackTracker`.

    Attributes:
        variant: ``deit`` (default, SGLATrack-DeiT*), ``vit`` or ``eva``.
        mode: inference mode, one of ``direct`` (default: l* = 6 + selection module), ``adaptive``,
            ``fixed``, ``full`` (see :class:`tracker.models.backbone.SGLATrackBackbone`).
        saturation_threshold: ``adaptive`` mode's cosine-similarity threshold mu (0..1).
        fixed_block: ``fixed`` mode's single later block (0-based, 6..11).
        use_hann_window: multiply the score map by the cosine window before taking the peak (official: on).
        clip_margin_px: ``clip_box`` margin in pixels (official: 10).
        device: ``cpu`` (default) or ``cuda`` / ``cuda:N`` (only when asked and present).
        fused_attn: ``eager`` backend only: fused scaled-dot-product attention (differs from the official
            explicit path by ~1e-6 in features and ~1e-4 px in boxes).
        backend: inference backend (:data:`tracker.names.BACKEND_NAMES`): ``auto`` (default: the fastest
            this machine runs for the mode, see :mod:`tracker.inference.registry`), ``eager`` (the bit-exact
            float32 reference), ``torch-fp32``, ``torch-bf16``, ``openvino``, ``openvino-fp32``,
            ``onnxruntime``, ``cuda-fp16``.
        threads: CPU threads of the OpenVINO / ONNX Runtime backends (default: torch's thread count).
        template_update_interval: refresh the template from the tracked box every this many frames when the
            frame's score is at least ``template_update_min_score`` (0: never; the official tracker keeps the
            first frame's template). A car that turns shows another side within a second; a fixed template
            stops matching it.
        template_update_min_score: the score a frame needs for its box to become the template (0..1).
    """

    variant: str = "deit"
    mode: str = "direct"
    saturation_threshold: float = 0.92
    fixed_block: int = 6
    use_hann_window: bool = True
    clip_margin_px: float = 10.0
    device: str = "cpu"
    fused_attn: bool = False
    backend: str = "auto"
    threads: Optional[int] = None
    template_update_interval: int = 0
    template_update_min_score: float = 0.7

    def validate(self) -> None:
        """Raise :class:`TrackerError` naming the first invalid field and value."""
        if self.variant not in VARIANT_NAMES:
            raise TrackerError(f"unknown SGLATrack variant {self.variant!r}; choose one of: {', '.join(VARIANT_NAMES)}")
        if self.mode not in INFERENCE_MODES:
            raise TrackerError(f"unknown inference mode {self.mode!r}; choose one of: {', '.join(INFERENCE_MODES)}")
        if not 0.0 < self.saturation_threshold < 1.0:
            raise TrackerError(f"saturation_threshold must be in (0, 1), got {self.saturation_threshold}")
        if not 6 <= self.fixed_block <= 11:
            raise TrackerError(f"fixed_block must be one of the later blocks 6..11, got {self.fixed_block}")
        if self.backend not in BACKEND_NAMES:
            raise TrackerError(f"unknown inference backend {self.backend!r}; choose one of: {', '.join(BACKEND_NAMES)}")
        if not (isinstance(self.template_update_interval, int) and 0 <= self.template_update_interval <= 10_000):
            raise TrackerError(f"template_update_interval must be a frame count 0..10000, got "
                               f"{self.template_update_interval!r}")
        if not 0.0 < self.template_update_min_score <= 1.0:
            raise TrackerError(f"template_update_min_score must be in (0, 1], got {self.template_update_min_score}")
        if self.threads is not None and not self.threads >= 1:
            raise TrackerError(f"threads must be at least 1, got {self.threads}")
