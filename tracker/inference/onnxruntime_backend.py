"""ONNX Runtime backend: the split graphs exported to ONNX (in memory) and run by ORT's CPU provider, float32."""
from __future__ import annotations

import io

import numpy as np
import torch

from tracker.errors import TrackerError
from tracker.inference.base import BackendOptions
from tracker.inference.graphs import example_inputs
from tracker.inference.split import SplitGraphBackend
from tracker.models import SGLATrack


def onnxruntime_available() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


def _to_onnx(module: torch.nn.Module, args: tuple[torch.Tensor, ...], names: list[str]) -> bytes:
    buf = io.BytesIO()
    torch.onnx.export(module, args, buf, input_names=names, output_names=["out"], dynamo=False)
    return buf.getvalue()


class OnnxRuntimeBackend(SplitGraphBackend):
    """Split graphs on ONNX Runtime (CPU execution provider, all graph optimisations, float32)."""

    name = "onnxruntime"
    precision = "fp32"
    fused_attn = False

    def __init__(self, network: SGLATrack, options: BackendOptions) -> None:
        if not onnxruntime_available():
            raise TrackerError("inference backend 'onnxruntime' needs the onnxruntime package (pip install onnxruntime)")
        super().__init__(network, options)

    def _compile(self, stem, tails) -> None:
        import warnings

        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = int(self.options.threads or torch.get_num_threads())
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.log_severity_level = 3
        providers = ["CPUExecutionProvider"]
        z, x = example_inputs(stem)
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tokens = stem(z, x)
            self._stem = ort.InferenceSession(_to_onnx(stem, (z, x), ["z", "x"]), so, providers=providers)
            self._tails = {k: ort.InferenceSession(_to_onnx(t, (tokens,), ["tokens"]), so, providers=providers)
                           for k, t in tails.items()}
        self._z: np.ndarray | None = None
        self._tokens: np.ndarray | None = None

    def _load_template(self, z_tokens: np.ndarray) -> None:
        self._z = z_tokens

    def _run_stem(self, search_u8: np.ndarray) -> np.ndarray:
        self._tokens = self._stem.run(None, {"z": self._z, "x": np.ascontiguousarray(search_u8)})[0]
        return self._tokens[0, :, 0]

    def _run_tail(self, key: int | str) -> np.ndarray:
        return self._tails[key].run(None, {"tokens": self._tokens})[0][0]

    def describe(self) -> str:
        return "onnxruntime: split graphs on ONNX Runtime CPU, fp32"
