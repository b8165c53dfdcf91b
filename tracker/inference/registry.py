"""Inference backends by name, and the automatic choice from what the machine has.

| name            | runs on | precision | modes                         |
|-----------------|---------|-----------|-------------------------------|
| `eager`         | cpu/cuda| fp32      | all (the bit-exact reference) |
| `torch-fp32`    | cpu     | fp32      | direct, fixed, full           |
| `torch-bf16`    | cpu     | bf16      | direct, fixed, full           |
| `openvino`      | cpu     | bf16 (fp32 on CPUs without bf16 units) | direct, fixed, full |
| `openvino-fp32` | cpu     | fp32      | direct, fixed, full           |
| `onnxruntime`   | cpu     | fp32      | direct, fixed, full           |
| `cuda-fp16`     | cuda    | fp16      | direct, fixed, full           |

``auto`` picks: on a CUDA device ``cuda-fp16``; on the CPU ``openvino`` when it is installed, else
``torch-bf16`` when the CPU has bfloat16 units, else ``eager``; ``eager`` for modes or variants the others do
not run (``adaptive``, EVA).
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import torch

from tracker.errors import TrackerError
from tracker.inference.base import BackendOptions, InferenceBackend
from tracker.inference.eager import EagerBackend
from tracker.models import SGLATrack
from tracker.names import BACKEND_NAMES, SPLIT_MODES

_SPLIT_MODES = SPLIT_MODES


@lru_cache(maxsize=1)
def cpu_has_bf16() -> bool:
    """Whether this CPU has bfloat16 matrix/vector units (Linux ``/proc/cpuinfo`` flags amx_bf16 or
    avx512_bf16; False where that cannot be read)."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="ascii", errors="ignore")
    except OSError:
        return False
    flags = set()
    for line in text.splitlines():
        if line.startswith("flags"):
            flags.update(line.split(":", 1)[1].split())
            break
    return bool({"amx_bf16", "avx512_bf16"} & flags)


def auto_backend(mode: str, variant_block_type: str, device: torch.device) -> str:
    """The backend ``auto`` resolves to for this mode, block type (``vit``/``eva``) and device."""
    from tracker.inference.openvino_backend import openvino_available

    if mode not in _SPLIT_MODES or variant_block_type != "vit":
        return "eager"
    if device.type == "cuda":
        return "cuda-fp16"
    if openvino_available():
        return "openvino"
    return "torch-bf16" if cpu_has_bf16() else "eager"


def available_backends(device: torch.device | str = "cpu") -> list[str]:
    """The backends that can run here on ``device`` (besides ``auto``)."""
    from tracker.inference.onnxruntime_backend import onnxruntime_available
    from tracker.inference.openvino_backend import openvino_available, openvino_cpu_has_bf16

    dev = torch.device(device)
    if dev.type == "cuda":
        return ["eager", "cuda-fp16"] if torch.cuda.is_available() else []
    names = ["eager", "torch-fp32"]
    if cpu_has_bf16():
        names.append("torch-bf16")
    if openvino_available():
        names += ["openvino", "openvino-fp32"] if openvino_cpu_has_bf16() else ["openvino-fp32"]
    if onnxruntime_available():
        names.append("onnxruntime")
    return names


def create_backend(name: str, network: SGLATrack, options: BackendOptions, device: torch.device) -> InferenceBackend:
    """Build backend ``name`` (``auto`` resolved first) for ``network`` on ``device``."""
    if name not in BACKEND_NAMES:
        raise TrackerError(f"unknown inference backend {name!r}; choose one of: {', '.join(BACKEND_NAMES)}")
    if name == "auto":
        name = auto_backend(options.mode, network.cfg.block_type, device)
    if name == "eager":
        return EagerBackend(network, options, device)
    if name == "cuda-fp16":
        if device.type != "cuda":
            raise TrackerError("inference backend 'cuda-fp16' runs on a CUDA device: pass --device cuda")
        from tracker.inference.split import TorchSplitBackend

        return TorchSplitBackend(network, options, name, torch.float16, device)
    if device.type != "cpu":
        raise TrackerError(f"inference backend {name!r} runs on the CPU, not on {device}; "
                           "use cuda-fp16 or eager on a GPU")
    if name in ("torch-fp32", "torch-bf16"):
        from tracker.inference.split import TorchSplitBackend

        dtype = torch.bfloat16 if name == "torch-bf16" else torch.float32
        return TorchSplitBackend(network, options, name, dtype, device)
    if name in ("openvino", "openvino-fp32"):
        from tracker.inference.openvino_backend import OpenVINOBackend, openvino_available, openvino_cpu_has_bf16

        precision = "bf16" if name == "openvino" and openvino_available() and openvino_cpu_has_bf16() else "fp32"
        return OpenVINOBackend(network, options, name, precision)
    from tracker.inference.onnxruntime_backend import OnnxRuntimeBackend

    return OnnxRuntimeBackend(network, options)
