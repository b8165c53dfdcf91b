"""Training on scarce real data: YOLO image sets, sequence layouts, copy-paste videos, UAV augmentation,
the per-sample selection loss, fine-tuning from an SGLATrack checkpoint and training in chunks."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch
from skimage import data as skdata

from app.cli import main
from common.errors import UserError
from tracker.checkpoint import save_checkpoint
from tracker.interface import Tracker, TrackResult
from tracker.losses import similarity_loss
from tracker.models import build_sglatrack
from tracker.training.augment import UAVAugmentConfig, augment_search, low_resolution, motion_blur, rotate
from tracker.training.copy_paste import CopyPasteVideo
from tracker.training.data import InMemoryVideo, PairSampler, SamplingConfig, WeightedSource
from tracker.training.imagenet_init import load_initial_weights
from tracker.training.trainer import OptimConfig, TrainConfig, Trainer


def _write_yolo(root, n=3):
    (root / "images" / "a").mkdir(parents=True)
    (root / "labels" / "a").mkdir(parents=True)
    for i in range(n):
        cv2.imwrite(str(root / "images" / "a" / f"im{i}.jpg"), np.full((100, 200, 3), 40 * i, np.uint8))
        (root / "labels" / "a" / f"im{i}.txt").write_text("0 0.5 0.5 0.2 0.4\n3 0.1 0.1 0.01 0.01\n")
    cv2.imwrite(str(root / "images" / "a" / "unlabelled.jpg"), np.zeros((10, 10, 3), np.uint8))
    # A second set one level down (set/images + set/labels), as several sets in one folder are laid out.
    (root / "set2" / "images").mkdir(parents=True)
    (root / "set2" / "labels").mkdir(parents=True)
    cv2.imwrite(str(root / "set2" / "images" / "b.png"), np.zeros((50, 50, 3), np.uint8))
    (root / "set2" / "labels" / "b.txt").write_text("1 0.5 0.5 0.5 0.5\n")


def test_yolo_image_sets_become_one_frame_videos_in_pixels(tmp_path):
    from sim_replay.training.data import read_yolo_boxes, yolo_videos

    _write_yolo(tmp_path / "y")
    rows = read_yolo_boxes(tmp_path / "y")
    assert len(rows) == 4  # the unlabelled image is skipped
    assert rows[3][0].name == "b.png" and np.allclose(rows[3][1], [[12.5, 12.5, 25, 25]])
    # 0.5,0.5,0.2,0.4 of a 200 x 100 image -> x 80, y 30, w 40, h 40; the 2 x 1 px box is under min_area.
    np.testing.assert_allclose(rows[0][1], [[80, 30, 40, 40]])
    vids = yolo_videos(tmp_path / "y")
    assert len(vids) == 4 and len(vids[0]) == 1 and vids[0].box(0) == (80.0, 30.0, 40.0, 40.0)
    assert vids[0].frame(0).shape == (100, 200, 3)
    (tmp_path / "y" / "labels" / "a" / "im1.txt").write_text("0 0.5 0.5 0.2\n")
    with pytest.raises(UserError, match=r"im1.txt line 1: expected 'class cx cy w h'"):
        read_yolo_boxes(tmp_path / "y")
    with pytest.raises(UserError, match="no images"):
        read_yolo_boxes(tmp_path / "y" / "labels")


def test_copy_paste_video_moves_the_real_object_over_the_real_background():
    obj, bg = skdata.astronaut(), skdata.coffee()
    box = (170.0, 30.0, 130.0, 160.0)
    v = CopyPasteVideo("cp", obj, box, bg, seed=5)
    w = CopyPasteVideo("cp", obj, box, bg, seed=5)
    assert len(v) == 40
    assert np.array_equal(v.frame(7), w.frame(7)) and v.box(7) == w.box(7)  # deterministic
    centres = []
    for i in (0, 20, 39):
        f, b = v.frame(i), v.box(i)
        assert f.shape == (360, 640, 3) and f.dtype == np.uint8
        if b is None:
            continue
        x, y, bw, bh = (int(round(t)) for t in b)
        # The pasted pixels are the object's (resized), not the background's.
        ref = cv2.resize(obj[30:190, 170:300], (bw, bh), interpolation=cv2.INTER_AREA).astype(float)
        got = f[y:y + bh, x:x + bw].astype(float)
        assert np.abs(got - ref).mean() < 0.5 * np.abs(bg[:bh, :bw].astype(float) - ref).mean()
        centres.append((x + bw / 2, y + bh / 2))
    assert len(centres) >= 2 and centres[0] != centres[-1]  # it moves
    with pytest.raises(ValueError, match="smaller than 2 px"):
        CopyPasteVideo("bad", obj, (0, 0, 1, 1), bg, seed=1)


def test_copy_paste_source_from_a_training_file(tmp_path, capsys):
    from sim_replay.training.config import build_sources, load_training_file

    _write_yolo(tmp_path / "objects")
    (tmp_path / "bg").mkdir()
    cv2.imwrite(str(tmp_path / "bg" / "ground.jpg"), cv2.cvtColor(skdata.coffee(), cv2.COLOR_RGB2BGR))
    cfg = tmp_path / "train.toml"
    cfg.write_text(f"""
[[data]]
format = "copy_paste"
root = "{tmp_path / 'objects'}"
backgrounds = "{tmp_path / 'bg'}"
videos = 5
frames_per_scene = 12
[[data]]
format = "yolo"
root = "{tmp_path / 'objects'}"
weight = 0.5
""")
    sources = build_sources(load_training_file(cfg), progress=False)
    assert [s.name for s in sources] == ["copy_paste", "yolo"] and len(sources[0].videos) == 5
    assert len(sources[0].videos[0]) == 12
    t, s, b = PairSampler(sources).sample(np.random.default_rng(0))
    assert t.shape == (128, 128, 3) and s.shape == (256, 256, 3) and np.all((b >= 0) & (b <= 1))
    cfg.write_text('[[data]]\nformat = "copy_paste"\nroot = "/nonexistent"\n')
    assert main(["train", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "data[0].backgrounds: required" in err and "data[0].root: folder not found" in err


def test_otb_style_sequences_are_a_training_format(tmp_path, monkeypatch):
    from sim_replay.training.config import build_sources, load_training_file

    seq = tmp_path / "otb" / "car1"
    (seq / "img").mkdir(parents=True)
    for i in range(4):
        cv2.imwrite(str(seq / "img" / f"{i + 1:04d}.jpg"), np.full((60, 80, 3), 30 * i, np.uint8))
    (seq / "groundtruth_rect.txt").write_text("10,10,20,20\n11,10,20,20\n12,10,20,20\n13,10,20,20\n")
    cfg = tmp_path / "t.toml"
    monkeypatch.setenv("HOME", str(tmp_path))
    cfg.write_text('[[data]]\nformat = "otb"\nroot = "~/otb"\n')  # "~" is the user's home, as in a shell
    (src,) = build_sources(load_training_file(cfg), progress=False)
    assert len(src.videos) == 1 and len(src.videos[0]) == 4 and src.videos[0].box(3) == (13.0, 10.0, 20.0, 20.0)


def test_uav_augmentations_keep_the_box_on_the_object():
    img = np.zeros((256, 256, 3), np.uint8)
    img[100:140, 60:200] = 255  # a 140 x 40 bright bar
    box = np.array([60, 100, 140, 40]) / 256
    same, b0 = rotate(img, box, 0.0, 0.0)
    assert np.array_equal(same, img) and np.allclose(b0, box)
    turned, b90 = rotate(img, box, 90.0, 0.0)
    assert b90[2] == pytest.approx(box[3], abs=1 / 256) and b90[3] == pytest.approx(box[2], abs=1 / 256)
    x, y, w, h = (b90 * 256).round().astype(int)
    assert turned[y + 2:y + h - 2, x + 2:x + w - 2].mean() > 250  # the bar is where the new box says
    small = low_resolution(img, 0.25)
    assert small.shape == img.shape and not np.array_equal(small, img)
    blurred = motion_blur(img, 9, 0.0)
    assert blurred[120, 58].min() > 0 and blurred[120, 30].max() == 0  # smeared along x, a few pixels
    assert blurred[97, 120].max() == 0  # not along y
    rng = np.random.default_rng(0)
    cfg = UAVAugmentConfig(low_res_prob=1, motion_blur_prob=1, rotate_prob=1)
    out, b = augment_search(img, box, cfg, rng)
    assert out.shape == img.shape and np.all((b >= 0) & (b <= 1)) and b[2] > 0 and b[3] > 0
    assert UAVAugmentConfig(low_res_prob=1.5).problems() and UAVAugmentConfig(rotate_max_deg=0).problems()
    assert not UAVAugmentConfig().active and not UAVAugmentConfig().problems()
    assert "sampling.uav.motion_blur_prob" in " ".join(
        TrainConfig(sampling=SamplingConfig(uav=UAVAugmentConfig(motion_blur_prob=-1))).problems())


def test_pairs_with_uav_augmentation_and_large_motion():
    frames = [np.full((240, 320, 3), 90, np.uint8) for _ in range(6)]
    for i, f in enumerate(frames):
        f[100:130, 100 + 5 * i:130 + 5 * i] = (255, 0, 0)
    video = InMemoryVideo("v", frames, [(100 + 5 * i, 100, 30, 30) for i in range(6)])
    cfg = SamplingConfig(uav=UAVAugmentConfig(low_res_prob=0.5, motion_blur_prob=0.5, rotate_prob=0.5,
                                              large_motion_prob=1.0))
    sampler = PairSampler([WeightedSource("v", [video])], cfg)
    rng = np.random.default_rng(1)
    offsets = []
    for _ in range(20):
        _, s, b = sampler.sample(rng)
        assert 0 < b[0] + b[2] / 2 < 1 and 0 < b[1] + b[3] / 2 < 1
        offsets.append(abs(b[0] + b[2] / 2 - 0.5))
    plain = PairSampler([WeightedSource("v", [video])])
    rng = np.random.default_rng(1)
    plain_offsets = [abs(b[0] + b[2] / 2 - 0.5) for b in (plain.sample(rng)[2] for _ in range(20))]
    assert np.mean(offsets) > np.mean(plain_offsets)  # a larger centre jitter = larger target motion


def test_soft_similarity_loss_keeps_the_per_sample_ranking():
    cos = torch.tensor([[0.990, 0.985, 0.970, 0.97, 0.97, 0.97], [0.97, 0.97, 0.97, 0.985, 0.990, 0.97]])
    right = torch.tensor([[0.8, 0.5, 0.1, 0.1, 0.1, 0.1], [0.1, 0.1, 0.1, 0.5, 0.8, 0.1]])
    wrong = right.flip(0)
    assert float(similarity_loss(right, cos, "soft_ce")) < float(similarity_loss(wrong, cos, "soft_ce"))
    # A tiny temperature makes the soft target the one-hot: the same value as ce.
    assert float(similarity_loss(right, cos, "soft_ce", temperature=1e-6)) == pytest.approx(
        float(similarity_loss(right, cos, "ce")), rel=1e-4)
    # Gradient descent on the soft loss moves each sample's argmax to its own most similar block.
    logits = torch.zeros(2, 6, requires_grad=True)
    opt = torch.optim.SGD([logits], lr=5.0)
    for _ in range(50):
        opt.zero_grad()
        similarity_loss(torch.sigmoid(logits), cos, "soft_ce").backward()
        opt.step()
    assert logits.argmax(1).tolist() == [0, 4]
    with pytest.raises(ValueError, match="temperature"):
        similarity_loss(right, cos, "soft_ce", temperature=0.0)
    assert "similarity_temperature" in " ".join(TrainConfig(similarity_temperature=0).problems())


def _toy_sampler():
    rng = np.random.default_rng(0)
    bg = cv2.resize(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), (320, 240), interpolation=cv2.INTER_CUBIC)
    frames, boxes = [], []
    for i in range(8):
        f = bg.copy()
        f[80:110, 100 + 6 * i:130 + 6 * i] = (255, 40, 40)
        frames.append(f)
        boxes.append((100 + 6 * i, 80, 30, 30))
    return PairSampler([WeightedSource("toy", [InMemoryVideo("toy", frames, boxes)])])


def _cfg(**kw) -> TrainConfig:
    base = dict(epochs=2, samples_per_epoch=4, batch_size=2, amp="off", val_pairs=2, log_every=1,
                similarity_target="paper")
    base.update(kw)
    return TrainConfig(**base)


def test_selection_module_learning_rate_group():
    t = Trainer(_cfg(optim=OptimConfig(selection_multiplier=2.0)), _toy_sampler())
    lrs = [g["lr"] for g in t.optimizer.param_groups]
    assert lrs == pytest.approx([4e-4, 4e-5, 8e-4])
    mlp = {id(p) for p in t.model.backbone.MLP.parameters()}
    assert {id(p) for p in t.optimizer.param_groups[2]["params"]} == mlp
    official = Trainer(_cfg(), _toy_sampler())
    assert len(official.optimizer.param_groups) == 2
    assert mlp.isdisjoint({id(p) for p in official.optimizer.param_groups[0]["params"]})


def test_fine_tuning_starts_from_a_whole_sglatrack_checkpoint(tmp_path):
    torch.manual_seed(3)
    src = build_sglatrack("deit")
    path = save_checkpoint(src, tmp_path / "start.pth.tar")
    dst = build_sglatrack("deit")
    loaded = load_initial_weights(dst, path)
    assert len(loaded) == len(src.state_dict())
    for k, v in src.state_dict().items():
        assert torch.equal(v, dst.state_dict()[k]), k


@pytest.mark.slow
def test_training_in_chunks_continues_where_it_stopped(tmp_path):
    a = Trainer(_cfg(), _toy_sampler())
    a.run(tmp_path / "a", progress=False)
    b = Trainer(_cfg(), _toy_sampler())
    b.run(tmp_path / "b", progress=False, max_epochs=1)
    assert b.epoch == 1
    c = Trainer(_cfg(), _toy_sampler())
    c.resume(tmp_path / "b" / "last.pth.tar")
    c.run(tmp_path / "b", progress=False, max_epochs=5)
    assert c.epoch == 2
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, c.model.state_dict()[k]), k
    assert main(["train", "--out", str(tmp_path / "x"), "--chunk-epochs", "0"]) == 2
    assert math.isfinite(c.history[-1].val_mean_iou)


def _moving_patch_video(path, n=30):
    rng = np.random.default_rng(4)
    bg = cv2.resize(rng.integers(0, 80, (18, 32, 3), dtype=np.uint8), (320, 180), interpolation=cv2.INTER_CUBIC)
    patch = cv2.cvtColor(cv2.resize(skdata.astronaut()[0:200, 150:350], (40, 40)), cv2.COLOR_RGB2BGR)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 180))
    truth = []
    for i in range(n):
        f = bg.copy()
        x, y = 40 + 5 * i, 60 + (i % 10)
        f[y:y + 40, x:x + 40] = patch
        vw.write(f)
        truth.append((x, y, 40, 40))
    vw.release()
    return truth


class _TemplateTracker(Tracker):
    """A deterministic teacher for the test: normalised cross-correlation of the first frame's patch over each frame
    (MIL, the real teacher's stand-in before, samples randomly and now and then lagged the patch: a flaky test)."""

    name = "template"

    def initialize(self, frame, box_xywh) -> None:
        x, y, w, h = (int(round(v)) for v in box_xywh)
        self.size = (w, h)
        self.patch = frame[y:y + h, x:x + w].copy()

    def track(self, frame, prior_box=None) -> TrackResult:
        scores = cv2.matchTemplate(frame, self.patch, cv2.TM_CCOEFF_NORMED)
        _, best, _, (x, y) = cv2.minMaxLoc(scores)
        return TrackResult((float(x), float(y), float(self.size[0]), float(self.size[1])), max(0.0, float(best)))


def test_teacher_pseudo_labels_follow_real_motion_and_are_cached(tmp_path):
    from sim_replay.training.data import teacher_sources, teacher_videos

    clips = tmp_path / "clips"
    clips.mkdir()
    truth = _moving_patch_video(clips / "a.avi")
    calls = []

    def make():
        calls.append(1)
        return _TemplateTracker()

    srcs = teacher_sources(clips)
    assert srcs == [clips / "a.avi"]
    vids = teacher_videos(srcs, make, tracks_per_source=2, track_frames=20, min_score=0.0, min_track=5,
                          box_px=(30, 40), cache_dir=tmp_path / "cache", progress=False, seed=1)
    assert vids and calls
    for v in vids:
        kept = [i for i in range(len(v)) if v.box(i) is not None]
        assert len(kept) >= 5 and v.frame(0).shape == (180, 320, 3)
    # Boxes on the moving patch move with it (the patch is the only texture that moves).
    moving = [v for v in vids if v.box(0) and abs(v.box(0)[1] - 70) < 30]
    assert moving
    for v in moving:
        last = max(i for i in range(len(v)) if v.box(i) is not None)
        assert v.box(last)[0] - v.box(0)[0] > 2 * last
    n_calls = len(calls)
    again = teacher_videos(srcs, make, tracks_per_source=2, track_frames=20, min_score=0.0, min_track=5,
                           box_px=(30, 40), cache_dir=tmp_path / "cache", progress=False, seed=1)
    assert len(calls) == n_calls  # cached: the teacher did not run again
    assert [[v.box(i) for i in range(len(v))] for v in again] == [[v.box(i) for i in range(len(v))] for v in vids]
    with pytest.raises(UserError, match="not found"):
        teacher_videos([tmp_path / "nope.avi"], make, progress=False)


def test_candidate_features_match_the_network_run_with_each_fixed_block():
    from tracker.losses import box_cxcywh_to_xyxy, box_iou, box_xywh_to_xyxy
    from tracker.training.selection import candidate_features

    torch.manual_seed(0)
    m = build_sglatrack("deit").eval()
    sampler = _toy_sampler()
    b = sampler.batch(3, (0, 0, 0))
    f = candidate_features(m, b.template, b.search, b.boxes)
    assert f.mlp_in.shape == (3, 320) and f.cos.shape == (3, 6) and f.iou.shape == (3, 6)
    gt = box_xywh_to_xyxy(b.boxes).clamp(0, 1)
    for j, k in enumerate(range(6, 12)):
        out = m(b.template, b.search, mode="fixed", fixed_block=k)
        iou, _ = box_iou(box_cxcywh_to_xyxy(out.pred_boxes.view(3, 4)), gt)
        torch.testing.assert_close(f.iou[:, j], iou, rtol=0, atol=1e-5)
    m.train()
    m.backbone.similarity_target = "paper"
    with torch.no_grad():
        cos = m(b.template, b.search).backbone.cos_tensor
    torch.testing.assert_close(f.cos, cos, rtol=0, atol=1e-5)  # the paper's similarity target


def test_selection_fit_follows_a_per_sample_target_and_reports_against_fixed_blocks():
    from tracker.training.selection import CandidateFeatures, SelectionFitConfig, fit_selection

    torch.manual_seed(1)
    m = build_sglatrack("deit")
    n = 1200
    x = 0.05 * torch.randn(n, 320)
    x[:, :6] = torch.randn(n, 6)
    best = x[:, :6].argmax(1)  # the best block of a sample is readable from its input
    iou = torch.full((n, 6), 0.3)
    iou[torch.arange(n), best] = 0.8
    cos = 0.98 + 0.01 * F_one_hot(best)
    feats = CandidateFeatures(x, cos, iou)
    r = fit_selection(m, feats, SelectionFitConfig(target="accuracy", temperature=0.05, epochs=60, lr=3e-3))
    assert r.agreement > 0.75 and r.mean_iou_chosen > max(r.mean_iou_fixed.values()) + 0.2
    assert sum(v > 0.05 for v in r.chosen_blocks.values()) >= 3
    assert r.mean_iou_oracle == pytest.approx(0.8) and r.heldout_pairs == 300
    assert r.loss[-1] < r.loss[0]
    # The fitted MLP is the model's own: the network now picks per sample.
    with torch.no_grad():
        picked = m.backbone.MLP(x[900:]).argmax(1)
    assert (picked == best[900:]).float().mean() > 0.75
    with pytest.raises(ValueError, match="target"):
        fit_selection(m, feats, SelectionFitConfig(target="speed"))


def F_one_hot(idx):
    return torch.nn.functional.one_hot(idx, 6).float()


def test_teacher_source_from_a_training_file_with_nano(tmp_path, nano_models_dir):
    from sim_replay.training.config import build_sources, load_training_file

    clips = tmp_path / "clips"
    clips.mkdir()
    _moving_patch_video(clips / "a.avi", n=30)
    cfg = tmp_path / "t.toml"
    cfg.write_text(f"""cache_dir = "{tmp_path / 'cache'}"
[[data]]
format = "teacher"
root = "{clips}"
teacher_models = "{nano_models_dir}"
tracks_per_source = 2
frames_per_scene = 20
""")
    (src,) = build_sources(load_training_file(cfg), progress=False)
    assert src.name == "teacher" and src.videos
    assert all(sum(v.box(i) is not None for i in range(len(v))) >= 10 for v in src.videos)
    bad = tmp_path / "bad.toml"
    bad.write_text(f"""[[data]]
format = "teacher"
root = "{clips}"
""")
    with pytest.raises(UserError, match="teacher_models: required for teacher nano"):
        load_training_file(bad)


@pytest.mark.slow
def test_train_command_fits_the_selection_and_exports_the_fitted_weights(tmp_path, capsys):
    import json

    seq = tmp_path / "otb" / "car1"
    (seq / "img").mkdir(parents=True)
    rng = np.random.default_rng(0)
    bg = cv2.resize(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), (320, 240), interpolation=cv2.INTER_CUBIC)
    lines = []
    for i in range(6):
        f = bg.copy()
        f[80:110, 100 + 6 * i:130 + 6 * i] = (40, 40, 255)
        cv2.imwrite(str(seq / "img" / f"{i + 1:04d}.jpg"), f)
        lines.append(f"{100 + 6 * i},80,30,30")
    (seq / "groundtruth_rect.txt").write_text("\n".join(lines) + "\n")
    cfg = tmp_path / "t.toml"
    cfg.write_text(f"""cache_dir = "{tmp_path / 'cache'}"
[train]
epochs = 1
samples_per_epoch = 4
batch_size = 2
amp = "off"
val_pairs = 2
[[data]]
format = "otb"
root = "{tmp_path / 'otb'}"
[validation]
scenes = 1
sequences = []
[selection_fit]
pairs = 16
epochs = 5
""")
    out = tmp_path / "run"
    assert main(["train", "--config", str(cfg), "--out", str(out), "--quiet", "--fit-selection",
                 "--export", str(tmp_path / "w.pth.tar")]) == 0
    text = capsys.readouterr().out
    assert "selection fit (similarity, 12 pairs, 4 held out)" in text
    report = json.loads((out / "selection_fit.json").read_text())
    assert set(report["mean_iou_fixed"]) == {str(k) for k in range(6, 12)}
    fitted = torch.load(out / "selection_fitted.pth.tar", weights_only=True)["net"]
    last = torch.load(out / "last.pth.tar", weights_only=True)["net"]
    exported = torch.load(tmp_path / "w.pth.tar", weights_only=True)["net"]
    assert not torch.equal(fitted["backbone.MLP.fc1.weight"], last["backbone.MLP.fc1.weight"])
    assert torch.equal(fitted["box_head.conv1_ctr.0.weight"], last["box_head.conv1_ctr.0.weight"])
    assert torch.equal(exported["backbone.MLP.fc1.weight"].float(), fitted["backbone.MLP.fc1.weight"].half().float())
    cfg.write_text(cfg.read_text().replace('pairs = 16', 'pairs = 2\ntarget = "speed"'))
    assert main(["train", "--config", str(cfg), "--out", str(tmp_path / "run2")]) == 2
    err = capsys.readouterr().err
    assert "selection_fit.pairs: must be >= 8" in err and "selection_fit.target" in err
