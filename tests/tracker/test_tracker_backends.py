"""Inference backends against the eager float32 reference: golden vectors for the float32 paths; same blocks,
bounded box deviations and synthetic-benchmark AUC for reduced precision; the automatic choice and errors."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from tracker.errors import TrackerError
from tracker.inference import available_backends, auto_backend, cpu_has_bf16, decode_maps
from tracker.inference.graphs import FusedCenterHead
from tracker.models import build_sglatrack
from tracker.preprocessing import sample_target
from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker
from tracker.weights import project_weights

#: float32 backends (other summation order, fused kernels): box within this of the official box.
FP32_BOX_TOL_PX = 1e-3
#: Reduced precision (bf16 / fp16), stated tolerance on the golden open-loop run (random weights): when the
#: score-map peak is in the same cell as the reference's, the box is within this many frame pixels ...
LOWP_SAME_CELL_TOL_PX = 2.0
#: ... a different peak cell is only accepted where the reference map is a near tie there (reference score
#: at that cell within this fraction of the reference peak) ...
LOWP_NEAR_TIE = 0.02
#: ... and on at least this share of the frames the peak cell is the reference's.
LOWP_MIN_SAME_CELL = 0.9
#: Success AUC of a reduced-precision backend within this many points of the eager reference.
AUC_TOL_POINTS = 0.5

FP32_BACKENDS = [b for b in ("torch-fp32", "openvino-fp32", "onnxruntime") if b in available_backends()]
LOWP_BACKENDS = [b for b in ("torch-bf16", "openvino") if b in available_backends() and cpu_has_bf16()]


def _cfg(backend: str, **kw) -> SGLATrackConfig:
    return SGLATrackConfig(backend=backend, **kw)


def test_this_machine_runs_the_exported_backends():
    """CI and this machine have OpenVINO and ONNX Runtime installed: the guards below must not all skip."""
    assert "openvino-fp32" in FP32_BACKENDS and "torch-fp32" in FP32_BACKENDS


@pytest.mark.parametrize("backend", FP32_BACKENDS)
@pytest.mark.parametrize("run", ["closed", "open"])
@pytest.mark.slow
def test_fp32_backends_reproduce_the_golden_run(golden_checkpoint, golden_sequence, backend, run):
    d = golden_sequence
    t = SGLATrackTracker.from_checkpoint(golden_checkpoint, _cfg(backend))
    t.initialize(d["frames"][0], d["init_box"])
    for k in range(1, 40):
        prior = d["openloop_states"][k] if run == "open" else None
        r = t.track(d["frames"][k], prior_box=prior)
        np.testing.assert_allclose(r.box_xywh, d[f"{run}_boxes"][k], rtol=0, atol=FP32_BOX_TOL_PX,
                                   err_msg=f"{backend} frame {k}")
        assert r.selected_block == d[f"{run}_selected_block"][k - 1], (backend, k)
        assert r.blocks_run == (0, 1, 2, 3, 4, 5, r.selected_block)


def _lowp_check(golden_checkpoint, d, backend: str, device: str = "cpu") -> None:
    ref = SGLATrackTracker.from_checkpoint(golden_checkpoint, _cfg("eager"))
    low = SGLATrackTracker.from_checkpoint(golden_checkpoint, _cfg(backend, device=device))
    for t in (ref, low):
        t.initialize(d["frames"][0], d["init_box"])
    same_cell = 0
    for k in range(1, 40):
        crop = sample_target(d["frames"][k], tuple(d["openloop_states"][k]), 4.0, 256)
        a, b = ref.backend.run(crop.image), low.backend.run(crop.image)
        assert b.selected_block == a.selected_block == d["open_selected_block"][k - 1], (backend, k)
        box_a, peak_a, idx_a = decode_maps(a.maps)
        box_b, _, idx_b = decode_maps(b.maps)
        if idx_a == idx_b:
            same_cell += 1
            dev_px = np.abs(np.subtract(box_a, box_b)).max() * 256 / crop.resize_factor  # crop units -> frame px
            assert dev_px <= LOWP_SAME_CELL_TOL_PX, (backend, k, dev_px)
        else:
            at_b = float(a.maps[0].reshape(-1)[idx_b])
            assert at_b >= (1 - LOWP_NEAR_TIE) * peak_a, (backend, k, at_b, peak_a)
    assert same_cell >= LOWP_MIN_SAME_CELL * 39, (backend, same_cell)


@pytest.mark.skipif(not LOWP_BACKENDS, reason="this CPU has no bfloat16 units (amx_bf16 / avx512_bf16)")
@pytest.mark.parametrize("backend", LOWP_BACKENDS)
@pytest.mark.slow
def test_reduced_precision_backends_on_the_golden_open_loop_run(golden_checkpoint, golden_sequence, backend):
    _lowp_check(golden_checkpoint, golden_sequence, backend)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_cuda_fp16_on_the_golden_open_loop_run(golden_checkpoint, golden_sequence):
    _lowp_check(golden_checkpoint, golden_sequence, "cuda-fp16", device="cuda")


def test_fp16_graphs_of_cuda_fp16_on_the_cpu(golden_checkpoint, golden_sequence):
    """What cuda-fp16 runs (the split graphs in float16), checked here in CPU float16 arithmetic so that the
    code path is covered without a GPU (the test above runs it on CUDA where one is present)."""
    from tracker.inference.base import BackendOptions
    from tracker.inference.split import TorchSplitBackend

    d = golden_sequence
    ref = SGLATrackTracker.from_checkpoint(golden_checkpoint, _cfg("eager"))
    fp16 = TorchSplitBackend(ref.network, BackendOptions(), "cuda-fp16", torch.float16, torch.device("cpu"))
    template = sample_target(d["frames"][0], tuple(d["init_box"]), 2.0, 128).image
    ref.backend.set_template(template)
    fp16.set_template(template)
    for k in range(1, 40, 4):
        crop = sample_target(d["frames"][k], tuple(d["openloop_states"][k]), 4.0, 256)
        a, b = ref.backend.run(crop.image), fp16.run(crop.image)
        assert b.selected_block == a.selected_block == d["open_selected_block"][k - 1], k
        assert np.abs(a.maps - b.maps).max() < 0.02, k  # measured about 4e-3


@pytest.mark.slow
@pytest.mark.skipif(not LOWP_BACKENDS or project_weights() is None,
                    reason="needs a CPU with bfloat16 units and the shipped weights")
@pytest.mark.slow
def test_reduced_precision_keeps_the_synthetic_benchmark_auc():
    from sim_replay.benchmarking.backend_accuracy import synthetic_auc

    rows = synthetic_auc(str(project_weights()), LOWP_BACKENDS,
                         sequences=["default", "occlusion_trees", "distractor_crossing"], max_frames=100)
    for row in rows:
        assert row.frames == 3 * 100
        assert abs(row.delta_points) <= AUC_TOL_POINTS, row
        assert row.reference_auc > 60.0, row  # the comparison means something: the reference does track


def test_fused_head_equals_the_reference_head():
    torch.manual_seed(0)
    net = build_sglatrack("deit").eval()
    for m in net.box_head.modules():  # non-trivial BatchNorm statistics
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.2, 0.2)
    feat = torch.randn(1, 192, 16, 16)
    with torch.no_grad():
        ref = net.box_head(feat)
        fused = FusedCenterHead(net.box_head)(feat)
    for a, b in zip(ref, (fused[0], fused[2], fused[1])):  # reference order: score, size, offset
        torch.testing.assert_close(b, a, rtol=0, atol=2e-5)


def test_template_embedding_runs_once_per_target_not_per_frame():
    torch.manual_seed(0)
    net = build_sglatrack("deit")
    calls = []
    net.backbone.patch_embed.register_forward_hook(lambda *a: calls.append(1))
    t = SGLATrackTracker(net, _cfg("torch-fp32"))
    frame = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    t.initialize(frame, (100, 100, 40, 30))
    assert len(calls) == 1
    for _ in range(3):
        t.track(frame)
    assert len(calls) == 1


def test_backends_report_blocks_per_mode():
    torch.manual_seed(0)
    net = build_sglatrack("deit")
    frame = np.random.default_rng(1).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    for mode, blocks in (("fixed", (0, 1, 2, 3, 4, 5, 9)), ("full", tuple(range(12)))):
        ref = SGLATrackTracker(net, _cfg("eager", mode=mode, fixed_block=9))
        fast = SGLATrackTracker(net, _cfg("torch-fp32", mode=mode, fixed_block=9))
        for t in (ref, fast):
            t.initialize(frame, (100, 100, 40, 30))
        a, b = ref.track(frame), fast.track(frame)
        assert a.blocks_run == b.blocks_run == blocks
        np.testing.assert_allclose(b.box_xywh, a.box_xywh, rtol=0, atol=FP32_BOX_TOL_PX)


def test_auto_choice():
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    assert auto_backend("adaptive", "vit", cpu) == "eager"
    assert auto_backend("direct", "eva", cpu) == "eager"
    assert auto_backend("direct", "vit", cuda) == "cuda-fp16"
    assert auto_backend("direct", "vit", cpu) == ("openvino" if "openvino-fp32" in available_backends() else
                                                   "torch-bf16" if cpu_has_bf16() else "eager")
    torch.manual_seed(0)
    t = SGLATrackTracker(build_sglatrack("deit"), SGLATrackConfig(mode="adaptive"))
    assert t.backend.name == "eager"


@pytest.mark.parametrize("kw, match", [
    ({"backend": "tensorrt"}, "unknown inference backend 'tensorrt'"),
    ({"backend": "torch-fp32", "mode": "adaptive"}, "runs modes direct, fixed, full, not 'adaptive'.*--backend eager"),
    ({"backend": "cuda-fp16"}, "runs on a CUDA device"),
    ({"backend": "threads-bad", "threads": 0}, "unknown inference backend"),
    ({"backend": "openvino", "threads": 0}, "threads must be at least 1"),
])
def test_backend_errors_are_clear(kw, match):
    torch.manual_seed(0)
    with pytest.raises(TrackerError, match=match):
        SGLATrackTracker(build_sglatrack("deit"), SGLATrackConfig(**kw))


def test_eva_needs_the_eager_backend():
    with pytest.raises(TrackerError, match="variant 'eva' needs --backend eager"):
        SGLATrackTracker(build_sglatrack("eva"), SGLATrackConfig(variant="eva", backend="torch-bf16"))


def test_missing_runtime_is_named(monkeypatch):
    import tracker.inference.openvino_backend as ovb

    monkeypatch.setattr(ovb, "openvino_available", lambda: False)
    with pytest.raises(TrackerError, match=r"needs the openvino package \(pip install openvino\)"):
        SGLATrackTracker(build_sglatrack("deit"), SGLATrackConfig(backend="openvino-fp32"))
