"""Accuracy guard of the inference backends: success AUC of each backend on the synthetic benchmark
(held-out scenes rendered with exact ground truth), next to the eager float32 reference, on the same frames."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional, Sequence


from sim_replay.benchmarking.benchmark import track_sequence
from sim_replay.datasets import load_dataset
from sim_replay.evaluation.ope import average_scores, evaluate_sequence
from tracker.sglatrack import SGLATrackConfig, SGLATrackTracker


@dataclass(frozen=True)
class BackendAccuracy:
    """Success AUC (percent, 0..100) of ``backend`` and of the eager reference on the same sequences."""

    backend: str
    auc: float
    reference_auc: float
    sequences: int
    frames: int

    @property
    def delta_points(self) -> float:
        """``auc - reference_auc`` in AUC points."""
        return self.auc - self.reference_auc


def synthetic_auc(checkpoint: str, backends: Sequence[str], config: Optional[SGLATrackConfig] = None,
                  sequences: Optional[Sequence[str]] = None, max_frames: int = 200, seed: int = 0
                  ) -> list[BackendAccuracy]:
    """Run the eager reference and each of ``backends`` over the synthetic benchmark (``seed``, ``max_frames``
    per sequence, all built-in scenarios unless ``sequences`` names some) and return their AUCs."""
    dataset = load_dataset("synthetic", None, sequences=sequences, options={"seed": seed, "max_frames": max_frames})
    base = config or SGLATrackConfig()
    seqs = list(dataset.sequences)
    names = ["eager", *[b for b in backends if b != "eager"]]
    trackers = {b: SGLATrackTracker.from_checkpoint(checkpoint, replace(base, backend=b)) for b in names}
    scores: dict[str, list] = {b: [] for b in names}
    for s in seqs:
        for b, tracker in trackers.items():
            boxes, _, _ = track_sequence(s, tracker)
            scores[b].append(evaluate_sequence(boxes, s.ground_truth, s.valid))
    auc = {b: 100.0 * average_scores(v).auc for b, v in scores.items()}
    frames = sum(s.num_frames for s in seqs)
    return [BackendAccuracy(b, auc[b], auc["eager"], len(seqs), frames) for b in names if b != "eager"]
