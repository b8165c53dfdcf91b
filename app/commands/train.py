"""``sglafollow train``: train SGLATrack (official losses incl. the layer-wise similarity loss).

    sglafollow train --out results/train                      # built-in synthetic aerial scenes
    sglafollow train --config train.toml --out results/train  # your datasets and options
    sglafollow train --config train.toml --out results/train --resume
    torchrun --nproc-per-node 4 -m app.cli train --config train.toml --out results/train   # multi-GPU

Writes checkpoints in the official ``{'net': ...}`` format (``checkpoint_epNNNN.pth.tar``, ``last.pth.tar``),
``train_log.jsonl`` (per-step losses), ``history.json`` (per epoch: losses, held-out IoU, validation AUC,
selected-block distribution) and ``loss_curve.png``. ``--export FILE`` writes the last weights as float16.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from app.errors import UserError

# Composition root: the training data and validation come from sim_replay (imported inside run()).


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train SGLATrack (synthetic scenes or your datasets)", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", metavar="FILE", help="training configuration (TOML); default: synthetic scenes")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--resume", action="store_true", help="continue from DIR/last.pth.tar")
    p.add_argument("--export", metavar="FILE", help="after training, write the weights as float16 to FILE")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim_replay.training_setup import build_sources, build_validation, load_training_file
    from tracker.training.data import PairSampler
    from tracker.training.imagenet_init import load_imagenet_backbone
    from tracker.training.trainer import Trainer, export_weights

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
        init = lambda model: load_imagenet_backbone(model, tf.train.init_checkpoint)  # noqa: E731
    progress = not args.quiet
    sampler = PairSampler(build_sources(tf, progress), tf.train.sampling)
    val_sampler, validate = build_validation(tf, progress)
    try:
        trainer = Trainer(tf.train, sampler, val_sampler, validate=validate, init=init)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.resume:
        trainer.resume(last)
    trainer.run(out, progress=progress)
    if args.export:
        export_weights(last, Path(args.export))
        print(f"weights exported to {args.export}")
    return 0
