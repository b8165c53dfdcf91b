"""Backends that run the split graphs (:mod:`tracker.inference.graphs`): the common per-frame logic, and the
torch implementation (float32, bfloat16 on CPUs with bf16 units, float16 on CUDA).

Per frame: stem graph -> selection MLP in float32 on feature channel 0 of its tokens -> the chosen block's
tail graph. The template tokens are computed once per target, in float32, by the reference patch embedding.
"""
from __future__ import annotations

from abc import abstractmethod

import numpy as np
import torch

from tracker.errors import TrackerError
from tracker.inference.base import BackendOptions, BackendOutput, InferenceBackend, unsupported_mode
from tracker.inference.graphs import FULL_TAIL, build_graphs, template_tokens
from tracker.models import SGLATrack
from tracker.names import SPLIT_MODES


class SplitGraphBackend(InferenceBackend):
    """Stem / selection / tail orchestration shared by the torch, OpenVINO and ONNX Runtime backends.

    Subclasses compile the graphs (:meth:`_compile`), load the template tokens (:meth:`_load_template`), run
    the stem and return feature channel 0 of its tokens (:meth:`_run_stem`), and run a tail on the stem's
    last tokens (:meth:`_run_tail`).
    """

    modes = SPLIT_MODES
    #: Attention path inside the exported graphs (fused SDPA where the runtime has a fast kernel for it).
    fused_attn = True

    def __init__(self, network: SGLATrack, options: BackendOptions) -> None:
        if options.mode not in self.modes:
            raise TrackerError(unsupported_mode(self.name, options.mode, self.modes))
        if network.cfg.block_type != "vit":
            raise TrackerError(f"inference backend {self.name!r} runs the ViT/DeiT variants; variant "
                               f"{network.cfg.name!r} needs --backend eager")
        self.options = options
        network = network.eval()
        self._lstar = network.cfg.selection_layer
        self._network = network  # for the once-per-target template embedding (float32, CPU)
        self._mlp = _SelectionMLP(network)
        stem, tails = build_graphs(network, options.mode, options.fixed_block, options.use_hann_window,
                                   self.fused_attn)
        self._compile(stem, tails)

    # ----------------------------------------------------------------- subclass hooks
    @abstractmethod
    def _compile(self, stem: torch.nn.Module, tails: dict[int | str, torch.nn.Module]) -> None:
        """Turn the float32 CPU graphs into this backend's runnable form."""

    @abstractmethod
    def _load_template(self, z_tokens: np.ndarray) -> None:
        """Keep the (1, 64, C) float32 template tokens as the stem's first input."""

    @abstractmethod
    def _run_stem(self, search_u8: np.ndarray) -> np.ndarray:
        """Run the stem on a (1, 256, 256, 3) uint8 crop; return feature channel 0 of all tokens, (320,)."""

    @abstractmethod
    def _run_tail(self, key: int | str) -> np.ndarray:
        """Run tail ``key`` on the stem's last tokens; return the (6, 16, 16) float32 maps."""

    # ----------------------------------------------------------------- interface
    def set_template(self, template_crop_u8: np.ndarray) -> None:
        self._load_template(np.ascontiguousarray(template_tokens(self._network, template_crop_u8).numpy()))

    def run(self, search_crop_u8: np.ndarray) -> BackendOutput:
        v = self._run_stem(search_crop_u8[None])
        first = tuple(range(self._lstar))
        mode = self.options.mode
        if mode == "direct":
            k = self._lstar + self._mlp.choice(v)
            return BackendOutput(self._run_tail(k), k, first + (k,))
        if mode == "fixed":
            k = int(self.options.fixed_block)
            return BackendOutput(self._run_tail(k), None, first + (k,))
        maps = self._run_tail(FULL_TAIL)
        return BackendOutput(maps, None, first + tuple(range(self._lstar, self._network.cfg.depth)))


class _SelectionMLP:
    """The selection module ``sigmoid(fc2(relu(fc1(v))))`` in float32 numpy (a few microseconds; no torch
    dispatch on the exported backends' per-frame path)."""

    def __init__(self, network: SGLATrack) -> None:
        mlp = network.backbone.MLP
        self.w1 = mlp.fc1.weight.detach().float().cpu().numpy()
        self.b1 = mlp.fc1.bias.detach().float().cpu().numpy()
        self.w2 = mlp.fc2.weight.detach().float().cpu().numpy()
        self.b2 = mlp.fc2.bias.detach().float().cpu().numpy()

    def choice(self, v: np.ndarray) -> int:
        """Index (0-based, among the candidates) of the largest sigmoid output for the (N,) channel-0 features;
        the first one on ties, as ``torch.argmax``."""
        v = np.asarray(v, dtype=np.float32)
        h = np.maximum(self.w1 @ v + self.b1, np.float32(0))
        logits = self.w2 @ h + self.b2
        return int(np.argmax(np.float32(1) / (np.float32(1) + np.exp(-logits))))


class TorchSplitBackend(SplitGraphBackend):
    """The split graphs in eager torch with weights cast to ``dtype`` on ``device``.

    ``torch-fp32`` (CPU float32: checks the graph cut against the golden vectors), ``torch-bf16`` (CPU
    bfloat16 matrix products: AMX / AVX512-BF16), ``cuda-fp16`` (GPU float16).
    """

    def __init__(self, network: SGLATrack, options: BackendOptions, name: str, dtype: torch.dtype,
                 device: torch.device) -> None:
        self.name = name
        self.precision = {torch.float32: "fp32", torch.bfloat16: "bf16", torch.float16: "fp16"}[dtype]
        self.dtype = dtype
        self.device = device
        super().__init__(network, options)

    def _compile(self, stem, tails) -> None:
        self._stem = stem.to(self.device, self.dtype)
        self._tails = {k: t.to(self.device, self.dtype) for k, t in tails.items()}
        self._tokens: torch.Tensor | None = None
        self._z: torch.Tensor | None = None

    def _load_template(self, z_tokens: np.ndarray) -> None:
        self._z = torch.from_numpy(z_tokens).to(self.device, self.dtype)

    @torch.inference_mode()
    def _run_stem(self, search_u8: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(search_u8).to(self.device, non_blocking=True)
        self._tokens = self._stem(self._z, x)
        return self._tokens[0, :, 0].float().cpu().numpy()

    @torch.inference_mode()
    def _run_tail(self, key: int | str) -> np.ndarray:
        return self._tails[key](self._tokens)[0].float().cpu().numpy()

    def describe(self) -> str:
        return f"{self.name}: split graphs, eager torch {self.precision} on {self.device}"
