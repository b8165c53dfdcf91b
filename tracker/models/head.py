"""Centre head (OSTrack/SGLATrack ``CENTER`` head) and its box decoding.

Three branches over the search feature map (C x 16 x 16): centre score (1 ch), sub-cell offset (2 ch: dx,
dy in cells) and size (2 ch: w, h normalised to the search crop). Each branch is four
``conv3x3 -> BatchNorm -> ReLU`` stages (C -> 256 -> 128 -> 64 -> 32) and a 1x1 conv. State-dict keys
``conv{1..4}_{ctr,offset,size}.{0,1}`` and ``conv5_{ctr,offset,size}`` as in the official checkpoint.
"""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

_BRANCHES = (("ctr", 1), ("offset", 2), ("size", 2))


def _conv_bn_relu(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, kernel_size=3, padding=1, bias=True), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True))


class CenterHead(nn.Module):
    """Centre-based box head on a ``feat_sz`` x ``feat_sz`` search feature map."""

    def __init__(self, in_channels: int, channels: Sequence[int] = (256, 128, 64, 32), feat_sz: int = 16) -> None:
        super().__init__()
        self.feat_sz = feat_sz
        widths = [in_channels, *channels]
        for name, out in _BRANCHES:
            for i in range(len(channels)):
                setattr(self, f"conv{i + 1}_{name}", _conv_bn_relu(widths[i], widths[i + 1]))
            setattr(self, f"conv{len(channels) + 1}_{name}", nn.Conv2d(widths[-1], out, kernel_size=1))
        self._n = len(channels) + 1
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.xavier_uniform_(m.weight)

    def _branch(self, name: str, x: torch.Tensor) -> torch.Tensor:
        for i in range(1, self._n + 1):
            x = getattr(self, f"conv{i}_{name}")(x)
        return x

    def forward(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``feat``: (B, C, 16, 16). Returns ``score_map`` (B,1,16,16), ``size_map`` (B,2,16,16) both
        ``clamp(sigmoid, 1e-4, 1-1e-4)``, and the raw ``offset_map`` (B,2,16,16)."""
        score = torch.clamp(torch.sigmoid(self._branch("ctr", feat)), min=1e-4, max=1 - 1e-4)
        offset = self._branch("offset", feat)
        size = torch.clamp(torch.sigmoid(self._branch("size", feat)), min=1e-4, max=1 - 1e-4)
        return score, size, offset

    def decode(
        self, score_map: torch.Tensor, size_map: torch.Tensor, offset_map: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Official ``cal_bbox``: box at the peak of ``score_map`` (first index on ties).

        Returns ``(boxes, peak_score, peak_index)``: boxes (B, 4) as ``[cx, cy, w, h]`` normalised to the
        search crop (0..1), the peak value (B,) and its flat index (B,) in the 16 x 16 map. Size and offset
        are read at the peak of the (possibly windowed) score map given.
        """
        n = self.feat_sz
        peak, idx = torch.max(score_map.flatten(1), dim=1, keepdim=True)
        idx_y = torch.div(idx, n, rounding_mode="floor")
        idx_x = idx % n
        gather_idx = idx.unsqueeze(1).expand(idx.shape[0], 2, 1)
        size = size_map.flatten(2).gather(dim=2, index=gather_idx).squeeze(-1)
        offset = offset_map.flatten(2).gather(dim=2, index=gather_idx).squeeze(-1)
        boxes = torch.cat([(idx_x.to(torch.float) + offset[:, :1]) / n,
                           (idx_y.to(torch.float) + offset[:, 1:]) / n, size], dim=1)
        return boxes, peak.squeeze(1), idx.squeeze(1)
