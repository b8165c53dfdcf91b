"""Network-level equivalence with the official implementation (golden forward.npz)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from tracker.checkpoint import read_checkpoint
from tracker.losses import gaussian_heatmap, sglatrack_loss, similarity_target
from tracker.models import build_sglatrack
from tracker.preprocessing import hann_window

ATOL = 1e-5
ATOL_LOOSE = 1e-4  # offset_map, backbone_feat (README's suggested tolerances)


def _close(actual: torch.Tensor, expected: np.ndarray, atol: float = ATOL) -> None:
    a = actual.detach().cpu().numpy()
    assert a.shape == expected.shape
    np.testing.assert_allclose(a, expected, rtol=0, atol=atol)


@pytest.fixture(scope="module")
def model(golden_checkpoint):
    torch.manual_seed(0)
    m = build_sglatrack("deit")
    sd = read_checkpoint(golden_checkpoint)
    m.load_state_dict(sd, strict=True)
    return m


def test_checkpoint_loads_strictly_with_safe_loader(golden_checkpoint):
    raw = torch.load(golden_checkpoint, map_location="cpu", weights_only=True)
    assert set(raw) == {"net"} and len(raw["net"]) == 248
    m = build_sglatrack("deit")
    res = m.load_state_dict(read_checkpoint(golden_checkpoint), strict=True)
    assert not res.missing_keys and not res.unexpected_keys


def test_keys_match_official_layout(golden_dir):
    lines = [ln.split("\t") for ln in (golden_dir / "keys.txt").read_text().splitlines() if not ln.startswith("#")]
    official = {k: tuple(int(s) for s in shape.strip("()").split(",") if s.strip()) for k, shape, _ in lines}
    ours = {k: tuple(v.shape) for k, v in build_sglatrack("deit").state_dict().items()}
    assert ours == official


def test_eval_batch1_reproduces_every_output(model, golden_forward):
    d = golden_forward
    model.eval()
    with torch.no_grad():
        tokens_in = model.backbone.embed(torch.from_numpy(d["template"]), torch.from_numpy(d["search"]))
        out = model(torch.from_numpy(d["template"]), torch.from_numpy(d["search"]))
    _close(tokens_in, d["tokens_in"])
    bb = out.backbone
    _close(bb.mlp_in, d["mlp_in"])
    _close(bb.pro, d["pro"])
    assert bb.selected_block.tolist() == d["selected_block"].tolist()
    assert bb.blocks_run == d["blocks_run"].tolist()
    _close(bb.tokens, d["backbone_feat"], ATOL_LOOSE)
    _close(out.score_map, d["score_map"])
    _close(out.size_map, d["size_map"])
    _close(out.offset_map, d["offset_map"], ATOL_LOOSE)
    _close(out.pred_boxes, d["pred_boxes"])
    window = hann_window(16)
    _close(window, d["hann_window"])
    boxes, _, _ = model.box_head.decode(window * out.score_map, out.size_map, out.offset_map)
    _close(boxes, d["pred_box_hann"])


def test_block5_tokens(model, golden_forward):
    d = golden_forward
    model.eval()
    captured = {}
    h = model.backbone.blocks[5].register_forward_hook(lambda m, i, o: captured.setdefault("t", o))
    with torch.no_grad():
        model(torch.from_numpy(d["template"]), torch.from_numpy(d["search"]))
    h.remove()
    _close(captured["t"], d["tokens_block5"], ATOL_LOOSE)


def test_eval_batch4_quirk_and_one_at_a_time(model, golden_forward):
    d = golden_forward
    model.eval()
    with torch.no_grad():
        out = model(torch.from_numpy(d["template_b4"]), torch.from_numpy(d["search_b4"]))
    _close(out.backbone.pro, d["eval_b4_pro"])
    assert out.backbone.blocks_run == d["eval_b4_blocks_run"].tolist()
    _close(out.pred_boxes, d["eval_b4_pred_boxes"])
    _close(out.score_map, d["eval_b4_score_map"])
    for i in range(4):
        with torch.no_grad():
            o1 = model(torch.from_numpy(d["template_b4"][i:i + 1]), torch.from_numpy(d["search_b4"][i:i + 1]))
        _close(o1.pred_boxes, d["eval_b1x4_pred_boxes"][i:i + 1])
        _close(o1.score_map, d["eval_b1x4_score_map"][i:i + 1])
    # The quirk is real: samples whose choice is not the lowest chosen block differ between the two.
    sel = d["eval_b4_pro"].argmax(1)
    later = sel != sel.min()
    assert later.any()
    assert not np.allclose(d["eval_b4_score_map"][later], d["eval_b1x4_score_map"][later])


def test_training_mode_similarity_target_and_losses(model, golden_forward):
    d = golden_forward
    model.train()
    try:
        out = model(torch.from_numpy(d["template_b4"]), torch.from_numpy(d["search_b4"]))
    finally:
        model.eval()
    bb = out.backbone
    _close(bb.mlp_in, d["train_mlp_in"])
    _close(bb.pro, d["train_pro"])
    assert bb.selected_block.tolist() == d["train_selected_block"].tolist()
    _close(bb.tokens, d["train_backbone_feat"], ATOL_LOOSE)
    _close(out.score_map, d["train_score_map"])
    _close(out.size_map, d["train_size_map"])
    _close(out.offset_map, d["train_offset_map"], ATOL_LOOSE)
    _close(out.pred_boxes, d["train_pred_boxes"])
    _close(bb.cos_tensor, d["train_cos_tensor"])
    # We reproduced the aliasing, not the "intended" block-5 similarity.
    assert not np.allclose(bb.cos_tensor.numpy(), d["train_cos_tensor_nonaliased_DIAGNOSTIC"], rtol=0, atol=1e-7)
    _close(similarity_target(bb.cos_tensor), d["train_pro_target"])
    # Blocks in call order with the number of rows each ran on.
    sel = bb.selected_block.tolist()
    expected_calls = [(b, n) for b, n in d["train_blocks_run"].tolist()]
    ours = [(b, 4) for b in range(6)] + [(b, sel.count(b)) for b in sorted(set(sel))] + [(b, 4) for b in range(6, 12)]
    assert ours == expected_calls
    assert bb.blocks_run == [b for b, _ in expected_calls]
    gt = torch.from_numpy(d["train_search_anno"])[-1]
    heat = gaussian_heatmap(gt)
    _close(heat, d["train_gt_heatmap"])
    loss = sglatrack_loss(out.pred_boxes, out.score_map, gt, bb.pro, bb.cos_tensor)
    for name, key in (("total", "train_loss_total"), ("giou", "train_loss_giou"), ("l1", "train_loss_l1"),
                      ("focal", "train_loss_focal"), ("similarity", "train_loss_pro"), ("mean_iou", "train_mean_iou")):
        assert float(getattr(loss, name).detach()) == pytest.approx(float(d[key]), rel=1e-5, abs=1e-6), name
    loss.total.backward()
    # The similarity loss reaches the selection MLP and the early blocks (MLP input is not detached).
    assert model.backbone.MLP.fc1.weight.grad is not None
    assert model.backbone.blocks[0].attn.qkv.weight.grad.abs().sum() > 0
    model.zero_grad(set_to_none=True)
