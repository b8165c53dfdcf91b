"""On-disk cache of converted graphs, keyed by their weights and structure (conversion takes seconds).

Location: ``$SGLAFOLLOW_CACHE_DIR`` or ``~/.cache/sglafollow``. Entries are written atomically (temporary
name, then rename), so concurrent trackers never read half a file; an unwritable location only disables
caching.
"""
from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path
from typing import Optional

import torch

log = logging.getLogger(__name__)

#: Bump when the graph code changes in a way the weights do not show.
GRAPH_FORMAT_VERSION = "1"


def cache_root() -> Path:
    env = os.environ.get("SGLAFOLLOW_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "sglafollow"


def graph_key(module: torch.nn.Module, example_inputs: tuple[torch.Tensor, ...], runtime: str) -> str:
    """SHA-256 of the graph's class, parameters, buffers, example input shapes/dtypes and the runtime's version."""
    h = hashlib.sha256()
    h.update(f"{GRAPH_FORMAT_VERSION}|{type(module).__qualname__}|{runtime}|".encode())
    h.update(repr(module).encode())
    for t in example_inputs:
        h.update(f"{tuple(t.shape)}{t.dtype}|".encode())
    for name, t in module.state_dict().items():
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:32]


def cache_dir(kind: str) -> Optional[Path]:
    """``<root>/<kind>``, created; ``None`` (caching off) if it cannot be created."""
    d = cache_root() / kind
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        log.debug("graph cache disabled (%s): %s", d, exc)
        return None
    return d
