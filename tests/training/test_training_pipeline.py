"""Training: similarity targets against the golden vectors, loss decreases, exact resume, export/load,
ImageNet initialisation, configuration errors, training-set readers."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import timm
import torch

from app.cli import main
from common.errors import UserError
from tracker.checkpoint import save_checkpoint
from tracker.losses import sglatrack_loss
from tracker.models import build_sglatrack
from tracker.sglatrack import SGLATrackTracker
from tracker.training.data import InMemoryVideo, PairSampler, SamplingConfig, WeightedSource
from tracker.training.imagenet_init import load_imagenet_backbone, resize_pos_embed
from tracker.training.trainer import TrainConfig, Trainer, export_weights


def _toy_videos(n_videos: int = 3, n_frames: int = 12, seed: int = 0) -> list[InMemoryVideo]:
    """A coloured square drifting over a textured background: learnable in a few steps."""
    rng = np.random.default_rng(seed)
    vids = []
    for v in range(n_videos):
        bg = cv2.resize(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), (320, 240), interpolation=cv2.INTER_CUBIC)
        frames, boxes = [], []
        for i in range(n_frames):
            f = bg.copy()
            x, y = 100 + 6 * i + 10 * v, 80 + 3 * i
            f[y:y + 30, x:x + 30] = (255, 40, 40)
            f[y + 10:y + 20, x + 10:x + 20] = (255, 255, 0)
            frames.append(f)
            boxes.append((x, y, 30, 30))
        vids.append(InMemoryVideo(f"toy{v}", frames, boxes))
    return vids


def _config(**kw) -> TrainConfig:
    base = dict(epochs=1, samples_per_epoch=8, batch_size=4, amp="off", drop_path_rate=0.1, val_pairs=4,
                log_every=1, explore_prob=0.2, similarity_target="paper")
    base.update(kw)
    return TrainConfig(**base)


def test_similarity_targets_match_the_golden_training_vectors(golden_checkpoint, golden_forward):
    d = golden_forward
    m = build_sglatrack("deit")
    m.load_state_dict(torch.load(golden_checkpoint, weights_only=True)["net"])
    m.train()
    for target, key in (("official", "train_cos_tensor"), ("paper", "train_cos_tensor_nonaliased_DIAGNOSTIC")):
        m.backbone.similarity_target = target
        out = m(torch.from_numpy(d["template_b4"]), torch.from_numpy(d["search_b4"]))
        np.testing.assert_allclose(out.backbone.cos_tensor.detach().numpy(), d[key], rtol=0, atol=1e-6)


def test_pairs_are_well_formed():
    s = PairSampler([WeightedSource("toy", _toy_videos())])
    b = s.batch(6, (0, 0, 0))
    assert b.template.shape == (6, 3, 128, 128) and b.search.shape == (6, 3, 256, 256)
    c = b.boxes[:, :2] + b.boxes[:, 2:] / 2
    assert torch.all((c > 0) & (c < 1)) and torch.all(b.boxes[:, 2:] > 0)
    # Without jitter the template target sits in the centre and the search target too.
    s0 = PairSampler([WeightedSource("toy", _toy_videos())], SamplingConfig(center_jitter=0, scale_jitter=0,
                                                                              flip_prob=0, gray_prob=0))
    _, _, box = s0.sample(np.random.default_rng(1))
    assert box[0] + box[2] / 2 == pytest.approx(0.5, abs=0.02) and box[2] == pytest.approx(0.25, abs=0.02)
    torch.testing.assert_close(s.batch(2, (5, 1, 2)).search, s.batch(2, (5, 1, 2)).search)  # deterministic


@pytest.mark.slow
def test_a_few_steps_reduce_the_loss():
    sampler = PairSampler([WeightedSource("toy", _toy_videos())])
    tr = Trainer(_config(samples_per_epoch=4 * 12, explore_prob=0.0), sampler)
    fixed = sampler.batch(8, (99, 0, 0))

    def loss() -> float:
        tr.model.train()
        with torch.no_grad():
            out = tr.model(fixed.template, fixed.search)
        return float(sglatrack_loss(out.pred_boxes, out.score_map, fixed.boxes, out.backbone.pro,
                                    out.backbone.cos_tensor).total)

    before = loss()
    for step in range(12):
        tr.train_step(step)
    after = loss()
    assert after < 0.7 * before, (before, after)


@pytest.mark.slow
def test_resume_continues_bit_exactly(tmp_path):
    sampler = PairSampler([WeightedSource("toy", _toy_videos())])
    a = Trainer(_config(epochs=2), sampler)
    a.run(tmp_path / "a", progress=False)
    b = Trainer(_config(epochs=1), sampler)
    b.run(tmp_path / "b", progress=False)
    c = Trainer(_config(epochs=2), sampler)
    c.resume(tmp_path / "b" / "last.pth.tar")
    assert c.epoch == 1
    c.run(tmp_path / "b", progress=False)
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, c.model.state_dict()[k]), k
    hist = json.loads((tmp_path / "b" / "history.json").read_text())
    assert [h["epoch"] for h in hist] == [1, 2] and set(hist[0]["val_selected_blocks"]) == {str(k) for k in range(6, 12)}
    assert (tmp_path / "b" / "loss_curve.png").is_file()
    assert (tmp_path / "b" / "checkpoint_ep0002.pth.tar").is_file()


@pytest.mark.slow
def test_trained_file_loads_in_the_tracker(tmp_path):
    tr = Trainer(_config(), PairSampler([WeightedSource("toy", _toy_videos())]))
    tr.run(tmp_path, progress=False)
    half = export_weights(tmp_path / "last.pth.tar", tmp_path / "weights_fp16.pth.tar")
    raw = torch.load(half, weights_only=True)
    assert raw["net"]["backbone.blocks.0.attn.qkv.weight"].dtype == torch.float16
    t = SGLATrackTracker.from_checkpoint(half)
    v = _toy_videos()[0]
    t.initialize(v.frame(0), v.box(0))
    r = t.track(v.frame(1))
    assert np.all(np.isfinite(r.box_xywh)) and 6 <= r.selected_block <= 11
    # The full trainer file (optimizer etc.) also loads in the tracker (only 'net' is used).
    SGLATrackTracker.from_checkpoint(tmp_path / "last.pth.tar")


def test_imagenet_initialisation_resizes_positional_embeddings(tmp_path):
    vit = timm.create_model("vit_tiny_patch16_224", pretrained=False, num_classes=1000)
    sd = vit.state_dict()
    sd["pos_embed"] = torch.randn_like(sd["pos_embed"])
    p = tmp_path / "vit_tiny_imagenet.pth"
    torch.save({"model": sd}, p)
    m = build_sglatrack("vit")
    loaded = load_imagenet_backbone(m, p)
    assert "blocks.11.mlp.fc2.weight" in loaded
    assert torch.equal(m.backbone.blocks[3].attn.qkv.weight, sd["blocks.3.attn.qkv.weight"])
    assert m.backbone.pos_embed_z.shape == (1, 64, 192) and m.backbone.pos_embed_x.shape == (1, 256, 192)
    torch.testing.assert_close(m.backbone.pos_embed_x, resize_pos_embed(sd["pos_embed"], 1, 16))
    const = torch.ones(1, 197, 4)
    torch.testing.assert_close(resize_pos_embed(const, 1, 8), torch.ones(1, 64, 4))
    # A DeiT-distilled file (2 prefix tokens) into the DeiT* model.
    deit = build_sglatrack("deit")
    sd2 = dict(sd)
    sd2["pos_embed"] = torch.randn(1, 198, 192)
    save_checkpoint(sd2, tmp_path / "deit.pth")
    load_imagenet_backbone(deit, tmp_path / "deit.pth")
    torch.testing.assert_close(deit.backbone.pos_embed_z, resize_pos_embed(sd2["pos_embed"], 2, 8))


def test_bad_training_configurations_are_clear_errors(tmp_path, capsys):
    bad = tmp_path / "t.toml"
    bad.write_text("[train]\nepochz = 3\n[[data]]\nformat = 'got10k'\nroot = '/nonexistent/got'\n")
    assert main(["train", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "train.epochz: unknown key (did you mean 'train.epochs'?)" in err
    bad.write_text("[train]\namp = 'fp8'\n[[data]]\nformat = 'got10k'\nroot = '/nonexistent/got'\n")
    assert main(["train", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "train.amp" in err and "data[0].root: folder not found: /nonexistent/got" in err
    assert main(["train", "--out", str(tmp_path / "o"), "--resume"]) == 2
    assert "no " in capsys.readouterr().err


def test_trackingnet_and_coco_layouts(tmp_path):
    from sim_replay.training.data import coco_videos, trackingnet_videos

    tn = tmp_path / "TrackingNet"
    (tn / "TRAIN_0" / "frames" / "seqA").mkdir(parents=True)
    (tn / "TRAIN_0" / "anno").mkdir(parents=True)
    for i in range(3):
        cv2.imwrite(str(tn / "TRAIN_0" / "frames" / "seqA" / f"{i}.jpg"), np.zeros((40, 50, 3), np.uint8))
    (tn / "TRAIN_0" / "anno" / "seqA.txt").write_text("1,2,10,12\n2,3,10,12\n3,4,10,12\n")
    vids = trackingnet_videos(tn)
    assert len(vids) == 1 and len(vids[0]) == 3 and vids[0].box(2) == (3.0, 4.0, 10.0, 12.0)
    assert vids[0].frame(0).shape == (40, 50, 3)
    (tn / "TRAIN_0" / "anno" / "seqA.txt").write_text("1,2,10,12\n2,3,10,12\n3,4,10,12\n4,5,10,12\n")
    with pytest.raises(UserError, match="seqA: frame .*3.jpg missing"):
        trackingnet_videos(tn)
    coco = tmp_path / "coco"
    (coco / "annotations").mkdir(parents=True)
    (coco / "train2017").mkdir()
    cv2.imwrite(str(coco / "train2017" / "a.jpg"), np.zeros((60, 80, 3), np.uint8))
    (coco / "annotations" / "instances_train2017.json").write_text(json.dumps({
        "images": [{"id": 1, "file_name": "a.jpg"}],
        "annotations": [{"id": 5, "image_id": 1, "bbox": [10, 10, 20, 30], "area": 600, "iscrowd": 0},
                        {"id": 6, "image_id": 1, "bbox": [0, 0, 2, 2], "area": 4, "iscrowd": 0}]}))
    cv = coco_videos(coco)
    assert [v.name for v in cv] == ["coco/5"] and cv[0].box(0) == (10.0, 10.0, 20.0, 30.0)
    (coco / "annotations" / "instances_train2017.json").write_text("{")
    with pytest.raises(UserError, match="malformed"):
        coco_videos(coco)


def test_similarity_losses():
    from tracker.losses import similarity_loss

    pro = torch.tensor([[0.9, 0.2, 0.1, 0.1, 0.1, 0.1], [0.1, 0.1, 0.1, 0.1, 0.1, 0.8]])
    cos = torch.tensor([[0.99, 0.5, 0.5, 0.5, 0.5, 0.5], [0.5, 0.99, 0.5, 0.5, 0.5, 0.5]])
    target = torch.tensor([[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0]])
    assert float(similarity_loss(pro, cos, "l1")) == pytest.approx(float((pro - target).abs().mean()))
    logits = torch.log(pro / (1 - pro))
    expected = -(torch.log_softmax(logits, 1)[0, 0] + torch.log_softmax(logits, 1)[1, 1]) / 2
    assert float(similarity_loss(pro, cos, "ce")) == pytest.approx(float(expected), rel=1e-5)
    with pytest.raises(ValueError, match="similarity loss"):
        similarity_loss(pro, cos, "l2")
    assert "similarity_loss" in " ".join(TrainConfig(similarity_loss="kl").problems())
