"""The SGLATrack network: backbone + centre head, with the official ``backbone.*`` / ``box_head.*`` layout."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
from torch import nn

from tracker.models.backbone import INFERENCE_MODES, BackboneOutput, SGLATrackBackbone
from tracker.models.head import CenterHead
from tracker.models.variants import VariantConfig, get_variant

__all__ = ["SGLATrack", "NetworkOutput", "build_sglatrack", "INFERENCE_MODES"]


@dataclass
class NetworkOutput:
    """Network outputs for one batch (all tensors on the model's device).

    ``score_map`` (B,1,16,16) and ``size_map`` (B,2,16,16) are in (0,1); ``offset_map`` (B,2,16,16) is raw
    (cells); ``pred_boxes`` (B,1,4) is the decode of the *raw* score map as ``[cx, cy, w, h]`` normalised
    to the search crop; ``backbone`` carries the selection details (blocks run, chosen block, ``pro``).
    """

    score_map: torch.Tensor
    size_map: torch.Tensor
    offset_map: torch.Tensor
    pred_boxes: torch.Tensor
    backbone: BackboneOutput


class SGLATrack(nn.Module):
    """SGLATrack: one-stream tiny ViT with similarity-guided layer adaptation and a centre head."""

    def __init__(self, cfg: VariantConfig, drop_path_rate: float = 0.0, fused_attn: bool = False) -> None:
        super().__init__()
        self.cfg = cfg
        self.backbone = SGLATrackBackbone(cfg, drop_path_rate=drop_path_rate, fused_attn=fused_attn)
        self.box_head = CenterHead(cfg.embed_dim, cfg.head_channels, feat_sz=cfg.search_grid)

    def forward(
        self,
        template: torch.Tensor,
        search: torch.Tensor,
        mode: str = "direct",
        saturation_threshold: float = 0.92,
        fixed_block: Optional[int] = None,
    ) -> NetworkOutput:
        """``template`` (B,3,128,128) and ``search`` (B,3,256,256): normalised float32 crops (see
        :func:`tracker.preprocessing.normalize`). ``mode`` is one of :data:`INFERENCE_MODES`."""
        out = self.backbone(template, search, mode=mode, saturation_threshold=saturation_threshold,
                            fixed_block=fixed_block)
        n_x = self.cfg.search_grid**2
        search_tokens = out.tokens[:, -n_x:]
        b, _, c = search_tokens.shape
        feat = search_tokens.permute(0, 2, 1).contiguous().view(b, c, self.cfg.search_grid, self.cfg.search_grid)
        score, size, offset = self.box_head(feat)
        boxes, _, _ = self.box_head.decode(score, size, offset)
        return NetworkOutput(score_map=score, size_map=size, offset_map=offset, pred_boxes=boxes.view(b, 1, 4),
                             backbone=out)


def build_sglatrack(variant: str = "deit", drop_path_rate: float = 0.0, fused_attn: bool = False) -> SGLATrack:
    """Build an SGLATrack network with random weights (load a checkpoint with :mod:`tracker.checkpoint`)."""
    return SGLATrack(get_variant(variant), drop_path_rate=drop_path_rate, fused_attn=fused_attn)
