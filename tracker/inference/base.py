"""What every inference backend of SGLATrack provides, and the box decoding they share.

A backend owns the network's arithmetic for one tracker: it is given the template crop once per target
(:meth:`InferenceBackend.set_template`) and a search crop per frame (:meth:`InferenceBackend.run`), both as
uint8 RGB H x W x 3 arrays exactly as cut by :func:`tracker.preprocessing.sample_target`, and returns the
centre head's maps on the 16 x 16 search grid plus which blocks ran. Decoding the box from the maps is
common code (:func:`decode_maps`), so backends differ only in how the maps are computed.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Optional

import numpy as np

from tracker.names import SPLIT_MODES
from tracker.sglatrack_config import SGLATrackConfig

#: The tracker's defaults (the one place they are written): the backend options take theirs from here.
_DEFAULTS = SGLATrackConfig()

#: Channel layout of :attr:`BackendOutput.maps`.
MAP_WINDOWED_SCORE, MAP_SCORE, MAP_OFFSET, MAP_SIZE = 0, 1, slice(2, 4), slice(4, 6)


@dataclass(frozen=True)
class BackendOptions:
    """How the network is run (the tracker's :class:`tracker.sglatrack.SGLATrackConfig` fields that matter).

    Attributes:
        mode: ``direct``, ``adaptive``, ``fixed`` or ``full`` (see :mod:`tracker.models.backbone`).
        saturation_threshold: ``adaptive`` mode's cosine threshold (0..1).
        fixed_block: ``fixed`` mode's later block (6..11).
        use_hann_window: multiply the score map by the cosine window before the peak is taken.
        fused_attn: the eager backend's attention path (fused SDPA or the official explicit softmax).
        threads: CPU threads of the exported-graph runtimes (``None``: torch's current thread count).
    """

    mode: str = _DEFAULTS.mode
    saturation_threshold: float = _DEFAULTS.saturation_threshold
    fixed_block: int = _DEFAULTS.fixed_block
    use_hann_window: bool = True
    fused_attn: bool = False
    threads: Optional[int] = None


@dataclass
class BackendOutput:
    """One frame's network result.

    Attributes:
        maps: (6, 16, 16) float32: channel 0 the score map used for the peak (Hann-windowed when the window
            is on), 1 the raw score map, 2-3 the sub-cell offsets (dx, dy in cells), 4-5 the box size (w, h
            normalised to the search crop).
        selected_block: the later block the selection module chose (0-based), ``None`` in modes without it.
        blocks_run: 0-based indices of the transformer blocks executed, in order.
    """

    maps: np.ndarray
    selected_block: Optional[int]
    blocks_run: tuple[int, ...]


class InferenceBackend(ABC):
    """Runs SGLATrack for one tracker. Weights are taken from the network when the backend is built (later
    changes to the network's parameters are not seen: build a new tracker after training)."""

    #: Registry name (``eager``, ``torch-bf16``, ``openvino``, ...).
    name: str = ""
    #: Arithmetic of the matrix products: ``fp32``, ``bf16`` or ``fp16``.
    precision: str = "fp32"
    #: Inference modes this backend runs.
    modes: tuple[str, ...] = SPLIT_MODES

    @abstractmethod
    def set_template(self, template_crop_u8: np.ndarray) -> None:
        """Cache what depends on the template only: (128, 128, 3) uint8 RGB crop."""

    @abstractmethod
    def run(self, search_crop_u8: np.ndarray) -> BackendOutput:
        """Run the network on a (256, 256, 3) uint8 RGB search crop (after :meth:`set_template`)."""

    def describe(self) -> str:
        """One line for logs and benchmark tables: name, precision and where it runs."""
        return f"{self.name} ({self.precision})"


def decode_maps(maps: np.ndarray) -> tuple[tuple[float, float, float, float], float, int]:
    """Official ``cal_bbox`` on the backend maps, in float32 like the official tensors.

    Returns ``(box, peak, index)``: ``box`` = ``(cx, cy, w, h)`` normalised to the search crop (0..1), taken at
    the first maximum of channel 0; ``peak`` its value; ``index`` its flat position in the grid.
    """
    n = maps.shape[-1]
    score = maps[MAP_WINDOWED_SCORE].reshape(-1)
    idx = int(np.argmax(score))
    iy, ix = divmod(idx, n)
    off = maps[MAP_OFFSET].reshape(2, -1)[:, idx]
    size = maps[MAP_SIZE].reshape(2, -1)[:, idx]
    nn = np.float32(n)
    cx = (np.float32(ix) + off[0]) / nn
    cy = (np.float32(iy) + off[1]) / nn
    return (float(cx), float(cy), float(size[0]), float(size[1])), float(score[idx]), idx


def unsupported_mode(backend: str, mode: str, modes: tuple[str, ...]) -> str:
    """The error text for a mode a backend cannot run."""
    return (f"inference backend {backend!r} runs modes {', '.join(modes)}, not {mode!r} "
            "(use --backend eager for every mode)")
