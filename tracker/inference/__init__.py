"""Inference backends of SGLATrack: the eager fp32 reference and faster exported / reduced-precision paths.

See :mod:`tracker.inference.registry` for the names and the automatic choice, :mod:`tracker.inference.graphs`
for how the data-dependent block choice survives export.
"""
from tracker.inference.base import BackendOptions, BackendOutput, InferenceBackend, decode_maps
from tracker.inference.registry import BACKEND_NAMES, auto_backend, available_backends, cpu_has_bf16, create_backend

__all__ = ["BACKEND_NAMES", "BackendOptions", "BackendOutput", "InferenceBackend", "auto_backend",
           "available_backends", "cpu_has_bf16", "create_backend", "decode_maps"]
