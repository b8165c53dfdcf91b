"""Checkpoint container: official format, trainer files with foreign pickled classes, clear errors."""
from __future__ import annotations

import pickle
import sys
import types

import pytest
import torch

from tracker.checkpoint import guess_variant, load_into, read_checkpoint, save_checkpoint
from tracker.errors import CheckpointError
from tracker.models import build_sglatrack
from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker


def test_missing_file_names_the_path(tmp_path):
    p = tmp_path / "nope.pth.tar"
    with pytest.raises(CheckpointError, match=str(p)):
        read_checkpoint(p)


def test_save_and_load_roundtrip_in_official_format(tmp_path):
    torch.manual_seed(1)
    m = build_sglatrack("deit")
    p = save_checkpoint(m, tmp_path / "sub" / "ck.pth.tar")
    raw = torch.load(p, map_location="cpu", weights_only=True)
    assert list(raw) == ["net"]
    m2 = build_sglatrack("deit")
    load_into(m2, p, variant="deit")
    for k, v in m.state_dict().items():
        assert torch.equal(v, m2.state_dict()[k]), k
    assert not list(tmp_path.joinpath("sub").glob("*.tmp"))


def test_trainer_file_with_unknown_pickled_classes_loads(tmp_path):
    """Official trainer checkpoints pickle the official code's own classes (settings): they must load without
    those classes and yield the 'net' state dict."""
    mod = types.ModuleType("official_lib_train_admin_settings")
    Settings = type("Settings", (), {"__module__": mod.__name__})
    mod.Settings = Settings
    sys.modules[mod.__name__] = mod
    try:
        s = Settings()
        s.env = {"workspace_dir": "/x"}
        torch.manual_seed(2)
        m = build_sglatrack("deit")
        p = tmp_path / "sglatrack_ep0297.pth.tar"
        torch.save({"epoch": 297, "actor_type": "SGLATrackActor", "net_type": "SGLATrack", "net": m.state_dict(),
                    "net_info": None, "constructor": None, "optimizer": {"state": {}}, "stats": None,
                    "settings": s}, p)
    finally:
        del sys.modules[mod.__name__]
    with pytest.raises(pickle.UnpicklingError):
        torch.load(p, map_location="cpu", weights_only=True)
    sd = read_checkpoint(p)
    assert torch.equal(sd["backbone.MLP.fc2.bias"], m.state_dict()["backbone.MLP.fc2.bias"])
    t = SGLATrackTracker.from_checkpoint(p)
    assert t.network.backbone.MLP.fc2.bias.shape == (6,)


def test_wrong_variant_error_names_keys_and_guess(tmp_path):
    p = save_checkpoint(build_sglatrack("eva"), tmp_path / "eva.pth.tar")
    with pytest.raises(CheckpointError) as e:
        SGLATrackTracker.from_checkpoint(p, SGLATrackConfig(variant="deit"))
    msg = str(e.value)
    assert "missing keys: backbone.blocks.0.attn.qkv.bias" in msg
    assert "unexpected keys" in msg and "looks like SGLATrack variant 'eva'" in msg
    p2 = save_checkpoint(build_sglatrack("vit"), tmp_path / "vit.pth.tar")
    with pytest.raises(CheckpointError, match=r"shape mismatches: backbone.pos_embed: file \(1, 197, 192\) vs model "
                                              r"\(1, 198, 192\).*variant 'vit'"):
        load_into(build_sglatrack("deit"), p2, variant="deit")


def test_not_a_checkpoint(tmp_path):
    bad = tmp_path / "bad.pth"
    bad.write_bytes(b"this is not a torch file")
    with pytest.raises(CheckpointError, match="cannot read checkpoint"):
        read_checkpoint(bad)
    other = tmp_path / "other.pth"
    torch.save({"foo": 1}, other)
    with pytest.raises(CheckpointError, match="no state dict"):
        read_checkpoint(other)
    torch.save({"net": {"fc.weight": torch.zeros(2)}}, other)
    with pytest.raises(CheckpointError, match="does not look like an SGLATrack checkpoint"):
        load_into(build_sglatrack("deit"), other)


def test_truncated_file_is_a_clear_error(tmp_path):
    p = save_checkpoint(build_sglatrack("deit"), tmp_path / "ck.pth.tar")
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cannot read checkpoint"):
        read_checkpoint(p)


def test_guess_variant(golden_checkpoint):
    assert guess_variant(read_checkpoint(golden_checkpoint)) == "deit"
    assert guess_variant(build_sglatrack("vit").state_dict()) == "vit"
    assert guess_variant(build_sglatrack("eva").state_dict()) == "eva"
    assert guess_variant({"x": torch.zeros(1)}) is None
