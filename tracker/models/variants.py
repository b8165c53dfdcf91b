"""Model variants of SGLATrack and their fixed hyper-parameters.

All variants share the tracking geometry of the official ``deit_distilled`` configuration: template
crop 128 px (context factor 2), search crop 256 px (factor 4), patch 16, so 8x8 template tokens and
16x16 search tokens (320 tokens in all), the selection module after block ``l* = 6`` (0-based index 5)
choosing one of the blocks 6..11.
"""
from __future__ import annotations

from dataclasses import dataclass

from tracker.errors import TrackerError


@dataclass(frozen=True)
class VariantConfig:
    """Shape of one SGLATrack variant.

    Attributes:
        name: short name used on the command line (``deit``, ``vit``, ``eva``).
        block_type: ``"vit"`` (timm ``vision_transformer.Block``) or ``"eva"`` (timm ``eva.EvaBlock``).
        embed_dim, depth, num_heads, mlp_ratio: transformer shape.
        num_prefix_tokens_in_pos_embed: prefix tokens in the original ImageNet ``pos_embed`` kept in the
            checkpoint (DeiT-distilled: 2, ViT: 1, EVA: 1). They never enter the tracking sequence.
        pretrained_grid: side of the ImageNet patch grid of the original ``pos_embed`` (224 / 16 = 14).
        has_cls_token / has_imagenet_head: unused parameters the official checkpoint nevertheless holds.
        selection_layer: ``l*``, the number of blocks run before the selection module (6).
        patch_size, template_size_px, search_size_px: crop geometry in pixels.
        template_factor, search_factor: context factors of the crops (crop side = factor * sqrt(w*h)).
        selection_hidden: hidden width of the selection MLP (320 -> 160 -> number of candidates).
        head_channels: centre-head conv widths.
    """

    name: str
    block_type: str
    description: str
    embed_dim: int = 192
    depth: int = 12
    num_heads: int = 3
    mlp_ratio: float = 4.0
    num_prefix_tokens_in_pos_embed: int = 1
    pretrained_grid: int = 14
    has_cls_token: bool = True
    has_imagenet_head: bool = True
    selection_layer: int = 6
    patch_size: int = 16
    template_size_px: int = 128
    search_size_px: int = 256
    template_factor: float = 2.0
    search_factor: float = 4.0
    selection_hidden: int = 160
    head_channels: tuple[int, ...] = (256, 128, 64, 32)

    @property
    def template_grid(self) -> int:
        """Template tokens per side (8)."""
        return self.template_size_px // self.patch_size

    @property
    def search_grid(self) -> int:
        """Search tokens per side (16) = side of the score map."""
        return self.search_size_px // self.patch_size

    @property
    def num_tokens(self) -> int:
        """Length of the joint [template; search] token sequence (320)."""
        return self.template_grid**2 + self.search_grid**2

    @property
    def candidate_blocks(self) -> tuple[int, ...]:
        """0-based indices of the blocks the selection module chooses from (6..11)."""
        return tuple(range(self.selection_layer, self.depth))


VARIANTS: dict[str, VariantConfig] = {
    "deit": VariantConfig(
        name="deit",
        block_type="vit",
        description="SGLATrack-DeiT*: DeiT-tiny distilled backbone (official deit_distilled config)",
        num_prefix_tokens_in_pos_embed=2,
    ),
    "vit": VariantConfig(
        name="vit",
        block_type="vit",
        description="SGLATrack-ViT: ViT-tiny backbone",
        num_prefix_tokens_in_pos_embed=1,
    ),
    "eva": VariantConfig(
        name="eva",
        block_type="eva",
        description="SGLATrack-EVA: EVA-02-tiny blocks (SwiGLU MLP, rotary position embedding) at patch 16",
        mlp_ratio=4.0 * 2.0 / 3.0,
        num_prefix_tokens_in_pos_embed=1,
        has_imagenet_head=True,
    ),
}


def get_variant(name: str) -> VariantConfig:
    """Return the variant called ``name`` or raise a :class:`TrackerError` listing the valid names."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise TrackerError(
            f"unknown SGLATrack variant {name!r}; choose one of: {', '.join(sorted(VARIANTS))}"
        ) from None
