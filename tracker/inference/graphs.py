"""The SGLATrack forward pass split into export-friendly graphs with no data-dependent control flow.

The selection module picks one later block per frame; a traced / exported graph cannot branch on it. So the
network is cut where the choice is made:

* :class:`StemGraph` — search-crop patch embedding (uint8 crop in, ImageNet normalisation folded into the
  patch-embedding weights), positional embedding, concatenation with the **cached** template tokens and
  blocks ``0..l*-1``. Outputs the token sequence.
* the selection MLP is tiny (320 -> 160 -> 6): the caller runs it in float32 on feature channel 0 of the
  stem's tokens and picks ``k = l* + argmax(pro)`` outside any graph (what the official code does at batch 1),
  so every backend keeps the paper's behaviour and reduced-precision graphs do not decide the block.
* :class:`TailGraph` — one per candidate block ``k`` (or the six later blocks in ``full`` mode): the
  block(s), the final LayerNorm and the centre head on the search tokens, with the Hann window applied to the
  score map.

The template's patch embedding (+ its positional embedding) is computed once, at ``initialize``, by
:func:`template_tokens`. The centre head's three branches are merged into one grouped-convolution stack with
the BatchNorms folded in (:class:`FusedCenterHead`): same function, one convolution per stage instead of three.

Tensors: crops are (1, S, S, 3) uint8 RGB, HWC as cut from the frame; tokens (1, N, C) float; maps
(1, ·, 16, 16) on the search feature grid.
"""
from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from tracker.models.head import CenterHead
from tracker.models.sglatrack import SGLATrack
from tracker.preprocessing import IMAGENET_MEAN, IMAGENET_STD, Normalizer, hann_window


def _folded_patch_embed(network: SGLATrack) -> tuple[torch.Tensor, torch.Tensor]:
    """Patch-embedding weights that take raw 0..255 pixels: ``conv(W, (p/255 - m)/s) + b`` rewritten as
    ``conv(W / (255 s), p) + (b - sum W m / s)`` (exact in real arithmetic; the patch conv has no padding)."""
    proj = network.backbone.patch_embed.proj
    w = proj.weight.detach().float()
    b = proj.bias.detach().float() if proj.bias is not None else torch.zeros(w.shape[0])
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    w_raw = w / (255.0 * std)
    b_raw = b - (w * (mean / std)).sum(dim=(1, 2, 3))
    return w_raw, b_raw


@torch.no_grad()
def template_tokens(network: SGLATrack, template_crop_u8: np.ndarray) -> torch.Tensor:
    """Template tokens (1, 64, C) float32 on the CPU: patch embedding + ``pos_embed_z`` of a (128, 128, 3)
    uint8 crop with the official normalisation (computed once per target, at ``initialize``)."""
    bb = network.backbone
    return bb.patch_embed(Normalizer()(template_crop_u8)) + bb.pos_embed_z


class StemGraph(nn.Module):
    """Search patch embedding + blocks ``0..l*-1`` (see module docstring)."""

    def __init__(self, network: SGLATrack) -> None:
        super().__init__()
        bb = network.backbone
        if bb.rope_z is not None:
            raise ValueError("the split graphs support the ViT/DeiT variants (EVA's rotary embedding is not split)")
        cfg = network.cfg
        w_raw, b_raw = _folded_patch_embed(network)
        self.patch = cfg.patch_size
        self.n_template_tokens = cfg.template_grid**2
        self.search_size_px = cfg.search_size_px
        self.embed_dim = cfg.embed_dim
        self.embed_weight = nn.Parameter(w_raw, requires_grad=False)
        self.embed_bias = nn.Parameter(b_raw, requires_grad=False)
        self.pos_embed_x = nn.Parameter(bb.pos_embed_x.detach().clone(), requires_grad=False)
        self.blocks = nn.ModuleList(copy.deepcopy(bb.blocks[i]) for i in range(cfg.selection_layer))

    def forward(self, z_tokens: torch.Tensor, search_u8: torch.Tensor) -> torch.Tensor:
        """``z_tokens`` (1, 64, C), ``search_u8`` (1, 256, 256, 3) uint8 -> tokens (1, 320, C) after block l*-1."""
        x = search_u8.permute(0, 3, 1, 2).to(z_tokens.dtype)
        x = F.conv2d(x, self.embed_weight, self.embed_bias, stride=self.patch)
        x = x.flatten(2).transpose(1, 2) + self.pos_embed_x
        x = torch.cat([z_tokens, x], dim=1)
        for blk in self.blocks:
            x = blk(x)
        return x


class FusedCenterHead(nn.Module):
    """:class:`CenterHead` with BatchNorm folded into the convolutions and the three branches (centre score,
    offset, size) stacked as groups of one convolution per stage. Outputs the same three maps."""

    def __init__(self, head: CenterHead) -> None:
        super().__init__()
        head = head.eval()
        self.stages = nn.ModuleList()
        names = ("ctr", "offset", "size")
        n_stages = head._n - 1
        for i in range(1, n_stages + 1):
            ws, bs = [], []
            for name in names:
                conv, bn = getattr(head, f"conv{i}_{name}")[0], getattr(head, f"conv{i}_{name}")[1]
                scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
                ws.append(conv.weight.detach() * scale.view(-1, 1, 1, 1))
                bs.append((conv.bias.detach() - bn.running_mean) * scale + bn.bias.detach())
            groups = 1 if i == 1 else len(names)
            w = torch.cat(ws, dim=0)
            conv = nn.Conv2d(w.shape[1] * groups, w.shape[0], 3, padding=1, groups=groups)
            conv.weight.data.copy_(w)
            conv.bias.data.copy_(torch.cat(bs))
            self.stages.append(conv)
        # Last 1x1 stage: 1 + 2 + 2 outputs; pad the score branch to 2 channels so the groups are equal.
        finals = [getattr(head, f"conv{head._n}_{name}") for name in names]
        cin = finals[0].weight.shape[1]
        w = torch.zeros(6, cin, 1, 1)
        b = torch.zeros(6)
        w[0:1], b[0:1] = finals[0].weight.detach(), finals[0].bias.detach()
        w[2:4], b[2:4] = finals[1].weight.detach(), finals[1].bias.detach()
        w[4:6], b[4:6] = finals[2].weight.detach(), finals[2].bias.detach()
        self.final = nn.Conv2d(cin * 3, 6, 1, groups=3)
        self.final.weight.data.copy_(w)
        self.final.bias.data.copy_(b)

    def forward(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = feat
        for conv in self.stages:
            x = F.relu(conv(x))
        out = self.final(x)
        score = torch.clamp(torch.sigmoid(out[:, 0:1]), min=1e-4, max=1 - 1e-4)
        offset = out[:, 2:4]
        size = torch.clamp(torch.sigmoid(out[:, 4:6]), min=1e-4, max=1 - 1e-4)
        return score, offset, size


class TailGraph(nn.Module):
    """Later block(s) + final LayerNorm + fused centre head on the search tokens.

    ``blocks``: the 0-based blocks to run in order (one candidate block in ``direct``/``fixed`` mode, 6..11 in
    ``full`` mode). Output: one (1, 6, 16, 16) float32 tensor laid out as
    :attr:`tracker.inference.base.BackendOutput.maps` (windowed score, raw score, offset, size).
    """

    def __init__(self, network: SGLATrack, blocks: tuple[int, ...], use_hann_window: bool = True) -> None:
        super().__init__()
        cfg = network.cfg
        self.blocks = nn.ModuleList(copy.deepcopy(network.backbone.blocks[k]) for k in blocks)
        self.norm = copy.deepcopy(network.backbone.norm)
        self.head = FusedCenterHead(network.box_head)
        self.grid = cfg.search_grid
        window = hann_window(cfg.search_grid) if use_hann_window else torch.ones(1, 1, cfg.search_grid, cfg.search_grid)
        self.register_buffer("window", window)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        x = tokens
        for blk in self.blocks:
            x = blk(x)
        x = self.norm(x)
        n_x = self.grid * self.grid
        s = x[:, -n_x:]
        feat = s.transpose(1, 2).reshape(s.shape[0], s.shape[2], self.grid, self.grid)
        score, offset, size = self.head(feat)
        score = score.float()
        return torch.cat([score * self.window, score, offset.float(), size.float()], dim=1)


#: Key of the ``full``-mode tail (all later blocks) in :func:`build_graphs`' tails.
FULL_TAIL = "full"


def build_graphs(network: SGLATrack, mode: str, fixed_block: int, use_hann_window: bool,
                 fused_attn: bool) -> tuple[StemGraph, dict[int | str, TailGraph]]:
    """The stem and the tails a mode needs: every candidate block (``direct``), ``fixed_block`` (``fixed``) or
    one tail with all later blocks under the key :data:`FULL_TAIL` (``full``). Graphs are in eval mode, on the
    CPU, float32, with fused (SDPA) or explicit attention."""
    cfg = network.cfg
    stem = StemGraph(network)
    if mode == "direct":
        keys: list[int | str] = list(cfg.candidate_blocks)
    elif mode == "fixed":
        keys = [int(fixed_block)]
    elif mode == "full":
        keys = [FULL_TAIL]
    else:
        raise ValueError(f"the split graphs run modes direct, fixed and full, not {mode!r}")
    tails = {k: TailGraph(network, tuple(cfg.candidate_blocks) if k == FULL_TAIL else (int(k),), use_hann_window)
             for k in keys}
    for g in (stem, *tails.values()):
        g.eval()
        for blk in g.blocks:
            blk.attn.fused_attn = bool(fused_attn)
    return stem, tails


def example_inputs(stem: StemGraph) -> tuple[torch.Tensor, torch.Tensor]:
    """Zero inputs of the stem's shapes and dtypes (for tracing / export): template tokens and a search crop."""
    z = torch.zeros(1, stem.n_template_tokens, stem.embed_dim)
    x = torch.zeros(1, stem.search_size_px, stem.search_size_px, 3, dtype=torch.uint8)
    return z, x
