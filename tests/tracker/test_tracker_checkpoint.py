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


@pytest.mark.slow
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


@pytest.mark.parametrize("dtype, bad, kinds", [(torch.float32, float("nan"), "NaN"),
                                               (torch.float16, float("inf"), "inf"),
                                               (torch.float64, float("-inf"), "inf")])
def test_non_finite_weights_are_refused_naming_file_and_tensor(tmp_path, dtype, bad, kinds):
    """Issue 15: a checkpoint with NaN weights loaded and gave constant 0,0,10,10 boxes with exit 0."""
    torch.manual_seed(0)
    sd = {k: v.to(dtype) if v.is_floating_point() else v for k, v in build_sglatrack("deit").state_dict().items()}
    name = "backbone.blocks.3.attn.qkv.weight"
    sd[name][5, 7] = bad
    sd[name][9, 1] = bad
    p = save_checkpoint(sd, tmp_path / "bad.pth.tar")
    with pytest.raises(CheckpointError) as e:
        SGLATrackTracker.from_checkpoint(p, SGLATrackConfig(variant="deit"))
    msg = str(e.value)
    assert str(p) in msg and f"tensor {name} (576, 192) holds 2 non-finite value(s) ({kinds}; first at index (5, 7))" in msg


def test_first_bad_tensor_in_file_order_is_named_and_finite_large_values_pass(tmp_path):
    sd = {"a": torch.full((3,), 6.0e4, dtype=torch.float16), "b": torch.tensor([1.0, float("nan")]),
          "c": torch.tensor([float("inf")]), "steps": torch.tensor([2**62]), "d": torch.full((4,), 1e308, dtype=torch.float64)}
    p = tmp_path / "x.pth"
    torch.save({"net": sd}, p)
    with pytest.raises(CheckpointError, match=r"tensor b \(2,\) holds 1 non-finite value\(s\) \(NaN; first at index \(1,\)\)"):
        read_checkpoint(p)
    del sd["b"], sd["c"]
    torch.save({"net": sd}, p)           # float16 near its max and float64 near 1e308 are finite: accepted
    assert set(read_checkpoint(p)) == {"a", "steps", "d"}


def test_replay_with_a_nan_checkpoint_exits_2_with_one_line(tmp_path, capsys):
    from app.cli import main

    sd = build_sglatrack("deit").state_dict()
    sd["box_head.conv1_ctr.0.weight"].fill_(float("nan"))
    p = save_checkpoint(sd, tmp_path / "nan.pth.tar")
    assert main(["replay", "--checkpoint", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(p) in err and "box_head.conv1_ctr.0.weight" in err
