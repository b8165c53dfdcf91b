"""The ``synthetic`` dataset format: the synthetic aerial camera's scenarios rendered as open-loop sequences.

Every scenario becomes one sequence named after the scenario: the scripted follower of
:func:`sim_replay.synthetic.open_loop.iter_open_loop` films the target (camera lag and wobble, image effects),
frames are rendered in memory (RGB uint8, about 0.7 MB per 640 x 360 frame) and the ground truth is exact:
the target's projected box, clipped to the image (pixels, top-left + size). A frame where less than
:data:`MIN_VISIBLE_FRACTION` of the target is visible (hidden by an occluder or out of the image) is invalid
ground truth (NaN row, ``valid`` False), the same rule as :func:`~sim_replay.synthetic.open_loop.render_sequence`.

Which scenarios: the built-ins (``sim_replay/synthetic/scenarios/``) when no root is given, else every
``*.toml`` scenario file found under the root (recursively, sorted by path).

Options (``load_dataset(..., options={...})``, ``--seed`` / ``--max-frames`` on the command line):

* ``seed`` (int >= 0, default 0): replaces each scenario's own ``seed`` (ground layout and tints, sprites,
  sensor noise) and seeds the scripted camera's wobble, so a seed gives the same frames on every run and another
  seed gives other frames. Held-out evaluation uses seeds below 1000; training data uses seeds >= 1000.
* ``max_frames`` (int >= 1, default: the scenario's whole ``duration_s`` x ``camera.fps``): cap on the frames
  of each sequence, to keep runs short.

Attributes per sequence (UAV123 names, so per-attribute tables line up) are measured on the rendered frames'
exact truth, see :func:`sequence_attributes`.
"""
from __future__ import annotations

import dataclasses
from functools import partial
from pathlib import Path
from typing import Any, Optional

import numpy as np

from sim_replay.datasets.errors import DatasetError
from sim_replay.datasets.registry_types import SequenceEntry
from sim_replay.datasets.sequence import InMemorySequence
from sim_replay.synthetic.open_loop import MIN_VISIBLE_FRACTION, render_sequence
from sim_replay.synthetic.scenario import Scenario, ScenarioError, builtin_scenarios, load_scenario

#: Seeds from this value on are reserved for training data (held-out evaluation uses smaller seeds).
TRAINING_SEED_START = 1000

#: Attribute thresholds (UAV123's definitions where it has one).
SCALE_RATIO_LIMIT = 2.0          # sqrt(area / first area) outside [1/2, 2]
ASPECT_RATIO_LIMIT = 2.0         # (w/h) / (first w/h) outside [1/2, 2]
FAST_MOTION_PX = 20.0            # box centre moves more than 20 px between consecutive frames
FULL_OCCLUSION_FRACTION = 0.9    # occluded part of the in-image target at least this
PARTIAL_OCCLUSION_FRACTION = 0.1  # occluded part at least this (and below the full-occlusion level)
OUT_OF_VIEW_IN_FRAME = 0.9       # part of the target inside the image below this

ATTRIBUTE_NAMES = ("Scale Variation", "Aspect Ratio Change", "Fast Motion", "Full Occlusion", "Partial Occlusion",
                   "Out-of-View", "Similar Object")


class SyntheticSequence(InMemorySequence):
    """A rendered scenario. Attributes besides :class:`Sequence`'s: ``scenario`` (as rendered, with the
    dataset seed), ``seed``, ``visible_fraction`` / ``in_frame_fraction`` / ``occluded_fraction`` (N,) of the
    target per frame (0..1).

    Pickling sends the recipe (scenario, seed, frame count), not the frames: a worker process or a Ray task
    re-renders the sequence, which gives identical frames (the renderer is deterministic for a seed).
    """

    def __init__(self, scenario: Scenario, seed: int, num_frames: int) -> None:
        r = render_sequence(scenario, num_frames, seed, min_visible=MIN_VISIBLE_FRACTION)
        self.scenario = scenario
        self.seed = seed
        self.visible_fraction = r.visible_fraction
        self.in_frame_fraction = r.in_frame_fraction
        self.occluded_fraction = r.occluded_fraction
        attributes = sequence_attributes(r.gt_boxes, r.in_frame_fraction, r.occluded_fraction, r.distractor_seen)
        super().__init__(scenario.name, r.frames, r.gt_boxes, attributes=attributes, fps=r.fps)

    def __reduce__(self):
        return (SyntheticSequence, (self.scenario, self.seed, self.num_frames))


def sequence_attributes(gt: np.ndarray, in_frame: np.ndarray, occluded: np.ndarray,
                        distractor_seen: bool) -> dict[str, bool]:
    """Attributes of a rendered sequence from its exact truth.

    Args:
        gt: (N, 4) boxes ``(x, y, w, h)`` in pixels, NaN rows where invalid (row 0 valid).
        in_frame: (N,) part of the target's projection inside the image, 0..1.
        occluded: (N,) part of the in-image target hidden by occluders, 0..1.
        distractor_seen: a distractor (look-alike object) was at least partly in the image in some frame.

    Returns ``{name: present}`` for :data:`ATTRIBUTE_NAMES`: Scale Variation (``sqrt(area_i / area_0)``
    outside [1/2, 2]), Aspect Ratio Change (``(w_i/h_i) / (w_0/h_0)`` outside [1/2, 2]), Fast Motion (box
    centre moves > 20 px between consecutive valid frames), Full Occlusion (occluded >= 0.9 in some frame),
    Partial Occlusion (0.1 <= occluded < 0.9), Out-of-View (in_frame < 0.9), Similar Object (distractor seen).
    """
    valid = np.isfinite(gt).all(axis=1)
    g = gt[valid]
    w0, h0 = g[0, 2], g[0, 3]
    scale = np.sqrt(g[:, 2] * g[:, 3] / (w0 * h0))
    aspect = (g[:, 2] / g[:, 3]) / (w0 / h0)
    centres = gt[:, :2] + gt[:, 2:] / 2.0
    both = valid[1:] & valid[:-1]
    steps = np.linalg.norm(np.diff(centres, axis=0), axis=1)[both]
    return {
        "Scale Variation": bool(((scale > SCALE_RATIO_LIMIT) | (scale < 1 / SCALE_RATIO_LIMIT)).any()),
        "Aspect Ratio Change": bool(((aspect > ASPECT_RATIO_LIMIT) | (aspect < 1 / ASPECT_RATIO_LIMIT)).any()),
        "Fast Motion": bool((steps > FAST_MOTION_PX).any()),
        "Full Occlusion": bool((occluded >= FULL_OCCLUSION_FRACTION).any()),
        "Partial Occlusion": bool(((occluded >= PARTIAL_OCCLUSION_FRACTION)
                                   & (occluded < FULL_OCCLUSION_FRACTION)).any()),
        "Out-of-View": bool((in_frame < OUT_OF_VIEW_IN_FRAME).any()),
        "Similar Object": bool(distractor_seen),
    }


def _check_options(seed: Any, max_frames: Any) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise DatasetError(f"synthetic dataset: option seed must be an integer >= 0, got {seed!r}")
    if max_frames is not None and (isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 1):
        raise DatasetError(f"synthetic dataset: option max_frames must be an integer >= 1, got {max_frames!r}")


def scenario_frames(scenario: Scenario, max_frames: Optional[int]) -> int:
    """Frames of the scenario's whole duration (``duration_s * camera.fps``), capped at ``max_frames``."""
    n = int(scenario.duration_s * scenario.camera.fps)
    return min(n, max_frames) if max_frames is not None else n


def _build(scenario: Scenario, seed: int, max_frames: Optional[int]) -> SyntheticSequence:
    seeded = dataclasses.replace(scenario, seed=seed)
    return SyntheticSequence(seeded, seed, scenario_frames(scenario, max_frames))


def _broken(name: str, message: str):
    def build():
        raise DatasetError(f"sequence {name}: {message}", name)
    return build


def _scenario_sources(root: Optional[Path]) -> list[tuple[str, str | Path]]:
    """``(fallback name, name or file)`` of the scenarios to render."""
    if root is None:
        return [(name, name) for name in builtin_scenarios()]
    if not root.is_dir():
        raise DatasetError(f"synthetic dataset: --root {root} is not a folder (give a folder of scenario .toml "
                           "files, or no --root for the built-in scenarios)")
    files = sorted(p for p in root.rglob("*.toml") if p.is_file())
    if not files:
        raise DatasetError(f"synthetic dataset: no scenario .toml files under {root}")
    return [(p.stem, p) for p in files]


def read_synthetic(root: Optional[Path], seed: int = 0, max_frames: Optional[int] = None) -> list[SequenceEntry]:
    """Entries for the built-in scenarios (``root`` None) or the ``*.toml`` scenarios under ``root``.

    A scenario file that does not load gives an entry whose ``build()`` raises :class:`DatasetError` naming the
    file and key (so ``--skip-bad`` can skip it); two scenarios with the same name are an error.
    """
    _check_options(seed, max_frames)
    entries: list[SequenceEntry] = []
    origin: dict[str, str] = {}
    for fallback, source in _scenario_sources(root):
        try:
            scenario = load_scenario(source)
        except ScenarioError as exc:
            entries.append(SequenceEntry(fallback, _broken(fallback, str(exc))))
            continue
        if scenario.name in origin:
            raise DatasetError(f"synthetic dataset: two scenarios are named {scenario.name!r} ({origin[scenario.name]} "
                               f"and {source}); sequence names must be unique")
        origin[scenario.name] = str(source)
        entries.append(SequenceEntry(scenario.name, partial(_build, scenario, seed, max_frames)))
    return entries

