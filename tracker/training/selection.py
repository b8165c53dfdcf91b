"""Fitting the selection module so that its choice follows each sample (the paper's per-frame layer adaptation).

Trained jointly with the official L1 loss, the selection module collapses onto one block (the L1 optimum of each
independent sigmoid is the median of its target, 0 for every block that wins less than half the time; see the
model card). This stage fixes that after the network is trained: the backbone and head are frozen, every
candidate block ``l* .. depth-1`` is run on the block-``l*`` features of a set of training pairs, and the
selection MLP alone is fitted with a cross-entropy against a per-sample target:

* ``similarity`` (the paper's target): ``softmax(cos / temperature)`` of the layer-wise similarity, cosine over
  the token axis between the block-``l*`` output and each candidate block applied to it (``paper`` target);
* ``accuracy``: ``softmax(IoU / temperature)`` of each candidate's decoded box with the ground truth, i.e. the
  block that tracks this sample best (an oracle the MLP learns to predict; not in the paper).

The features are computed once (the frozen network is run ``1 + K`` blocks per pair), so the fit itself takes
seconds. :func:`fit_selection` reports, on held-out pairs, how often each block is chosen, the agreement with the
target, and the mean IoU of the chosen block against every fixed block and the oracle.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from tracker.losses import box_cxcywh_to_xyxy, box_iou, box_xywh_to_xyxy
from tracker.models import SGLATrack
from tracker.training.data import PairSampler

SELECTION_TARGETS = ("similarity", "accuracy")


@dataclass(frozen=True)
class SelectionFitConfig:
    """The selection-fit stage.

    Attributes:
        pairs: training pairs whose candidate features are computed (the last ``holdout`` fraction is held out).
        holdout: fraction of the pairs kept out of the fit for the report.
        target: ``similarity`` (paper) or ``accuracy`` (see the module docstring).
        temperature: softmax temperature of the target, in the target's units (cosine or IoU).
        epochs: passes of the MLP fit over the pairs; batch_size, lr: Adam on the MLP only.
        seed: pair sampling seed.
    """

    pairs: int = 512
    holdout: float = 0.25
    target: str = "similarity"
    temperature: float = 0.002
    epochs: int = 200
    batch_size: int = 64
    lr: float = 1e-3
    seed: int = 11

    def problems(self, prefix: str = "") -> list[str]:
        p = []
        if self.pairs < 8:
            p.append(f"{prefix}pairs: must be >= 8, got {self.pairs}")
        if not 0.0 < self.holdout < 1.0:
            p.append(f"{prefix}holdout: must be in (0, 1), got {self.holdout}")
        if self.target not in SELECTION_TARGETS:
            p.append(f"{prefix}target: must be one of {SELECTION_TARGETS}, got {self.target!r}")
        if not 0.0 < self.temperature <= 1.0:
            p.append(f"{prefix}temperature: must be in (0, 1], got {self.temperature}")
        for k in ("epochs", "batch_size"):
            if getattr(self, k) < 1:
                p.append(f"{prefix}{k}: must be >= 1, got {getattr(self, k)}")
        if not 0.0 < self.lr < 1.0:
            p.append(f"{prefix}lr: must be in (0, 1), got {self.lr}")
        return p


@dataclass
class CandidateFeatures:
    """Per pair: the selection MLP's input (N, tokens), and per candidate block (N, K) the layer-wise similarity
    and the IoU of the decoded box with the ground truth."""

    mlp_in: torch.Tensor
    cos: torch.Tensor
    iou: torch.Tensor


@torch.no_grad()
def candidate_features(model: SGLATrack, template: torch.Tensor, search: torch.Tensor,
                       boxes_xywh: torch.Tensor) -> CandidateFeatures:
    """Run blocks ``0..l*-1`` once and every candidate block on their output (eval mode, no gradients)."""
    model.eval()
    bb = model.backbone
    x = bb.embed(template, search)
    rope = bb._rope()
    for i in range(bb.cfg.selection_layer):
        x = bb._run(i, x, rope)
    mlp_in = x[:, :, 0].clone()
    gt = box_xywh_to_xyxy(boxes_xywh).clamp(0, 1)
    n_x = model.cfg.search_grid ** 2
    cos_cols, iou_cols = [], []
    for k in bb.cfg.candidate_blocks:
        xk = bb._run(k, x, rope)
        cos_cols.append(F.cosine_similarity(x, xk, dim=1).mean(dim=1))
        tokens = bb.norm(xk)[:, -n_x:]
        b, _, c = tokens.shape
        feat = tokens.permute(0, 2, 1).contiguous().view(b, c, model.cfg.search_grid, model.cfg.search_grid)
        score, size, offset = model.box_head(feat)
        pred, _, _ = model.box_head.decode(score, size, offset)
        iou, _ = box_iou(box_cxcywh_to_xyxy(pred.view(b, 4).float()), gt)
        iou_cols.append(iou)
    return CandidateFeatures(mlp_in.float(), torch.stack(cos_cols, 1).float(), torch.stack(iou_cols, 1).float())


def collect_features(model: SGLATrack, sampler: PairSampler, pairs: int, seed: int,
                     chunk: int = 16) -> CandidateFeatures:
    """:func:`candidate_features` over ``pairs`` pairs drawn from ``sampler`` in chunks."""
    parts = []
    for start in range(0, pairs, chunk):
        n = min(chunk, pairs - start)
        batch = sampler.batch(n, (seed, 0, start, 0))
        parts.append(candidate_features(model, batch.template, batch.search, batch.boxes))
    return CandidateFeatures(*(torch.cat([getattr(p, f) for p in parts]) for f in ("mlp_in", "cos", "iou")))


@dataclass
class SelectionFitReport:
    """Held-out result of a fit (blocks are absolute indices, e.g. 6..11)."""

    target: str
    train_pairs: int
    heldout_pairs: int
    chosen_blocks: dict[int, float]
    target_blocks: dict[int, float]
    agreement: float
    mean_iou_chosen: float
    mean_iou_fixed: dict[int, float]
    mean_iou_oracle: float
    chosen_blocks_before: dict[int, float]
    mean_iou_before: float
    loss: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {k: (v if not isinstance(v, dict) else {str(a): b for a, b in v.items()})
                for k, v in self.__dict__.items()}


def _target(f: CandidateFeatures, cfg: SelectionFitConfig) -> torch.Tensor:
    score = f.cos if cfg.target == "similarity" else f.iou
    return F.softmax(score / cfg.temperature, dim=1)


def _histogram(idx: torch.Tensor, blocks: tuple[int, ...]) -> dict[int, float]:
    counts = torch.bincount(idx, minlength=len(blocks)).float()
    return {b: float(c / max(1, len(idx))) for b, c in zip(blocks, counts)}


def fit_selection(model: SGLATrack, features: CandidateFeatures, cfg: SelectionFitConfig) -> SelectionFitReport:
    """Fit ``model.backbone.MLP`` (in place) to the per-sample target on the first pairs; report on the rest."""
    problems = cfg.problems()
    if problems:
        raise ValueError("selection fit: " + "; ".join(problems))
    blocks = tuple(model.backbone.cfg.candidate_blocks)
    n = features.mlp_in.shape[0]
    n_hold = max(1, int(round(n * cfg.holdout)))
    n_fit = n - n_hold
    if n_fit < 1:
        raise ValueError(f"selection fit: {n} pairs leave none to fit on")
    target = _target(features, cfg)
    mlp = model.backbone.MLP
    hold_x = features.mlp_in[n_fit:]
    with torch.no_grad():
        before = mlp(hold_x).argmax(1)
    # Early stopping on a fifth of the fit pairs: the MLP (tokens x hidden weights) memorises a few hundred
    # pairs easily; the state with the lowest loss on the stopping pairs is kept.
    n_stop = max(1, n_fit // 5) if n_fit >= 10 else 0
    n_train = n_fit - n_stop
    opt = torch.optim.AdamW(mlp.parameters(), lr=cfg.lr, weight_decay=1e-2)
    gen = torch.Generator().manual_seed(cfg.seed)
    losses = []
    best_state, best_loss = None, float("inf")

    def ce(rows: slice | torch.Tensor) -> torch.Tensor:
        logits = torch.logit(mlp(features.mlp_in[rows]).clamp(1e-6, 1 - 1e-6))
        return F.cross_entropy(logits, target[rows])

    for _ in range(cfg.epochs):
        mlp.train()
        perm = torch.randperm(n_train, generator=gen)
        total = 0.0
        for s in range(0, n_train, cfg.batch_size):
            idx = perm[s:s + cfg.batch_size]
            loss = ce(idx)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / n_train)
        if n_stop:
            mlp.eval()
            with torch.no_grad():
                stop_loss = float(ce(slice(n_train, n_fit)))
            if stop_loss < best_loss:
                best_loss = stop_loss
                best_state = {k: v.detach().clone() for k, v in mlp.state_dict().items()}
    if best_state is not None:
        mlp.load_state_dict(best_state)
    mlp.eval()
    with torch.no_grad():
        chosen = mlp(hold_x).argmax(1)
    iou = features.iou[n_fit:]
    rows = torch.arange(n_hold)
    return SelectionFitReport(
        target=cfg.target, train_pairs=n_fit, heldout_pairs=n_hold,
        chosen_blocks=_histogram(chosen, blocks), target_blocks=_histogram(target[n_fit:].argmax(1), blocks),
        agreement=float((chosen == target[n_fit:].argmax(1)).float().mean()),
        mean_iou_chosen=float(iou[rows, chosen].mean()),
        mean_iou_fixed={b: float(iou[:, j].mean()) for j, b in enumerate(blocks)},
        mean_iou_oracle=float(iou.max(1).values.mean()),
        chosen_blocks_before=_histogram(before, blocks), mean_iou_before=float(iou[rows, before].mean()),
        loss=losses)
