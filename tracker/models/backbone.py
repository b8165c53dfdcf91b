"""One-stream ViT backbone of SGLATrack with the similarity-guided selection module.

Layout follows the official checkpoint (``backbone.*`` keys): ``patch_embed.proj``, ``pos_embed_z`` (template
grid, 1 x 64 x C), ``pos_embed_x`` (search grid, 1 x 256 x C), ``blocks.0..11`` (timm blocks), ``norm``,
``MLP.fc1/fc2`` (the selection module), and the unused ImageNet leftovers ``cls_token``, ``pos_embed`` and
``head`` that official files carry.

Token order is ``[template (row-major 8x8) ; search (row-major 16x16)]``. No class token enters the sequence.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Optional

import torch
import torch.nn.functional as F
from torch import nn
from timm.layers import PatchEmbed, RotaryEmbeddingCat
from timm.models.eva import EvaBlock
from timm.models.vision_transformer import Block

from tracker.models.variants import VariantConfig
from tracker.names import INFERENCE_MODES  # inference modes (paper ablations); ``direct`` is the paper's default

#: Training-time similarity targets of the selection module: ``official`` (what the official code computes:
#: the probes see the features *after* the selected block, because ``mid = x.detach()`` aliases ``x``) and
#: ``paper`` (the paper's definition: cosine between the block-l* output and each later block applied to it).
SIMILARITY_TARGETS: tuple[str, ...] = ("official", "paper")


@dataclass
class BackboneOutput:
    """What the backbone computed for one batch.

    Attributes:
        tokens: (B, N, C) features after the final LayerNorm, N = 320 ([template; search]).
        blocks_run: 0-based indices of the blocks executed, in call order (for a batch, a block counts once
            even if it ran on some rows only).
        selected_block: per-sample index of the block chosen by the selection module, (B,) int64, or
            ``None`` in modes without the selection module.
        pro: (B, K) sigmoid outputs of the selection MLP over the K = 6 candidate blocks, or ``None``.
        mlp_in: (B, N) input of the selection MLP (feature channel 0 of every token), or ``None``.
        cos_tensor: (B, K) training-mode layer-wise similarity target scores, or ``None``.
        similarities: ``adaptive`` mode only: mean cosine similarity of the search tokens between
            consecutive blocks, one value per block from block 1 on.
        saturation_layer: ``adaptive`` mode only: number of blocks run before the selection module.
    """

    tokens: torch.Tensor
    blocks_run: list[int]
    selected_block: Optional[torch.Tensor] = None
    pro: Optional[torch.Tensor] = None
    mlp_in: Optional[torch.Tensor] = None
    cos_tensor: Optional[torch.Tensor] = None
    similarities: list[float] = field(default_factory=list)
    saturation_layer: Optional[int] = None


class SelectionMLP(nn.Module):
    """The similarity-guided selection module: ``sigmoid(fc2(relu(fc1(v))))``.

    ``v`` is feature channel 0 of all N = 320 tokens (template first) after block ``l* - 1``; the K outputs
    score the candidate blocks ``l*..depth-1``.
    """

    def __init__(self, num_tokens: int, hidden: int, num_candidates: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(num_tokens, hidden)
        self.fc2 = nn.Linear(hidden, num_candidates)

    def forward(self, v: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.fc2(F.relu(self.fc1(v))))


class SGLATrackBackbone(nn.Module):
    """Tiny ViT (DeiT / ViT / EVA blocks) over the joint template + search token sequence."""

    def __init__(self, cfg: VariantConfig, drop_path_rate: float = 0.0, fused_attn: bool = False) -> None:
        super().__init__()
        self.cfg = cfg
        dim = cfg.embed_dim
        norm_layer = partial(nn.LayerNorm, eps=1e-6)
        self.patch_embed = PatchEmbed(
            img_size=None, patch_size=cfg.patch_size, in_chans=3, embed_dim=dim, strict_img_size=False
        )
        if cfg.has_cls_token:
            self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(
            torch.zeros(1, cfg.num_prefix_tokens_in_pos_embed + cfg.pretrained_grid**2, dim)
        )
        self.pos_embed_z = nn.Parameter(torch.zeros(1, cfg.template_grid**2, dim))
        self.pos_embed_x = nn.Parameter(torch.zeros(1, cfg.search_grid**2, dim))
        dpr = torch.linspace(0, drop_path_rate, cfg.depth).tolist()
        if cfg.block_type == "vit":
            blocks = [
                Block(dim, cfg.num_heads, mlp_ratio=cfg.mlp_ratio, qkv_bias=True, drop_path=dpr[i],
                      norm_layer=norm_layer)
                for i in range(cfg.depth)
            ]
            self.rope_z = self.rope_x = None
        elif cfg.block_type == "eva":
            blocks = [
                EvaBlock(dim, cfg.num_heads, qkv_bias=True, qkv_fused=True, mlp_ratio=cfg.mlp_ratio,
                         swiglu_mlp=True, num_prefix_tokens=0, drop_path=dpr[i], norm_layer=norm_layer)
                for i in range(cfg.depth)
            ]
            head_dim = dim // cfg.num_heads
            ref = [cfg.pretrained_grid, cfg.pretrained_grid]
            self.rope_z = RotaryEmbeddingCat(head_dim, in_pixels=False, feat_shape=[cfg.template_grid] * 2,
                                             ref_feat_shape=ref)
            self.rope_x = RotaryEmbeddingCat(head_dim, in_pixels=False, feat_shape=[cfg.search_grid] * 2,
                                             ref_feat_shape=ref)
        else:  # pragma: no cover - guarded by VariantConfig definitions
            raise ValueError(f"unknown block type {cfg.block_type!r}")
        self.blocks = nn.ModuleList(blocks)
        self.set_fused_attn(fused_attn)
        self.norm = norm_layer(dim)
        if cfg.has_imagenet_head:
            self.head = nn.Linear(dim, 1000)
        self.MLP = SelectionMLP(cfg.num_tokens, cfg.selection_hidden, len(cfg.candidate_blocks))
        #: Training only: which similarity target to compute (see :data:`SIMILARITY_TARGETS`).
        self.similarity_target = "official"
        #: Training only: probability that a sample runs a uniformly random candidate block instead of the
        #: selected one (exploration against the selection collapsing onto one block; 0 = official).
        self.explore_prob = 0.0
        self._init_weights()

    # ------------------------------------------------------------------ set-up
    def _init_weights(self) -> None:
        for name, p in self.named_parameters():
            if name.startswith(("pos_embed", "cls_token")):
                nn.init.trunc_normal_(p, std=0.02)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)

    def set_fused_attn(self, fused: bool) -> None:
        """Use ``scaled_dot_product_attention`` (fast) or the explicit softmax path (bit-exact with the
        official environment, which predates fused attention)."""
        for blk in self.blocks:
            if hasattr(blk.attn, "fused_attn"):
                blk.attn.fused_attn = bool(fused)

    # ---------------------------------------------------------------- forward
    def embed(self, template: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        """Patch-embed both images, add their positional embeddings, concatenate: (B, 320, C)."""
        z = self.patch_embed(template) + self.pos_embed_z
        x = self.patch_embed(search) + self.pos_embed_x
        return torch.cat([z, x], dim=1)

    def _rope(self) -> Optional[torch.Tensor]:
        if self.rope_z is None:
            return None
        return torch.cat([self.rope_z.get_embed(), self.rope_x.get_embed()], dim=0)

    def _run(self, i: int, x: torch.Tensor, rope: Optional[torch.Tensor]) -> torch.Tensor:
        blk = self.blocks[i]
        return blk(x) if rope is None else blk(x, rope=rope)

    def forward(
        self,
        template: torch.Tensor,
        search: torch.Tensor,
        mode: str = "direct",
        saturation_threshold: float = 0.92,
        fixed_block: Optional[int] = None,
    ) -> BackboneOutput:
        """Run the backbone.

        Args:
            template: (B, 3, 128, 128) normalised template crops.
            search: (B, 3, 256, 256) normalised search crops.
            mode: ``direct`` (l* = 6 + selection module; in training mode every sample runs its own
                block and the layer-wise similarity target is computed), ``adaptive`` (run blocks until the
                search features saturate, cosine > ``saturation_threshold``, then the selection module;
                batch 1), ``fixed`` (blocks 0..5 and then the single block ``fixed_block``, default 6; no
                selection module), ``full`` (all blocks).
        """
        if mode not in INFERENCE_MODES:
            raise ValueError(f"unknown inference mode {mode!r}; choose one of {', '.join(INFERENCE_MODES)}")
        x = self.embed(template, search)
        rope = self._rope()
        if mode == "full":
            for i in range(len(self.blocks)):
                x = self._run(i, x, rope)
            return BackboneOutput(tokens=self.norm(x), blocks_run=list(range(len(self.blocks))))
        if mode == "fixed":
            k = self.cfg.selection_layer if fixed_block is None else int(fixed_block)
            if not self.cfg.selection_layer <= k < self.cfg.depth:
                raise ValueError(f"fixed_block must be in {self.cfg.candidate_blocks}, got {k}")
            for i in range(self.cfg.selection_layer):
                x = self._run(i, x, rope)
            x = self._run(k, x, rope)
            return BackboneOutput(tokens=self.norm(x), blocks_run=[*range(self.cfg.selection_layer), k])
        if mode == "adaptive":
            return self._forward_adaptive(x, rope, saturation_threshold)
        return self._forward_direct(x, rope)

    def _forward_direct(self, x: torch.Tensor, rope: Optional[torch.Tensor]) -> BackboneOutput:
        lstar = self.cfg.selection_layer
        for i in range(lstar):
            x = self._run(i, x, rope)
        blocks_run = list(range(lstar))
        mlp_in = x[:, :, 0].clone()
        pro = self.MLP(mlp_in)
        selected = lstar + torch.argmax(pro, dim=1)
        cos_tensor = None
        if x.shape[0] == 1 and not self.training:
            k = int(selected[0])
            x = self._run(k, x, rope)
            blocks_run.append(k)
        elif not self.training:
            # Official batch quirk: the first candidate block chosen by any sample runs on those samples,
            # then the loop ends; samples that chose a later block get no block 6..11 at all.
            x = self._run_chosen(x, selected, rope, blocks_run, first_only=True)
        else:
            if self.similarity_target not in SIMILARITY_TARGETS:
                raise ValueError(f"similarity_target must be one of {SIMILARITY_TARGETS}, got {self.similarity_target!r}")
            block_out = x.detach().clone() if self.similarity_target == "paper" else None
            run_block = selected
            if self.explore_prob > 0:
                explore = torch.rand(selected.shape, device=selected.device) < self.explore_prob
                random_k = torch.randint(lstar, self.cfg.depth, selected.shape, device=selected.device)
                run_block = torch.where(explore, random_k, selected)
            x = self._run_chosen(x, run_block, rope, blocks_run, first_only=False)
            cos_tensor = self.layer_similarity(x if block_out is None else block_out, rope)
            blocks_run.extend(self.cfg.candidate_blocks)
        return BackboneOutput(tokens=self.norm(x), blocks_run=blocks_run, selected_block=selected, pro=pro,
                              mlp_in=mlp_in, cos_tensor=cos_tensor)

    def _run_chosen(self, x: torch.Tensor, chosen: torch.Tensor, rope: Optional[torch.Tensor], blocks_run: list[int],
                    first_only: bool) -> torch.Tensor:
        """Run each candidate block on the rows that chose it (``first_only``: stop after the first one)."""
        x = x.clone()
        for k in self.cfg.candidate_blocks:
            rows = torch.nonzero(chosen == k, as_tuple=True)[0]
            if rows.numel():
                x[rows] = self._run(k, x[rows], rope)
                blocks_run.append(k)
                if first_only:
                    break
        return x

    @torch.no_grad()
    def layer_similarity(self, feats: torch.Tensor, rope: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Layer-wise similarity scores, (B, K).

        ``cos[:, j] = mean_c cosine_similarity(f, block_{l*+j}(f), dim=1)``: cosine over the token axis for
        each channel, averaged over channels. For the ``official`` target ``feats`` are the features *after*
        the selected block (what the official code's aliased ``mid = x.detach()`` ends up holding); for the
        ``paper`` target they are the block-l* output.
        """
        mid = feats.detach()
        cols = [F.cosine_similarity(mid, self._run(k, mid, rope), dim=1).mean(dim=1)
                for k in self.cfg.candidate_blocks]
        return torch.stack(cols, dim=1)

    def _forward_adaptive(self, x: torch.Tensor, rope: Optional[torch.Tensor], mu: float) -> BackboneOutput:
        if x.shape[0] != 1:
            raise ValueError(f"adaptive mode runs one sample at a time, got batch {x.shape[0]}")
        n_z = self.cfg.template_grid**2
        depth, lstar = self.cfg.depth, self.cfg.selection_layer
        sims: list[float] = []
        blocks_run: list[int] = []
        prev = x[:, n_z:]
        saturation = depth
        for i in range(depth):
            x = self._run(i, x, rope)
            blocks_run.append(i)
            cur = x[:, n_z:]
            if i >= 1:
                sim = float(F.cosine_similarity(prev, cur, dim=-1).mean())
                sims.append(sim)
                if sim > mu:
                    saturation = i + 1
                    break
            prev = cur
        if saturation >= depth:
            return BackboneOutput(tokens=self.norm(x), blocks_run=blocks_run, similarities=sims,
                                  saturation_layer=depth)
        mlp_in = x[:, :, 0].clone()
        pro = self.MLP(mlp_in)
        # Candidates are the later blocks that have not run yet.
        first = max(saturation, lstar)
        masked = pro.clone()
        masked[:, : first - lstar] = -1.0
        k = lstar + int(torch.argmax(masked, dim=1)[0])
        x = self._run(k, x, rope)
        blocks_run.append(k)
        return BackboneOutput(tokens=self.norm(x), blocks_run=blocks_run,
                              selected_block=torch.tensor([k], device=x.device), pro=pro, mlp_in=mlp_in,
                              similarities=sims, saturation_layer=saturation)
