"""OpenVINO graph conversion goes through ``torch.export`` (no ``torch.jit.trace`` deprecation warnings on a
first run, issue 15) and gives the module's outputs."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

pytest.importorskip("openvino")

from tracker.inference.openvino_backend import converted_model  # noqa: E402


class _Block(torch.nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.proj = torch.nn.Linear(16, 8)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.proj(x) @ self.proj(x).transpose(-1, -2), dim=-1)


@pytest.mark.parametrize("cached", [False, True], ids=["no cache", "graph cache"])
def test_conversion_warns_nothing_and_matches_torch(cached, tmp_path, monkeypatch):
    import openvino as ov

    if cached:
        monkeypatch.setenv("SGLAFOLLOW_CACHE_DIR", str(tmp_path))
    else:
        monkeypatch.setattr("tracker.inference.openvino_backend.cache_dir", lambda _name: None)
    torch.manual_seed(0)
    module = _Block().eval()
    x = torch.randn(1, 5, 16)
    core = ov.Core()
    with warnings.catch_warnings(record=True) as caught, torch.no_grad():
        warnings.simplefilter("always")
        model = converted_model(core, module, (x,))
        expected = module(x).numpy()
    assert not [w for w in caught if "torch.jit" in str(w.message)], [str(w.message) for w in caught]
    got = core.compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": "f32"})([x.numpy()])[0]
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
