"""Parameter and multiply-accumulate (MAC) counts, counted the way the SGLATrack paper counts them.

The paper's "FLOPs" are ``thop``-style MACs of the modules that actually run for one frame (batch 1):
Linear ``in_features x output elements``; Conv2d ``output elements x in_channels/groups x kh x kw``
(no bias term); LayerNorm / BatchNorm ``4 x input elements`` (2 ops per element, doubled when affine);
activations, softmax and the attention matrix products count 0. Parameters are those of the modules that
ran, without the positional-embedding / class-token tensors (they are not modules). The layer-adaptive path
(``direct`` mode) includes the selection MLP; the full-depth model (``full`` mode) does not run it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from tracker.models import build_sglatrack
from tracker.models.backbone import SGLATrackBackbone


@dataclass(frozen=True)
class Complexity:
    """Counts for one variant and mode: ``params`` (count), ``macs`` (multiply-accumulates per frame),
    ``blocks_run`` (0-based indices of the transformer blocks executed)."""

    variant: str
    mode: str
    params: int
    macs: int
    blocks_run: tuple[int, ...]

    def as_dict(self) -> dict:
        return asdict(self)


def _macs_of(module: nn.Module, inputs: tuple, output: object) -> int:
    if isinstance(module, nn.Linear):
        return module.in_features * output.numel()
    if isinstance(module, nn.Conv2d):
        kh, kw = module.kernel_size
        return output.numel() * (module.in_channels // module.groups) * kh * kw
    if isinstance(module, (nn.LayerNorm, nn.modules.batchnorm._BatchNorm)):
        affine = getattr(module, "affine", False) or getattr(module, "elementwise_affine", False)
        return inputs[0].numel() * 2 * (2 if affine else 1)
    return 0


def count_complexity(variant: str = "deit", mode: str = "direct") -> Complexity:
    """Count parameters and MACs of one tracking step (template 128 px + search 256 px, batch 1)."""
    model = build_sglatrack(variant).eval()
    ran: dict[int, nn.Module] = {}
    macs = [0]

    def hook(module: nn.Module, inputs: tuple, output: object) -> None:
        ran[id(module)] = module
        macs[0] += _macs_of(module, inputs, output)
        # EVA attention calls F.linear on its fused qkv weight (with its own q/v biases), bypassing the module.
        qkv = getattr(module, "qkv", None)
        if isinstance(qkv, nn.Linear) and getattr(module, "q_bias", None) is not None:
            ran[id(qkv)] = qkv
            macs[0] += qkv.in_features * inputs[0].shape[0] * inputs[0].shape[1] * qkv.out_features

    handles = [m.register_forward_hook(hook) for m in model.modules()]
    cfg = model.cfg
    with torch.inference_mode():
        out = model(torch.zeros(1, 3, cfg.template_size_px, cfg.template_size_px),
                    torch.zeros(1, 3, cfg.search_size_px, cfg.search_size_px), mode=mode)
    for h in handles:
        h.remove()
    params = 0
    for m in ran.values():
        if isinstance(m, SGLATrackBackbone):
            continue  # its direct parameters are the positional embeddings / class token
        params += sum(p.numel() for p in m.parameters(recurse=False))
    return Complexity(variant=variant, mode=mode, params=params, macs=macs[0],
                      blocks_run=tuple(out.backbone.blocks_run))
