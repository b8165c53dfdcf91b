"""``sglafollow train``: train SGLATrack (official losses incl. the layer-wise similarity loss).

    sglafollow train --out results/train                      # built-in synthetic aerial scenes
    sglafollow train --config train.toml --out results/train  # your datasets and options
    sglafollow train --config train.toml --out results/train --resume
    sglafollow train --config train.toml --out results/train --resume --chunk-epochs 2   # in chunks
    torchrun --nproc-per-node 4 -m app.cli train --config train.toml --out results/train   # multi-GPU

Writes checkpoints in the official ``{'net': ...}`` format (``checkpoint_epNNNN.pth.tar``, ``last.pth.tar``),
``train_log.jsonl`` (per-step losses), ``history.json`` (per epoch: losses, held-out IoU, validation AUC,
selected-block distribution) and ``loss_curve.png``. ``--export FILE`` writes the last weights as float16.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from common.errors import UserError

# Composition root: the training data and validation come from sim_replay (imported inside run()).


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train SGLATrack (synthetic scenes or your datasets)", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", metavar="FILE", help="training configuration (TOML); default: synthetic scenes")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--resume", action="store_true", help="continue from DIR/last.pth.tar")
    p.add_argument("--chunk-epochs", type=int, metavar="N",
                   help="train at most N epochs in this run, then stop (continue later with --resume)")
    p.add_argument("--fit-selection", action="store_true",
                   help="after training, fit the selection module to a per-sample target ([selection_fit] in the "
                        "configuration); writes DIR/selection_fitted.pth.tar and DIR/selection_fit.json")
    p.add_argument("--export", metavar="FILE", help="after training, write the weights as float16 to FILE")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim_replay.training.config import build_sources, build_validation, load_training_file
    from tracker.training.data import PairSampler
    from tracker.training.imagenet_init import load_initial_weights
    from tracker.training.trainer import Trainer, export_weights

    if args.chunk_epochs is not None and args.chunk_epochs < 1:
        raise UserError(f"--chunk-epochs: must be >= 1, got {args.chunk_epochs}")
    from app.output_paths import check_output_dir, check_output_file

    out = check_output_dir(args.out, "--out", "training run")
    if args.export:
        check_output_file(args.export, "--export", "weights file")
    tf = load_training_file(args.config)
    last = out / "last.pth.tar"
    if args.resume and not last.is_file():
        raise UserError(f"--resume: no {last} to continue from")
    if not args.resume and last.is_file():
        raise UserError(f"{out} already holds a training run (last.pth.tar); use --resume or another --out")
    init = None
    if tf.train.init_checkpoint:
        if not Path(tf.train.init_checkpoint).is_file():
            raise UserError(f"train.init_checkpoint: file not found: {tf.train.init_checkpoint}")
        init = lambda model: load_initial_weights(model, tf.train.init_checkpoint)  # noqa: E731
    progress = not args.quiet
    sampler = PairSampler(build_sources(tf, progress), tf.train.sampling)
    val_sampler, validate = build_validation(tf, progress)
    try:
        trainer = Trainer(tf.train, sampler, val_sampler, validate=validate, init=init)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.resume:
        trainer.resume(last)
    trainer.run(out, progress=progress, max_epochs=args.chunk_epochs)
    if trainer.epoch < tf.train.epochs:
        print(f"stopped after epoch {trainer.epoch} of {tf.train.epochs}; continue with --resume")
    weights = last
    if args.fit_selection:
        weights = _fit_selection(trainer.model, sampler, tf.selection_fit, out)
    if args.export:
        export_weights(weights, Path(args.export))
        print(f"weights exported to {args.export}")
    return 0


def _fit_selection(model, sampler, cfg, out: Path) -> Path:
    """The selection-fit stage (:mod:`tracker.training.selection`): report printed and written as JSON."""
    import json

    from tracker.checkpoint import save_checkpoint
    from tracker.training.selection import collect_features, fit_selection

    feats = collect_features(model, sampler, cfg.pairs, cfg.seed)
    report = fit_selection(model, feats, cfg)
    (out / "selection_fit.json").write_text(json.dumps(report.as_dict(), indent=1), encoding="utf-8")
    path = save_checkpoint(model, out / "selection_fitted.pth.tar")
    chosen = ", ".join(f"{k}: {v:.0%}" for k, v in report.chosen_blocks.items() if v)
    fixed = ", ".join(f"{k}: {v:.3f}" for k, v in report.mean_iou_fixed.items())
    print(f"selection fit ({report.target}, {report.train_pairs} pairs, {report.heldout_pairs} held out): blocks "
          f"chosen {chosen}; agreement with the target {report.agreement:.0%}; held-out mean IoU of the chosen "
          f"block {report.mean_iou_chosen:.3f} (before the fit {report.mean_iou_before:.3f}; fixed blocks {fixed}; "
          f"oracle {report.mean_iou_oracle:.3f}) -> {path}")
    return path
