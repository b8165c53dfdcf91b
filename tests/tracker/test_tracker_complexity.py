"""Parameter / MAC counts as the paper counts them."""
from __future__ import annotations

import pytest

from tracker.complexity import count_complexity


@pytest.mark.parametrize("variant", ["deit", "vit"])
def test_deit_and_vit_match_the_paper(variant):
    adaptive = count_complexity(variant, "direct")
    full = count_complexity(variant, "full")
    # Exact numbers of the golden README; the paper rounds them to 5.81 M / 1.68 G and 7.98 M / 2.39 G.
    assert adaptive.params == 5_807_211
    assert full.params == 7_979_205
    assert round(adaptive.macs / 1e9, 3) == 1.680
    assert round(full.macs / 1e9, 3) == 2.391
    assert len(adaptive.blocks_run) == 7 and full.blocks_run == tuple(range(12))
    assert 1.35 < full.macs / adaptive.macs < 1.45  # "FLOPs predict about 1.4x"


def test_eva_counts_are_reported():
    adaptive = count_complexity("eva", "direct")
    full = count_complexity("eva", "full")
    assert adaptive.params < full.params and adaptive.macs < full.macs
    # timm EVA-02-tiny blocks: no k bias (-192) but q/v biases outside the qkv module (+384) ... per block.
    assert full.params - count_complexity("deit", "full").params == 12 * 64
