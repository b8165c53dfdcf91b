"""Initialising SGLATrack for training: from a whole SGLATrack checkpoint (fine-tuning) or the backbone from an
ImageNet DeiT / ViT checkpoint file (timm or DeiT layout).

Accepted files: a timm state dict (``cls_token``, ``pos_embed``, ``patch_embed.proj.*``, ``blocks.*``,
``norm.*``), the DeiT release format (``{'model': state_dict}``), or either with a ``backbone.`` prefix. The
ImageNet positional embedding (14 x 14 grid after its prefix tokens) is resized with bicubic interpolation to
the 8 x 8 template grid (``pos_embed_z``) and the 16 x 16 search grid (``pos_embed_x``), as the official code
does. The ImageNet head and distillation token are not used.
"""
from __future__ import annotations

import math
import os
from typing import Mapping

import torch
import torch.nn.functional as F

from tracker.checkpoint import read_checkpoint
from tracker.errors import CheckpointError
from tracker.models import SGLATrack


def resize_pos_embed(pos: torch.Tensor, num_prefix: int, grid: int) -> torch.Tensor:
    """(1, prefix + G*G, C) ImageNet embedding -> (1, grid*grid, C) patch embedding for a ``grid`` x ``grid``
    token map (bicubic, align_corners False)."""
    patch = pos[:, num_prefix:]
    g = int(round(math.sqrt(patch.shape[1])))
    if g * g != patch.shape[1]:
        raise CheckpointError(f"pos_embed has {patch.shape[1]} patch positions after {num_prefix} prefix tokens: "
                              "not a square grid")
    c = patch.shape[2]
    m = patch.reshape(1, g, g, c).permute(0, 3, 1, 2)
    m = F.interpolate(m.float(), size=(grid, grid), mode="bicubic", align_corners=False)
    return m.permute(0, 2, 3, 1).reshape(1, grid * grid, c).to(pos.dtype)


def load_initial_weights(model: SGLATrack, path: str | os.PathLike[str]) -> list[str]:
    """Initialise ``model`` from ``path``: a whole SGLATrack checkpoint (fine-tuning: every weight, strict) or an
    ImageNet DeiT / ViT backbone (:func:`load_imagenet_backbone`). Returns the loaded key names."""
    from tracker.checkpoint import check_state_dict, guess_variant

    sd = read_checkpoint(path)
    if guess_variant(sd) is not None or any(k.startswith("box_head.") for k in sd):
        check_state_dict(model, sd, source=f"init checkpoint {path}", variant=model.cfg.name)
        model.load_state_dict({k: v.float() for k, v in sd.items()}, strict=True)
        return list(sd)
    return load_imagenet_backbone(model, path)


def load_imagenet_backbone(model: SGLATrack, path: str | os.PathLike[str]) -> list[str]:
    """Copy matching backbone weights from an ImageNet checkpoint; returns the loaded key names.

    Raises :class:`CheckpointError` when the file has no ViT backbone or its widths do not match.
    """
    sd: Mapping[str, torch.Tensor] = read_checkpoint(path)
    sd = {k[len("backbone."):] if k.startswith("backbone.") else k: v for k, v in sd.items()}
    if "pos_embed" not in sd or "patch_embed.proj.weight" not in sd:
        raise CheckpointError(f"{path}: not an ImageNet ViT/DeiT checkpoint (no pos_embed / patch_embed.proj.weight)")
    bb = model.backbone
    own = bb.state_dict()
    n_patch = sd["pos_embed"].shape[1]
    prefix = n_patch - round(math.sqrt(n_patch)) ** 2
    loaded = []
    new = {}
    for k, v in sd.items():
        if k in own and k not in ("pos_embed",) and tuple(own[k].shape) == tuple(v.shape):
            new[k] = v
            loaded.append(k)
    if not any(k.startswith("blocks.") for k in loaded):
        raise CheckpointError(f"{path}: no transformer block matches SGLATrack-{model.cfg.name} "
                              f"(embed dim {model.cfg.embed_dim})")
    new["pos_embed_z"] = resize_pos_embed(sd["pos_embed"], prefix, model.cfg.template_grid)
    new["pos_embed_x"] = resize_pos_embed(sd["pos_embed"], prefix, model.cfg.search_grid)
    if tuple(own["pos_embed"].shape) == tuple(sd["pos_embed"].shape):
        new["pos_embed"] = sd["pos_embed"]
    loaded += ["pos_embed_z", "pos_embed_x"]
    bb.load_state_dict({**own, **new}, strict=True)
    return loaded
