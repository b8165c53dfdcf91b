"""``sglafollow model-info``: parameters and MACs of SGLATrack, counted the way the paper counts."""
from __future__ import annotations

import argparse
import json

from tracker.names import VARIANT_NAMES
from tracker.weights import PROJECT_WEIGHTS, SHIPPED_WEIGHTS_SUMMARY

PAPER = {"deit": (5.81, 1.68, 7.98, 2.39), "vit": (5.81, 1.68, 7.98, 2.39), "eva": (4.15, 1.20, 5.76, 1.73)}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model-info", help="parameters and MACs of the layer-adaptive and full-depth model")
    p.add_argument("--variant", default="deit", choices=VARIANT_NAMES)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tracker.complexity import count_complexity
    from tracker.models import get_variant

    adaptive = count_complexity(args.variant, "direct")
    full = count_complexity(args.variant, "full")
    paper = PAPER[args.variant]
    if args.json:
        print(json.dumps({"variant": args.variant, "layer_adaptive": adaptive.as_dict(), "full": full.as_dict(),
                          "paper": {"layer_adaptive_params_M": paper[0], "layer_adaptive_gmacs": paper[1],
                                    "full_params_M": paper[2], "full_gmacs": paper[3]},
                          "shipped_weights": {"file": PROJECT_WEIGHTS.name, "variant": "deit",
                                              "summary": SHIPPED_WEIGHTS_SUMMARY}}, indent=2))
        return 0
    print(get_variant(args.variant).description)
    print(f"{'path':<32}{'params':>12}{'MACs':>10}{'paper':>18}")
    rows = (("layer-adaptive (direct, l*=6)", adaptive, paper[0], paper[1]),
            ("full depth (12 blocks)", full, paper[2], paper[3]))
    for label, c, pp, pm in rows:
        print(f"{label:<32}{c.params / 1e6:>10.2f} M{c.macs / 1e9:>8.2f} G{pp:>10.2f} M / {pm:.2f} G")
    print("MACs counted thop-style (no attention matmuls), batch 1, template 128 px + search 256 px;"
          " parameters of the modules that run, positional embeddings excluded.")
    print(f"Shipped weights ({PROJECT_WEIGHTS.name}, deit): {SHIPPED_WEIGHTS_SUMMARY}.")
    return 0
