"""Training losses of SGLATrack (official actor): GIoU + L1 on boxes, CenterNet focal loss on the score map,
and the layer-wise similarity loss on the selection module.

Box conventions: predictions ``[cx, cy, w, h]`` and ground truth ``[x, y, w, h]`` (top-left + size), both
normalised to the search crop (0..1). The score map is 16 x 16.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

#: Official loss weights.
GIOU_WEIGHT, L1_WEIGHT, FOCAL_WEIGHT, SIMILARITY_WEIGHT = 2.0, 5.0, 1.0, 0.2


def box_cxcywh_to_xyxy(b: torch.Tensor) -> torch.Tensor:
    cx, cy, w, h = b.unbind(-1)
    return torch.stack([cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h], dim=-1)


def box_xywh_to_xyxy(b: torch.Tensor) -> torch.Tensor:
    x, y, w, h = b.unbind(-1)
    return torch.stack([x, y, x + w, y + h], dim=-1)


def box_iou(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Element-wise IoU and union of two (N, 4) xyxy box sets."""
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    lt = torch.max(a[:, :2], b[:, :2])
    rb = torch.min(a[:, 2:], b[:, 2:])
    wh = (rb - lt).clamp(min=0)
    inter = wh[:, 0] * wh[:, 1]
    union = area_a + area_b - inter
    return inter / union, union


def generalized_box_iou(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Element-wise GIoU and IoU of (N, 4) xyxy boxes; raises ``ValueError`` on degenerate boxes
    (x2 < x1), like the official code's assertion."""
    if not bool((a[:, 2:] >= a[:, :2]).all()) or not bool((b[:, 2:] >= b[:, :2]).all()):
        raise ValueError("degenerate box (x2 < x1 or y2 < y1)")
    iou, union = box_iou(a, b)
    lt = torch.min(a[:, :2], b[:, :2])
    rb = torch.max(a[:, 2:], b[:, 2:])
    wh = (rb - lt).clamp(min=0)
    area = wh[:, 0] * wh[:, 1]
    return iou - (area - union) / area, iou


def gaussian_radius(w: float, h: float, min_overlap: float = 0.7) -> float:
    """CornerNet/CenterNet Gaussian radius (in heatmap cells) for a box of ``w`` x ``h`` cells, exactly as the
    widely used CenterNet code computes it (three quadratic cases, each root taken as ``(b + sqrt)/2``)."""
    a1, b1, c1 = 1.0, h + w, w * h * (1 - min_overlap) / (1 + min_overlap)
    r1 = (b1 + np.sqrt(b1**2 - 4 * a1 * c1)) / 2
    a2, b2, c2 = 4.0, 2 * (h + w), (1 - min_overlap) * w * h
    r2 = (b2 + np.sqrt(b2**2 - 4 * a2 * c2)) / 2
    a3, b3, c3 = 4 * min_overlap, -2 * min_overlap * (h + w), (min_overlap - 1) * w * h
    r3 = (b3 + np.sqrt(b3**2 - 4 * a3 * c3)) / 2
    return float(min(r1, r2, r3))


def gaussian_heatmap(boxes_xywh: torch.Tensor, feat_sz: int = 16, min_overlap: float = 0.7) -> torch.Tensor:
    """Target heatmap (B, 1, feat_sz, feat_sz) for normalised ``[x, y, w, h]`` boxes (B, 4).

    Centre cell = ``round((x + w/2) * feat_sz)``; Gaussian with integer radius ``r`` (CornerNet, min overlap
    0.7, clamped at 0) and sigma ``(2r + 1) / 6``; values below ``eps * max`` zeroed.
    """
    boxes = boxes_xywh.detach().float().cpu()
    out = torch.zeros(boxes.shape[0], 1, feat_sz, feat_sz)
    b = boxes * feat_sz
    wh = b[:, 2:]
    centers = (b[:, :2] + wh / 2).round()
    for i in range(boxes.shape[0]):
        w_i, h_i = float(wh[i, 0]), float(wh[i, 1])
        r = int(max(torch.tensor(gaussian_radius(w_i, h_i, min_overlap), dtype=torch.float32).item(), 0.0))
        diameter = 2 * r + 1
        sigma = diameter / 6
        yy, xx = np.ogrid[-r:r + 1, -r:r + 1]
        g = np.exp(-(xx * xx + yy * yy) / (2 * sigma * sigma))
        g[g < np.finfo(g.dtype).eps * g.max()] = 0
        g_t = torch.tensor(g, dtype=torch.float32)
        x, y = int(centers[i, 0]), int(centers[i, 1])
        left, right = min(x, r), min(feat_sz - x, r + 1)
        top, bottom = min(y, r), min(feat_sz - y, r + 1)
        fmap = out[i, 0]
        region = fmap[y - top:y + bottom, x - left:x + right]
        patch = g_t[r - top:r + bottom, r - left:r + right]
        if min(patch.shape) > 0 and min(region.shape) > 0:
            fmap[y - top:y + bottom, x - left:x + right] = torch.max(region, patch)
    return out.to(boxes_xywh.device)


def focal_loss(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """CenterNet focal loss (alpha 2, beta 4), normalised by the number of cells equal to 1."""
    pos = gt.eq(1).float()
    neg = gt.lt(1).float()
    neg_weights = torch.pow(1 - gt, 4)
    pos_loss = (torch.log(pred) * torch.pow(1 - pred, 2) * pos).sum()
    neg_loss = (torch.log(1 - pred) * torch.pow(pred, 2) * neg_weights * neg).sum()
    num_pos = pos.sum()
    if num_pos == 0:
        return -neg_loss
    return -(pos_loss + neg_loss) / num_pos


def similarity_target(cos_tensor: torch.Tensor) -> torch.Tensor:
    """One-hot of ``argmax(cos_tensor)`` over the candidate blocks: the official selection target."""
    return F.one_hot(torch.argmax(cos_tensor, dim=1), cos_tensor.shape[1]).to(cos_tensor.dtype)


@dataclass
class LossTerms:
    """Loss values of one training step (``total`` carries the gradient; the others are detached)."""

    total: torch.Tensor
    giou: torch.Tensor
    l1: torch.Tensor
    focal: torch.Tensor
    similarity: torch.Tensor
    mean_iou: torch.Tensor


SIMILARITY_LOSSES: tuple[str, ...] = ("l1", "ce", "soft_ce")


def similarity_loss(pro: torch.Tensor, cos_tensor: torch.Tensor, kind: str = "l1",
                    temperature: float = 0.002) -> torch.Tensor:
    """Loss of the selection module against the one-hot of the most similar block.

    ``l1`` (official): ``mean |pro - onehot|`` on the independent sigmoid outputs. ``ce``: cross-entropy of the
    softmax over the candidates' logits (``logit(pro)``) with the target block; unlike L1, whose optimum per
    output is the *median* target (0 for every block that wins less than half the time, so the argmax over
    near-zero outputs becomes arbitrary and collapses), it keeps the per-sample ranking of the blocks.
    ``soft_ce``: cross-entropy against ``softmax(cos / temperature)`` instead of the one-hot: the layer-wise
    similarities of one sample differ by about 0.001-0.01, so the one-hot throws away how close the runners-up
    are; the soft target keeps the per-sample ranking and its margins (``temperature`` in cosine units).
    """
    if kind == "l1":
        return torch.mean(torch.abs(pro - similarity_target(cos_tensor)))
    if kind == "ce":
        logits = torch.logit(pro.clamp(1e-6, 1 - 1e-6))
        return F.cross_entropy(logits, torch.argmax(cos_tensor, dim=1))
    if kind == "soft_ce":
        if not temperature > 0:
            raise ValueError(f"similarity temperature must be > 0, got {temperature}")
        logits = torch.logit(pro.clamp(1e-6, 1 - 1e-6))
        return F.cross_entropy(logits, F.softmax(cos_tensor.float() / temperature, dim=1))
    raise ValueError(f"similarity loss must be one of {SIMILARITY_LOSSES}, got {kind!r}")


def sglatrack_loss(
    pred_boxes: torch.Tensor,
    score_map: torch.Tensor,
    gt_boxes_xywh: torch.Tensor,
    pro: torch.Tensor,
    cos_tensor: torch.Tensor,
    gt_heatmap: torch.Tensor | None = None,
    similarity_kind: str = "l1",
    similarity_temperature: float = 0.002,
) -> LossTerms:
    """The official SGLATrack objective: ``2 GIoU + 5 L1 + 1 focal + 0.2 |pro - onehot(argmax cos)|``.

    Args:
        pred_boxes: (B, 1, 4) or (B, 4) predicted ``[cx, cy, w, h]`` (normalised).
        score_map: (B, 1, 16, 16) predicted centre score in (0, 1).
        gt_boxes_xywh: (B, 4) ground truth ``[x, y, w, h]`` normalised to the search crop.
        pro: (B, K) selection-module sigmoid outputs; cos_tensor: (B, K) similarity scores.
        similarity_kind: ``l1`` (official), ``ce`` or ``soft_ce`` (see :func:`similarity_loss`).
        similarity_temperature: ``soft_ce`` only: softmax temperature on the cosine scores.
        gt_heatmap: optional precomputed (B, 1, 16, 16) target (default: :func:`gaussian_heatmap`).
    """
    if gt_heatmap is None:
        gt_heatmap = gaussian_heatmap(gt_boxes_xywh, score_map.shape[-1]).to(score_map.device)
    pred = box_cxcywh_to_xyxy(pred_boxes.reshape(-1, 4))
    gt = box_xywh_to_xyxy(gt_boxes_xywh.reshape(-1, 4)).clamp(min=0.0, max=1.0)
    try:
        giou, iou = generalized_box_iou(pred, gt)
        giou_loss = (1 - giou).mean()
    except ValueError:
        giou_loss = torch.tensor(0.0, device=pred.device)
        iou = torch.tensor(0.0, device=pred.device)
    l1 = F.l1_loss(pred, gt)
    focal = focal_loss(score_map, gt_heatmap)
    sim = similarity_loss(pro, cos_tensor, similarity_kind, similarity_temperature)
    total = GIOU_WEIGHT * giou_loss + L1_WEIGHT * l1 + FOCAL_WEIGHT * focal + SIMILARITY_WEIGHT * sim
    return LossTerms(total=total, giou=giou_loss.detach(), l1=l1.detach(), focal=focal.detach(),
                     similarity=sim.detach(), mean_iou=iou.detach().mean())
