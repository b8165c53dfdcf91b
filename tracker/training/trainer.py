"""The SGLATrack trainer: official optimiser and losses, resumable checkpoints in the official container.

* AdamW; learning rate ``lr`` (4e-4) for the head, ``lr * backbone_multiplier`` (4e-5) for the backbone and
  the selection module (they live under ``backbone.``, as in the official code); weight decay 1e-4; step decay
  by ``lr_drop_factor`` at ``lr_drop_epoch``; gradient norm clipped at 0.1.
* Loss ``2 GIoU + 5 L1 + 1 focal + 0.2 L_sim`` (:func:`tracker.losses.sglatrack_loss`) with the similarity
  target chosen by ``similarity_target`` (``official`` or ``paper``).
* Mixed precision: ``bf16`` autocast on CPU (and CUDA), ``fp16`` with a gradient scaler on CUDA, or ``off``.
* Multi-process training with ``torch.distributed`` when launched by ``torchrun`` (``WORLD_SIZE`` > 1): the
  model is wrapped in DistributedDataParallel, each rank draws its own samples, rank 0 writes files.
* Every epoch writes ``checkpoint_epNNNN.pth.tar`` and ``last.pth.tar``: ``{'net': state_dict, ...}`` plus the
  trainer state (optimizer, scheduler, RNG, step), so ``--resume`` continues exactly where it stopped. Batches
  are drawn with ``default_rng((seed, epoch, step, rank))``, so a resumed run sees the same data.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch
from torch import nn

from tracker.checkpoint import save_checkpoint
from tracker.losses import SIMILARITY_LOSSES, sglatrack_loss
from tracker.models import SGLATrack, build_sglatrack
from tracker.models.backbone import SIMILARITY_TARGETS
from tracker.names import VARIANT_NAMES
from tracker.training.data import PairSampler, SamplingConfig

AMP_MODES = ("off", "bf16", "fp16")


@dataclass
class OptimConfig:
    """Optimiser: head learning rate ``lr``; backbone ``lr * backbone_multiplier``; the selection module
    ``lr * selection_multiplier`` (0: the backbone's, as in the official code, where it sits under ``backbone.``;
    a small MLP learning a per-sample choice needs more than the backbone's fine-tuning rate)."""

    lr: float = 4e-4
    backbone_multiplier: float = 0.1
    selection_multiplier: float = 0.0
    weight_decay: float = 1e-4
    lr_drop_epoch: int = 240
    lr_drop_factor: float = 0.1
    grad_clip_norm: float = 0.1


@dataclass
class TrainConfig:
    """A training run.

    Attributes:
        variant: ``deit`` / ``vit`` / ``eva``.
        epochs, samples_per_epoch, batch_size: schedule (steps per epoch = samples // batch).
        seed: run seed (data, initialisation).
        amp: ``off``, ``bf16`` or ``fp16`` (CUDA only).
        device: ``cpu`` or ``cuda``.
        drop_path_rate: stochastic depth of the backbone blocks.
        similarity_target: ``official`` (code behaviour) or ``paper`` (definition in the paper).
        similarity_loss: ``l1`` (official), ``ce`` (cross-entropy) or ``soft_ce`` (cross-entropy against the
            softmax of the similarities at ``similarity_temperature``; see :func:`tracker.losses.similarity_loss`).
        explore_prob, explore_decay_epochs: selection balancing: a sample runs a random candidate block with
            this probability, decaying linearly to 0 over ``explore_decay_epochs`` (0 = constant).
        val_pairs: held-out pairs scored after every epoch (mean IoU, selected-block distribution).
        log_every: steps between progress lines.
        init_checkpoint: ImageNet DeiT/ViT weights to start the backbone from (None: from scratch).
        torch_threads: CPU threads for torch (0: torch's default). On a CPU shared with other work use 1:
            oversubscribed OpenMP threads slow training down several times.
    """

    variant: str = "deit"
    epochs: int = 10
    samples_per_epoch: int = 1600
    batch_size: int = 16
    seed: int = 1
    amp: str = "bf16"
    device: str = "cpu"
    drop_path_rate: float = 0.1
    similarity_target: str = "official"
    similarity_loss: str = "l1"
    similarity_temperature: float = 0.002
    explore_prob: float = 0.0
    explore_decay_epochs: int = 0
    val_pairs: int = 64
    log_every: int = 10
    init_checkpoint: Optional[str] = None
    torch_threads: int = 0
    optim: OptimConfig = field(default_factory=OptimConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)

    def problems(self) -> list[str]:
        """Every invalid value, as ``key: problem``."""
        p = []
        if self.variant not in VARIANT_NAMES:
            p.append(f"variant: unknown {self.variant!r} ({', '.join(VARIANT_NAMES)})")
        for k in ("epochs", "samples_per_epoch", "batch_size", "log_every"):
            if getattr(self, k) < 1:
                p.append(f"{k}: must be >= 1, got {getattr(self, k)}")
        if self.samples_per_epoch < self.batch_size:
            p.append(f"samples_per_epoch: {self.samples_per_epoch} is less than one batch ({self.batch_size})")
        if self.amp not in AMP_MODES:
            p.append(f"amp: must be one of {AMP_MODES}, got {self.amp!r}")
        if self.amp == "fp16" and self.device == "cpu":
            p.append("amp: fp16 needs device cuda (use bf16 on CPU)")
        if self.device not in ("cpu", "cuda") and not self.device.startswith("cuda:"):
            p.append(f"device: must be cpu or cuda, got {self.device!r}")
        if self.similarity_target not in SIMILARITY_TARGETS:
            p.append(f"similarity_target: must be one of {SIMILARITY_TARGETS}, got {self.similarity_target!r}")
        if self.similarity_loss not in SIMILARITY_LOSSES:
            p.append(f"similarity_loss: must be one of {SIMILARITY_LOSSES}, got {self.similarity_loss!r}")
        if not 0.0 <= self.explore_prob <= 1.0:
            p.append(f"explore_prob: must be in [0, 1], got {self.explore_prob}")
        if self.torch_threads < 0:
            p.append(f"torch_threads: must be >= 0, got {self.torch_threads}")
        if not 0.0 <= self.drop_path_rate < 1.0:
            p.append(f"drop_path_rate: must be in [0, 1), got {self.drop_path_rate}")
        o = self.optim
        for k in ("lr", "backbone_multiplier", "grad_clip_norm", "lr_drop_factor"):
            if not getattr(o, k) > 0:
                p.append(f"optim.{k}: must be > 0, got {getattr(o, k)}")
        if not 0 < self.similarity_temperature <= 1:
            p.append(f"similarity_temperature: must be in (0, 1] (cosine units), got {self.similarity_temperature}")
        if o.selection_multiplier < 0:
            p.append(f"optim.selection_multiplier: must be >= 0, got {o.selection_multiplier}")
        if o.weight_decay < 0:
            p.append(f"optim.weight_decay: must be >= 0, got {o.weight_decay}")
        p.extend(self.sampling.uav.problems("sampling.uav."))
        return p


@dataclass
class EpochStats:
    """One epoch: mean losses, validation mean IoU, selected-block histogram (block -> fraction), times."""

    epoch: int
    loss: dict[str, float]
    val_mean_iou: float
    val_selected_blocks: dict[int, float]
    extra: dict[str, Any]
    seconds: float


def _distributed() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    return world, rank


class Trainer:
    """Runs training of one SGLATrack model on a :class:`PairSampler`.

    ``validate(model) -> dict`` (optional) is called after every epoch on rank 0 with the model in eval mode;
    its numbers (e.g. a tracking AUC on held-out sequences) are logged with the epoch.
    """

    def __init__(self, config: TrainConfig, sampler: PairSampler, val_sampler: Optional[PairSampler] = None,
                 validate: Optional[Callable[[SGLATrack], dict[str, float]]] = None,
                 init: Optional[Callable[[SGLATrack], None]] = None) -> None:
        problems = config.problems()
        if problems:
            raise ValueError("training configuration: " + "; ".join(problems))
        self.cfg = config
        self.sampler = sampler
        self.val_sampler = val_sampler or sampler
        self.validate = validate
        self.world, self.rank = _distributed()
        self.device = torch.device(config.device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError("training configuration: device cuda requested but CUDA is not available")
        if self.world > 1 and not torch.distributed.is_initialized():
            backend = "nccl" if self.device.type == "cuda" else "gloo"
            torch.distributed.init_process_group(backend)
            if self.device.type == "cuda":
                self.device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        if config.torch_threads > 0:
            torch.set_num_threads(config.torch_threads)
        torch.manual_seed(config.seed)
        self.model = build_sglatrack(config.variant, drop_path_rate=config.drop_path_rate).to(self.device)
        if init is not None:
            init(self.model)
        self.model.backbone.similarity_target = config.similarity_target
        self.net: nn.Module = self.model
        if self.world > 1:
            self.net = nn.parallel.DistributedDataParallel(
                self.model, device_ids=[self.device.index] if self.device.type == "cuda" else None,
                find_unused_parameters=True)
        o = config.optim
        named = list(self.model.named_parameters())
        head = [p for n, p in named if not n.startswith("backbone.")]
        backbone = [p for n, p in named if n.startswith("backbone.") and not n.startswith("backbone.MLP.")]
        selection = [p for n, p in named if n.startswith("backbone.MLP.")]
        groups = [{"params": head, "lr": o.lr}, {"params": backbone, "lr": o.lr * o.backbone_multiplier}]
        if o.selection_multiplier > 0:
            groups.append({"params": selection, "lr": o.lr * o.selection_multiplier})
        else:
            groups[1]["params"] = backbone + selection
        self.optimizer = torch.optim.AdamW(groups, lr=o.lr, weight_decay=o.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.StepLR(self.optimizer, o.lr_drop_epoch, gamma=o.lr_drop_factor)
        self.scaler = torch.amp.GradScaler("cuda") if config.amp == "fp16" else None
        self.epoch = 0  # epochs completed
        self.history: list[EpochStats] = []
        self.step_log: list[dict[str, float]] = []

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, Any]:
        return {"epoch": self.epoch, "optimizer": self.optimizer.state_dict(), "scheduler": self.scheduler.state_dict(),
                "torch_rng": torch.get_rng_state(), "config": dataclasses.asdict(self.cfg),
                "history": [dataclasses.asdict(h) for h in self.history], "net_type": f"SGLATrack-{self.cfg.variant}"}

    def save(self, out_dir: Path) -> Path:
        out_dir.mkdir(parents=True, exist_ok=True)
        path = save_checkpoint(self.model, out_dir / f"checkpoint_ep{self.epoch:04d}.pth.tar", **self.state())
        save_checkpoint(self.model, out_dir / "last.pth.tar", **self.state())
        return path

    def resume(self, path: Path) -> None:
        """Continue from a checkpoint written by :meth:`save` (same configuration)."""
        ck = torch.load(path, map_location="cpu", weights_only=True)
        missing = [k for k in ("net", "epoch", "optimizer", "scheduler", "torch_rng") if k not in ck]
        if missing:
            raise ValueError(f"{path} is not a trainer checkpoint (missing {', '.join(missing)})")
        self.model.load_state_dict(ck["net"], strict=True)
        self.optimizer.load_state_dict(ck["optimizer"])
        self.scheduler.load_state_dict(ck["scheduler"])
        torch.set_rng_state(ck["torch_rng"])
        self.epoch = int(ck["epoch"])
        self.history = [EpochStats(**{**h, "val_selected_blocks": {int(k): v for k, v in h["val_selected_blocks"].items()}})
                        for h in ck.get("history", [])]

    # ------------------------------------------------------------------ training
    def _autocast(self):
        if self.cfg.amp == "off":
            return torch.autocast(self.device.type, enabled=False)
        dtype = torch.bfloat16 if self.cfg.amp == "bf16" else torch.float16
        return torch.autocast(self.device.type, dtype=dtype)

    def _explore(self) -> float:
        c = self.cfg
        if c.explore_decay_epochs <= 0:
            return c.explore_prob
        return c.explore_prob * max(0.0, 1.0 - self.epoch / c.explore_decay_epochs)

    def train_step(self, step: int) -> dict[str, float]:
        c = self.cfg
        batch = self.sampler.batch(c.batch_size, (c.seed, self.epoch, step, self.rank))
        t, s, gt = (x.to(self.device) for x in (batch.template, batch.search, batch.boxes))
        self.model.train()
        self.model.backbone.explore_prob = self._explore()
        with self._autocast():
            out = self.net(t, s)
        bb = out.backbone
        loss = sglatrack_loss(out.pred_boxes.float(), out.score_map.float(), gt, bb.pro.float(), bb.cos_tensor.float(),
                              similarity_kind=c.similarity_loss, similarity_temperature=c.similarity_temperature)
        self.optimizer.zero_grad(set_to_none=True)
        if self.scaler is not None:
            self.scaler.scale(loss.total).backward()
            self.scaler.unscale_(self.optimizer)
        else:
            loss.total.backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), c.optim.grad_clip_norm)
        if self.scaler is not None:
            self.scaler.step(self.optimizer)
            self.scaler.update()
        else:
            self.optimizer.step()
        return {"total": float(loss.total.detach()), "giou": float(loss.giou), "l1": float(loss.l1),
                "focal": float(loss.focal), "similarity": float(loss.similarity), "iou": float(loss.mean_iou)}

    @torch.no_grad()
    def evaluate_pairs(self) -> tuple[float, dict[int, float]]:
        """Mean IoU of the decoded box on ``val_pairs`` held-out pairs (one at a time, eval mode) and the
        distribution of the block chosen by the selection module."""
        from tracker.losses import box_cxcywh_to_xyxy, box_iou, box_xywh_to_xyxy

        self.model.eval()
        n = self.cfg.val_pairs
        batch = self.val_sampler.batch(n, (self.cfg.seed + 7919, 0, 0, 0))
        ious, blocks = [], []
        for i in range(n):
            out = self.model(batch.template[i:i + 1].to(self.device), batch.search[i:i + 1].to(self.device))
            pred = box_cxcywh_to_xyxy(out.pred_boxes.view(1, 4).float())
            gt = box_xywh_to_xyxy(batch.boxes[i:i + 1].to(self.device)).clamp(0, 1)
            ious.append(float(box_iou(pred, gt)[0][0]))
            if out.backbone.selected_block is not None:
                blocks.append(int(out.backbone.selected_block[0]))
        hist = {k: blocks.count(k) / max(len(blocks), 1) for k in self.model.cfg.candidate_blocks}
        return float(np.mean(ious)), hist

    def run(self, out_dir: Path, progress: bool = True, max_epochs: Optional[int] = None) -> list[EpochStats]:
        """Train until ``epochs`` are completed (continuing after :meth:`resume`), or for at most ``max_epochs``
        more epochs in this call (a chunk: the next ``resume`` + ``run`` goes on from there)."""
        c = self.cfg
        stop_at = c.epochs if max_epochs is None else min(c.epochs, self.epoch + max_epochs)
        steps = c.samples_per_epoch // (c.batch_size * self.world)
        out_dir = Path(out_dir)
        main = self.rank == 0
        if main:
            out_dir.mkdir(parents=True, exist_ok=True)
        log_path = out_dir / "train_log.jsonl"
        while self.epoch < stop_at:
            t0 = time.monotonic()
            sums: dict[str, float] = {}
            for step in range(steps):
                losses = self.train_step(step)
                for k, v in losses.items():
                    sums[k] = sums.get(k, 0.0) + v
                if main:
                    rec = {"epoch": self.epoch + 1, "step": step + 1, **losses}
                    with open(log_path, "a", encoding="utf-8") as f:
                        f.write(json.dumps(rec) + "\n")
                    if progress and ((step + 1) % c.log_every == 0 or step + 1 == steps):
                        done = (step + 1) / steps
                        eta = (time.monotonic() - t0) / done * (1 - done)
                        print(f"\repoch {self.epoch + 1}/{c.epochs} [{'#' * int(done * 20):<20}] step {step + 1}/{steps} "
                              f"loss {losses['total']:.3f} (giou {losses['giou']:.3f} l1 {losses['l1']:.3f} focal "
                              f"{losses['focal']:.3f} sim {losses['similarity']:.3f}) iou {losses['iou']:.2f} "
                              f"eta {eta:4.0f}s", end="", file=sys.stderr, flush=True)
            self.scheduler.step()
            self.epoch += 1
            if main:
                if progress:
                    print(file=sys.stderr)
                miou, hist = self.evaluate_pairs()
                extra = self.validate(self.model) if self.validate is not None else {}
                st = EpochStats(self.epoch, {k: v / steps for k, v in sums.items()}, miou, hist, extra,
                                time.monotonic() - t0)
                self.history.append(st)
                self.save(out_dir)
                self._write_summary(out_dir, log_path)
                if progress:
                    chosen = ", ".join(f"{k}: {v:.0%}" for k, v in hist.items() if v)
                    more = "".join(f", {k} {v:.3f}" for k, v in extra.items())
                    print(f"epoch {self.epoch}: loss {st.loss.get('total', math.nan):.3f}, held-out mean IoU {miou:.3f}"
                          f"{more}; selected blocks {chosen}", file=sys.stderr)
        return self.history

    def _write_summary(self, out_dir: Path, log_path: Path) -> None:
        with open(out_dir / "history.json", "w", encoding="utf-8") as f:
            json.dump([dataclasses.asdict(h) for h in self.history], f, indent=1)
        try:
            plot_loss_curve(log_path, self.history, out_dir / "loss_curve.png")
        except Exception as exc:  # a plotting problem must not stop training
            print(f"warning: loss curve not written: {exc}", file=sys.stderr)


def plot_loss_curve(log_path: Path, history: list[EpochStats], png: Path) -> Path:
    """Loss terms per step (smoothed) and held-out IoU per epoch, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in open(log_path, encoding="utf-8") if line.strip()]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(1, len(rows) + 1)
    for key in ("total", "giou", "l1", "focal", "similarity"):
        y = np.array([r[key] for r in rows])
        k = max(1, len(y) // 50)
        ys = np.convolve(y, np.ones(k) / k, mode="valid")
        a.plot(x[k - 1:], ys, label=key)
    a.set_yscale("log")
    a.set_xlabel("step")
    a.set_ylabel("loss (smoothed)")
    a.legend()
    a.set_title("training losses")
    if history:
        e = [h.epoch for h in history]
        b.plot(e, [h.val_mean_iou for h in history], "o-", label="held-out pairs: mean IoU")
        for key in sorted({k for h in history for k in h.extra}):
            b.plot(e, [h.extra.get(key, np.nan) for h in history], "s--", label=key)
        b.set_xlabel("epoch")
        b.set_ylim(0, 1)
        b.legend()
        b.set_title("validation")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return png


def export_weights(checkpoint: Path, out: Path, half: bool = True) -> Path:
    """Write only the model weights (official ``{'net': ...}`` container), optionally in float16, for shipping."""
    ck = torch.load(checkpoint, map_location="cpu", weights_only=True)
    net = {k: (v.half() if half and v.is_floating_point() else v) for k, v in ck["net"].items()}
    meta = {k: ck[k] for k in ("epoch", "net_type") if k in ck}
    return save_checkpoint(net, out, **meta)
