"""The reference backend: the unmodified :class:`tracker.models.SGLATrack` in eager torch fp32.

Bit-identical to the official implementation (golden vectors) with ``fused_attn=False``; runs every mode and
every variant. The template crop is normalised once per target.
"""
from __future__ import annotations

import numpy as np
import torch

from tracker.inference.base import BackendOptions, BackendOutput, InferenceBackend
from tracker.models import SGLATrack
from tracker.preprocessing import Normalizer, hann_window


class EagerBackend(InferenceBackend):
    """Eager torch float32 on ``device`` (the reference every other backend is checked against)."""

    name = "eager"
    precision = "fp32"
    modes = ("direct", "adaptive", "fixed", "full")

    def __init__(self, network: SGLATrack, options: BackendOptions, device: torch.device) -> None:
        self.options = options
        self.device = device
        self.network = network.to(device).eval()
        self.network.backbone.set_fused_attn(options.fused_attn)
        self._normalize = Normalizer(device)
        self.window = hann_window(network.cfg.search_grid, device)
        self.template: torch.Tensor | None = None

    def set_template(self, template_crop_u8: np.ndarray) -> None:
        self.template = self._normalize(template_crop_u8)

    @torch.inference_mode()
    def run(self, search_crop_u8: np.ndarray) -> BackendOutput:
        o = self.options
        out = self.network(self.template, self._normalize(search_crop_u8), mode=o.mode,
                           saturation_threshold=o.saturation_threshold, fixed_block=o.fixed_block)
        windowed = out.score_map * self.window if o.use_hann_window else out.score_map
        maps = torch.cat([windowed, out.score_map, out.offset_map, out.size_map], dim=1)[0]
        bb = out.backbone
        sel = None if bb.selected_block is None else int(bb.selected_block[0])
        return BackendOutput(maps=maps.float().cpu().numpy(), selected_block=sel, blocks_run=tuple(bb.blocks_run))

    def describe(self) -> str:
        attn = "fused attention" if self.options.fused_attn else "explicit attention"
        return f"eager torch fp32 on {self.device} ({attn})"
