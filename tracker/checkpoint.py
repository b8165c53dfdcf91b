"""Loading and saving checkpoints in the official SGLATrack container format.

The official tracker reads ``torch.load(path)['net']``: a plain state dict (``backbone.*``, ``box_head.*``).
Trainer files (``sglatrack_ep0297.pth.tar``) add pickled objects of the official code's own classes under
other keys (``settings``, ``net_info``...); those load here without the official classes: unknown classes
are replaced by inert stubs while unpickling, and only ``'net'`` is used. Plain files load with torch's safe
``weights_only`` loader.
"""
from __future__ import annotations

import os
import pickle
import tempfile
from pathlib import Path
from typing import Any, Mapping, Optional

import torch
from torch import nn

from tracker.errors import CheckpointError

#: Modules whose globals may be resolved for real while unpickling a trainer file.
_TRUSTED_PREFIXES = ("torch", "collections", "numpy", "_codecs", "copyreg")
_SAFE_BUILTINS = {"set", "frozenset", "dict", "list", "tuple", "int", "float", "complex", "str", "bytes",
                  "bytearray", "bool", "slice", "range", "object"}


class _Stub:
    """Inert stand-in for a class unknown to this project (e.g. the official ``settings`` object)."""

    def __new__(cls, *args: Any, **kwargs: Any) -> "_Stub":
        return object.__new__(cls)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._args = args

    def __setstate__(self, state: Any) -> None:
        self._state = state

    def __call__(self, *args: Any, **kwargs: Any) -> "_Stub":
        return _Stub()


class _StubUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        if module == "builtins" and name in _SAFE_BUILTINS:
            return super().find_class(module, name)
        if module.split(".")[0] in _TRUSTED_PREFIXES:
            return super().find_class(module, name)
        return type(name, (_Stub,), {"__module__": f"stub.{module}"})


class _StubPickleModule:
    """A ``pickle_module`` for :func:`torch.load` that stubs unknown classes."""

    Unpickler = _StubUnpickler
    load = staticmethod(pickle.load)
    __name__ = "sglafollow_stub_pickle"


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, torch.Tensor]:
    """Read the model state dict from an official container (``{'net': state_dict, ...}``).

    Also accepts ``{'state_dict': ...}`` / ``{'model': ...}`` containers and a bare state dict. Raises
    :class:`CheckpointError` naming the path when the file is missing, unreadable or holds no state dict.
    """
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint not found: {p} (no weights are downloaded; pass the path of a "
                              "local .pth/.pth.tar file)")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        try:
            obj = torch.load(p, map_location="cpu", weights_only=False, pickle_module=_StubPickleModule)
        except Exception as exc:  # noqa: BLE001 - any failure here means an unreadable file
            raise CheckpointError(f"cannot read checkpoint {p}: {exc}") from None
    except Exception as exc:  # noqa: BLE001
        raise CheckpointError(f"cannot read checkpoint {p}: {type(exc).__name__}: {exc}") from None
    sd = _extract_state_dict(obj, p)
    check_finite(sd, f"checkpoint {p}")
    return sd


def check_finite(state_dict: Mapping[str, torch.Tensor], source: str = "checkpoint") -> None:
    """Raise :class:`CheckpointError` naming ``source`` and the first floating-point tensor (in file order)
    holding a NaN or an infinity, with how many and where the first is.

    One pass over each tensor: its sum in float64 is finite exactly when every float16/bfloat16/float32 value
    is (their magnitudes are far below float64's overflow); only a non-finite sum, or a float64 tensor, is
    then searched element-wise.
    """
    for name, t in state_dict.items():
        if not (t.is_floating_point() or t.is_complex()) or t.numel() == 0:
            continue
        if t.dtype != torch.float64 and not t.is_complex() and torch.isfinite(t.sum(dtype=torch.float64)):
            continue
        bad = ~torch.isfinite(t)
        n_bad = int(bad.sum())
        if n_bad == 0:
            continue
        first = tuple(int(i) for i in torch.nonzero(bad)[0]) if t.ndim else ()
        kinds = ", ".join(k for k, m in (("NaN", torch.isnan(t)), ("inf", torch.isinf(t))) if bool(m.any()))
        raise CheckpointError(f"{source}: tensor {name} {tuple(t.shape)} holds {n_bad} non-finite value(s) "
                              f"({kinds}; first at index {first}) of {t.numel()}: the weights are corrupt (a "
                              "diverged training run or a damaged file); no box from them would mean anything")


def _extract_state_dict(obj: Any, p: Path) -> dict[str, torch.Tensor]:
    if isinstance(obj, Mapping):
        for key in ("net", "state_dict", "model"):
            if key in obj and isinstance(obj[key], Mapping):
                obj = obj[key]
                break
        if obj and all(isinstance(v, torch.Tensor) for v in obj.values()):
            return dict(obj)
        keys = ", ".join(map(str, list(obj)[:8]))
        raise CheckpointError(f"checkpoint {p} holds no state dict under 'net' (top-level keys: {keys})")
    raise CheckpointError(f"checkpoint {p} holds a {type(obj).__name__}, not a dict with a 'net' state dict")


def guess_variant(state_dict: Mapping[str, torch.Tensor]) -> Optional[str]:
    """Which SGLATrack variant a state dict looks like (``deit``, ``vit``, ``eva``), or ``None``."""
    if not any(k.startswith("backbone.blocks.") for k in state_dict):
        return None
    if any(k.endswith("attn.q_bias") for k in state_dict) or any(".mlp.fc1_g." in k for k in state_dict):
        return "eva"
    pos = state_dict.get("backbone.pos_embed")
    if pos is not None and pos.ndim == 3:
        extra = pos.shape[1] - round(pos.shape[1] ** 0.5) ** 2
        return {2: "deit", 1: "vit"}.get(extra)
    return None


def check_state_dict(model: nn.Module, state_dict: Mapping[str, torch.Tensor], source: str = "checkpoint",
                     variant: str = "") -> None:
    """Strict key/shape check; raises :class:`CheckpointError` naming the first problems and the variant the
    file looks like."""
    expected = model.state_dict()
    missing = [k for k in expected if k not in state_dict]
    unexpected = [k for k in state_dict if k not in expected]
    mismatched = [f"{k}: file {tuple(state_dict[k].shape)} vs model {tuple(v.shape)}"
                  for k, v in expected.items() if k in state_dict and tuple(state_dict[k].shape) != tuple(v.shape)]
    if not (missing or unexpected or mismatched):
        return
    parts = []
    for label, items in (("missing keys", missing), ("unexpected keys", unexpected),
                         ("shape mismatches", mismatched)):
        if items:
            more = f" ... ({len(items)} in all)" if len(items) > 5 else ""
            parts.append(f"{label}: {', '.join(items[:5])}{more}")
    guess = guess_variant(state_dict)
    looks = (f"the file looks like SGLATrack variant '{guess}'" if guess
             else "the file does not look like an SGLATrack checkpoint")
    raise CheckpointError(f"{source} does not match SGLATrack-{variant or '?'}: " + "; ".join(parts)
                          + f"; {looks}")


def load_into(model: nn.Module, path: str | os.PathLike[str], variant: str = "") -> None:
    """Read ``path`` and load it strictly into ``model`` (see :func:`check_state_dict`)."""
    sd = read_checkpoint(path)
    check_state_dict(model, sd, source=f"checkpoint {path}", variant=variant)
    model.load_state_dict(sd, strict=True)


def save_checkpoint(model: nn.Module | Mapping[str, torch.Tensor], path: str | os.PathLike[str],
                    **extra: Any) -> Path:
    """Write ``{'net': state_dict, **extra}`` atomically (temporary file + rename) in the official format."""
    sd = model.state_dict() if isinstance(model, nn.Module) else dict(model)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=p.name, suffix=".tmp")
    os.close(fd)
    try:
        torch.save({"net": {k: v.detach().cpu() for k, v in sd.items()}, **extra}, tmp)
        os.replace(tmp, p)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return p
