"""OpenVINO backend: the split graphs converted with ``openvino.convert_model`` and compiled for the CPU.

On CPUs with bfloat16 units (AMX / AVX512-BF16) OpenVINO runs the matrix products in bf16 (``openvino``);
``openvino-fp32`` forces float32 everywhere. Graphs are compiled once, when the tracker is built (a few
seconds); per frame the stem's output tensor is handed to the chosen tail without a copy.
"""
from __future__ import annotations

import logging
import os
from functools import lru_cache

import numpy as np
import torch

from tracker.errors import TrackerError
from tracker.inference.base import BackendOptions
from tracker.inference.graph_cache import cache_dir, graph_key
from tracker.inference.graphs import example_inputs
from tracker.inference.split import SplitGraphBackend
from tracker.models import SGLATrack

log = logging.getLogger(__name__)


def openvino_available() -> bool:
    try:
        import openvino  # noqa: F401
    except ImportError:
        return False
    return True


@lru_cache(maxsize=1)
def openvino_cpu_has_bf16() -> bool:
    """Whether OpenVINO's CPU plugin reports bfloat16 support on this machine."""
    import openvino as ov

    return "BF16" in ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")


class OpenVINOBackend(SplitGraphBackend):
    """Split graphs on OpenVINO's CPU plugin (``precision``: ``bf16`` or ``fp32``)."""

    # OpenVINO's CPU plugin fuses the explicit softmax attention into its own MHA kernel.
    fused_attn = False

    def __init__(self, network: SGLATrack, options: BackendOptions, name: str, precision: str) -> None:
        if not openvino_available():
            raise TrackerError(f"inference backend {name!r} needs the openvino package (pip install openvino)")
        self.name = name
        self.precision = precision
        super().__init__(network, options)

    def _compile(self, stem, tails) -> None:
        import openvino as ov

        core = ov.Core()
        threads = self.options.threads or torch.get_num_threads()
        config = {"INFERENCE_PRECISION_HINT": "bf16" if self.precision == "bf16" else "f32",
                  "PERFORMANCE_HINT": "LATENCY", "INFERENCE_NUM_THREADS": int(threads)}
        z, x = example_inputs(stem)
        with torch.no_grad():
            tokens = stem(z, x)
            self._stem = core.compile_model(converted_model(core, stem, (z, x)), "CPU", config).create_infer_request()
            self._tails = {key: core.compile_model(converted_model(core, tail, (tokens,)), "CPU", config).create_infer_request()
                           for key, tail in tails.items()}
        self._ov = ov
        self._z: np.ndarray | None = None

    def _load_template(self, z_tokens: np.ndarray) -> None:
        self._z = z_tokens  # kept alive: the request reads it in place
        self._stem.set_input_tensor(0, self._ov.Tensor(self._z, shared_memory=True))

    def _run_stem(self, search_u8: np.ndarray) -> np.ndarray:
        self._stem.set_input_tensor(1, self._ov.Tensor(np.ascontiguousarray(search_u8), shared_memory=True))
        self._stem.infer()
        return self._stem.get_output_tensor(0).data[0, :, 0]

    def _run_tail(self, key: int | str) -> np.ndarray:
        req = self._tails[key]
        req.set_input_tensor(self._stem.get_output_tensor(0))
        req.infer()
        return req.get_output_tensor(0).data[0].copy()

    def describe(self) -> str:
        return f"{self.name}: split graphs on OpenVINO CPU, {self.precision}, {self.options.threads or torch.get_num_threads()} threads"



def _convert(module: torch.nn.Module, inputs: tuple[torch.Tensor, ...]):
    """The module as an OpenVINO model, converted from its ``torch.export`` program. Handing OpenVINO the
    ``nn.Module`` itself makes it trace it with ``torch.jit.trace``, which torch deprecates with a warning per
    graph; the exported program converts through OpenVINO's FX front end to the same outputs."""
    import openvino as ov

    return ov.convert_model(torch.export.export(module, tuple(inputs)))


def converted_model(core, module: torch.nn.Module, inputs: tuple[torch.Tensor, ...]):
    """:func:`_convert`, through the on-disk graph cache (about 1 s saved per graph)."""
    import openvino as ov

    d = cache_dir("openvino")
    if d is None:
        return _convert(module, inputs)
    key = graph_key(module, inputs, f"openvino-{ov.__version__}")
    xml, bin_ = d / f"{key}.xml", d / f"{key}.bin"
    if xml.is_file() and bin_.is_file():
        try:
            return core.read_model(str(xml))
        except RuntimeError as exc:  # a damaged entry: convert again and overwrite it
            log.warning("ignoring unreadable cached graph %s: %s", xml, exc)
    model = _convert(module, inputs)
    tmp = d / f"{key}.{os.getpid()}.tmp.xml"
    try:
        ov.save_model(model, str(tmp), compress_to_fp16=False)
        os.replace(tmp.with_suffix(".bin"), bin_)
        os.replace(tmp, xml)
    except (OSError, RuntimeError) as exc:
        log.debug("could not cache graph %s: %s", xml, exc)
    return model
