"""Rebuild the real-data corpus from fetched repository snapshots, as `manifest.toml` lists it.

Each manifest source names a public repository and a commit. Its snapshot must already be on this machine as a
git directory under the mirrors folder (``<mirrors>/<owner>+<name>/repo/.git`` or ``<mirrors>/<owner>+<name>/repo``,
the layout the session's ``fetch`` tool leaves). Frames and boxes are read from that commit with git, checked
against the counts in the manifest, normalised, and written to one layout::

    <out>/<split>/<name>/img/000001.jpg ...        frames, renumbered from 1 (the original bytes)
    <out>/<split>/<name>/groundtruth_rect.txt      x,y,w,h per frame, 1-based pixels as OTB; NaN,NaN,NaN,NaN = absent
    <out>/<split>/<name>/source.json               repository, commit, original paths, dataset, target
    <out>/images/<split>/<name>/images/<file>       still images (original bytes)
    <out>/images/<split>/<name>/labels/<stem>.txt   YOLO boxes: class cx cy w h (normalised to the image size)
    <out>/images/<split>/<name>/classes.txt         class names, line i = class id i
    <out>/corpus.json                               totals per split and one record per sequence / image set

so ``sglafollow benchmark --dataset otb --root <out>/val`` reads the validation split. The new corpus is built
beside ``<out>`` and swapped in only when every source passed; a failure leaves an existing corpus untouched.

Any mismatch (a missing snapshot or commit, a missing or absent file, a frame or box count that differs from
the manifest, a malformed box line, a frame shared by the train and val splits) stops the build with one line
naming the source, the repository and the path, and exit status 2.

Usage: ``python tools/real_corpus/build.py [--mirrors DIR] [--out DIR] [--manifest FILE] [--list]``
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Optional

import cv2
import numpy as np

DEFAULT_MIRRORS = Path("/work/.mirror")
DEFAULT_OUT = Path("~/data/real_corpus")
DEFAULT_MANIFEST = Path(__file__).resolve().with_name("manifest.toml")

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
SPLITS = ("train", "val")
SEQUENCE_FORMATS = ("xywh", "tlp", "vot_polygon")
IMAGESET_FORMATS = ("dota",)
_NUMBER = re.compile(r"(\d+)")
_SEPARATORS = re.compile(r"[,\t ;]+")


class CorpusError(Exception):
    """A problem with the manifest, a snapshot or its data; the message names the source and the path."""


@dataclass(frozen=True)
class TreeEntry:
    """One file of a snapshot's commit: its path in the repository, its blob id, its size (None = absent here)."""

    path: str
    blob: str
    size: Optional[int]

    @property
    def name(self) -> str:
        return self.path.rsplit("/", 1)[-1]


@dataclass
class SequenceSpec:
    """A manifest sequence: frames in ``images`` (optionally only file numbers ``image_numbers``), boxes in ``boxes``."""

    name: str
    dataset: str
    target: str
    images: str
    boxes: str
    format: str
    frames: int
    image_numbers: Optional[tuple[int, int]] = None


@dataclass
class ImageSetSpec:
    """A manifest image set: still images in ``images`` with one label file each in ``labels``."""

    name: str
    dataset: str
    target: str
    images: str
    labels: str
    format: str
    count: int
    boxes: int


@dataclass
class SourceSpec:
    """A manifest source: one repository snapshot (repository + commit) and what it contributes."""

    id: str
    repository: str
    commit: str
    licence: str
    data_terms: str
    kind: str
    split: str
    sequences: list[SequenceSpec] = field(default_factory=list)
    imagesets: list[ImageSetSpec] = field(default_factory=list)

    @property
    def where(self) -> str:
        return f"source {self.id} ({self.repository}@{self.commit[:7]})"


# ------------------------------------------------------------------------------------------------ manifest

def _field(table: dict[str, Any], key: str, kind: type, where: str) -> Any:
    if key not in table:
        raise CorpusError(f"{where}: field '{key}' missing")
    value = table[key]
    if kind is int and isinstance(value, bool) or not isinstance(value, kind):
        raise CorpusError(f"{where}: field '{key}' must be {kind.__name__}, got {value!r}")
    return value


def load_manifest(path: Path) -> list[SourceSpec]:
    """Parse and check ``manifest.toml``; raise :class:`CorpusError` naming the entry and field at fault."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CorpusError(f"manifest {path} not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise CorpusError(f"manifest {path}: {exc}") from None
    sources: list[SourceSpec] = []
    ids: set[str] = set()
    names: set[str] = set()
    for i, raw in enumerate(data.get("source", [])):
        where = f"manifest {path} source #{i + 1}"
        src = SourceSpec(**{k: _field(raw, k, str, where) for k in
                            ("id", "repository", "commit", "licence", "data_terms", "kind", "split")})
        where = f"manifest {path} source {src.id}"
        if src.id in ids:
            raise CorpusError(f"{where}: id used twice")
        ids.add(src.id)
        if not re.fullmatch(r"[0-9a-f]{40}", src.commit):
            raise CorpusError(f"{where}: commit must be 40 hex digits, got {src.commit!r}")
        if src.split not in SPLITS:
            raise CorpusError(f"{where}: split must be one of {', '.join(SPLITS)}, got {src.split!r}")
        if src.kind == "sequence":
            for j, seq in enumerate(raw.get("sequence", [])):
                w = f"{where} sequence #{j + 1}"
                spec = SequenceSpec(**{k: _field(seq, k, str, w) for k in
                                       ("name", "dataset", "target", "images", "boxes", "format")},
                                    frames=_field(seq, "frames", int, w))
                if "image_numbers" in seq:
                    rng = seq["image_numbers"]
                    if (not isinstance(rng, list) or len(rng) != 2 or not all(isinstance(v, int) for v in rng)
                            or rng[0] > rng[1]):
                        raise CorpusError(f"{w}: image_numbers must be [first, last], got {rng!r}")
                    spec.image_numbers = (rng[0], rng[1])
                if spec.format not in SEQUENCE_FORMATS:
                    raise CorpusError(f"{w}: format must be one of {', '.join(SEQUENCE_FORMATS)}, "
                                      f"got {spec.format!r}")
                src.sequences.append(spec)
        elif src.kind == "images":
            for j, st in enumerate(raw.get("imageset", [])):
                w = f"{where} imageset #{j + 1}"
                spec = ImageSetSpec(**{k: _field(st, k, str, w) for k in
                                       ("name", "dataset", "target", "images", "labels", "format")},
                                    count=_field(st, "count", int, w), boxes=_field(st, "boxes", int, w))
                if spec.format not in IMAGESET_FORMATS:
                    raise CorpusError(f"{w}: format must be one of {', '.join(IMAGESET_FORMATS)}, "
                                      f"got {spec.format!r}")
                src.imagesets.append(spec)
        else:
            raise CorpusError(f"{where}: kind must be 'sequence' or 'images', got {src.kind!r}")
        entries = src.sequences or src.imagesets
        if not entries:
            raise CorpusError(f"{where}: lists no {'sequence' if src.kind == 'sequence' else 'imageset'}")
        for e in entries:
            if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", e.name):
                raise CorpusError(f"{where}: name {e.name!r} is not a plain folder name")
            if e.name in names:
                raise CorpusError(f"{where}: name {e.name} is used twice in the manifest")
            names.add(e.name)
        sources.append(src)
    if not sources:
        raise CorpusError(f"manifest {path} lists no [[source]]")
    return sources


# ------------------------------------------------------------------------------------------------ snapshots

class Snapshot:
    """Read access to one commit of a fetched repository snapshot (a bare git directory)."""

    def __init__(self, mirrors: Path, src: SourceSpec) -> None:
        self.src = src
        base = mirrors / src.repository.replace("/", "+") / "repo"
        candidates = [base / ".git", base]
        self.git_dir = next((c for c in candidates if (c / "HEAD").is_file() and (c / "objects").is_dir()), None)
        if self.git_dir is None:
            raise CorpusError(f"{src.where}: no snapshot at {base} (fetch {src.repository} into {mirrors} first)")
        if self._git("cat-file", "-t", src.commit, check=False).strip() != "commit":
            raise CorpusError(f"{src.where}: commit {src.commit} is not in the snapshot {self.git_dir}")

    def _git(self, *args: str, check: bool = True) -> str:
        proc = subprocess.run(["git", f"--git-dir={self.git_dir}", *args], capture_output=True, text=True)
        if check and proc.returncode != 0:
            raise CorpusError(f"{self.src.where}: git {' '.join(args)} failed: {proc.stderr.strip()}")
        return proc.stdout

    def listdir(self, folder: str) -> list[TreeEntry]:
        """Files directly in ``folder`` at the source's commit; a missing folder is an error naming it."""
        out = self._git("ls-tree", "-l", "-z", self.src.commit, "--", folder.rstrip("/") + "/")
        entries = []
        for rec in out.split("\0"):
            if not rec:
                continue
            meta, path = rec.split("\t", 1)
            _mode, kind, blob, size = meta.split()
            if kind == "blob":
                entries.append(TreeEntry(path, blob, int(size) if size.isdigit() else None))
        if not entries:
            raise CorpusError(f"{self.src.where}: folder {folder} not found or empty at that commit")
        return entries

    def file(self, path: str) -> TreeEntry:
        """The entry of file ``path``; an error naming it when it is missing or its content is absent."""
        out = self._git("ls-tree", "-l", self.src.commit, "--", path)
        if not out.strip():
            raise CorpusError(f"{self.src.where}: file {path} not found at that commit")
        meta, _ = out.rstrip("\n").split("\t", 1)
        _mode, _kind, blob, size = meta.split()
        entry = TreeEntry(path, blob, int(size) if size.isdigit() else None)
        if entry.size is None:
            raise CorpusError(f"{self.src.where}: file {path} is absent from the snapshot (too large or LFS)")
        return entry

    def text(self, path: str) -> str:
        """The decoded text of file ``path`` (UTF-8, BOM tolerated)."""
        entry = self.file(path)
        data = b"".join(self.read([entry]))
        try:
            return data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise CorpusError(f"{self.src.where}: file {path} is not UTF-8 text: {exc}") from None

    def read(self, entries: list[TreeEntry]) -> Iterator[bytes]:
        """The contents of ``entries`` in order, through one ``git cat-file --batch`` process."""
        proc = subprocess.Popen(["git", f"--git-dir={self.git_dir}", "cat-file", "--batch"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        assert proc.stdin is not None and proc.stdout is not None
        try:
            for e in entries:
                proc.stdin.write(e.blob.encode() + b"\n")
                proc.stdin.flush()
                header = proc.stdout.readline().decode().split()
                if len(header) != 3:
                    raise CorpusError(f"{self.src.where}: file {e.path} is absent from the snapshot")
                size = int(header[2])
                data = proc.stdout.read(size)
                proc.stdout.read(1)
                yield data
        finally:
            proc.stdin.close()
            proc.wait()


# ------------------------------------------------------------------------------------------------ boxes

def _rows(text: str, where: str, path: str, width: int) -> list[list[float]]:
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    rows = []
    for n, line in enumerate(lines, start=1):
        parts = [p for p in _SEPARATORS.split(line.strip()) if p]
        if len(parts) != width:
            raise CorpusError(f"{where}: {path} line {n}: expected {width} values, got {len(parts)} "
                              f"({line.strip()[:60]!r})")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise CorpusError(f"{where}: {path} line {n}: not a number in {line.strip()[:60]!r}") from None
    return rows


def parse_boxes(text: str, fmt: str, where: str, path: str) -> np.ndarray:
    """(N, 4) x,y,w,h boxes (1-based pixels, NaN row = target absent) from an annotation file of format ``fmt``.

    ``xywh``: four values per line as OTB / UAV123 / DTB70 / UAVDT give them (kept as they are).
    ``tlp``: ``frame,x,y,w,h,lost`` (TLP); frame numbers must count 1, 2, ...; ``lost`` = 1 becomes a NaN row.
    ``vot_polygon``: ``x1,y1,..,x4,y4`` (VOT, 0-based corners); the enclosing box, shifted by +1 to 1-based.
    """
    if fmt == "xywh":
        boxes = np.array(_rows(text, where, path, 4), dtype=np.float64).reshape(-1, 4)
    elif fmt == "tlp":
        rows = np.array(_rows(text, where, path, 6), dtype=np.float64).reshape(-1, 6)
        expected = np.arange(1, len(rows) + 1)
        bad = np.nonzero(rows[:, 0] != expected)[0]
        if len(bad):
            raise CorpusError(f"{where}: {path} line {bad[0] + 1}: frame number {rows[bad[0], 0]:g}, "
                              f"expected {bad[0] + 1}")
        boxes = rows[:, 1:5].copy()
        boxes[rows[:, 5] != 0] = np.nan
    elif fmt == "vot_polygon":
        rows = np.array(_rows(text, where, path, 8), dtype=np.float64).reshape(-1, 8)
        xs, ys = rows[:, 0::2], rows[:, 1::2]
        x0, y0 = xs.min(axis=1), ys.min(axis=1)
        boxes = np.stack([x0 + 1.0, y0 + 1.0, xs.max(axis=1) - x0, ys.max(axis=1) - y0], axis=1)
    else:
        raise CorpusError(f"{where}: unknown box format {fmt!r}")
    finite = np.isfinite(boxes).all(axis=1)
    absent = np.isnan(boxes).all(axis=1)
    bad = np.nonzero(~(finite | absent) | (finite & ((boxes[:, 2] <= 0) | (boxes[:, 3] <= 0))))[0]
    if len(bad):
        raise CorpusError(f"{where}: {path} line {bad[0] + 1}: box {boxes[bad[0]].tolist()} is neither a box with "
                          "positive size nor all NaN")
    return boxes


def format_box(box: np.ndarray) -> str:
    """One ``groundtruth_rect.txt`` line: ``x,y,w,h`` (shortest exact form) or ``NaN,NaN,NaN,NaN``."""
    if not np.isfinite(box).all():
        return "NaN,NaN,NaN,NaN"
    return ",".join(f"{v:.10g}" for v in box)


def parse_dota(text: str, where: str, path: str) -> list[tuple[str, float, float, float, float]]:
    """DOTA label lines (``x1 y1 .. x4 y4 class difficult``) as ``(class, x0, y0, x1, y1)`` axis-aligned boxes in
    0-based pixel coordinates; ``imagesource:`` / ``gsd:`` header lines are skipped."""
    boxes = []
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or ":" in line:
            continue
        parts = line.split()
        if len(parts) not in (9, 10):
            raise CorpusError(f"{where}: {path} line {n}: expected 8 coordinates, a class and a difficulty flag, "
                              f"got {line[:60]!r}")
        try:
            pts = [float(v) for v in parts[:8]]
        except ValueError:
            raise CorpusError(f"{where}: {path} line {n}: not a number in {line[:60]!r}") from None
        xs, ys = pts[0::2], pts[1::2]
        boxes.append((parts[8], min(xs), min(ys), max(xs), max(ys)))
    return boxes


# ------------------------------------------------------------------------------------------------ builders

def _number(entry: TreeEntry) -> Optional[int]:
    digits = _NUMBER.findall(entry.name.rsplit(".", 1)[0])
    return int(digits[-1]) if digits else None


def _natural(entry: TreeEntry) -> list[object]:
    return [int(t) if t.isdigit() else t for t in _NUMBER.split(entry.name)]


def _write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)


@dataclass
class Built:
    """What one sequence or image set contributed: counts, and the frame blob ids (for the split-overlap check)."""

    record: dict[str, Any]
    blobs: set[str]


def build_sequence(snap: Snapshot, src: SourceSpec, spec: SequenceSpec, out: Path) -> Built:
    """Write ``<out>/<split>/<name>/`` for one manifest sequence after checking its counts."""
    where = f"{src.where} sequence {spec.name}"
    frames = sorted((e for e in snap.listdir(spec.images) if e.name.lower().endswith(IMAGE_SUFFIXES)), key=_natural)
    if spec.image_numbers is not None:
        lo, hi = spec.image_numbers
        frames = [e for e in frames if (k := _number(e)) is not None and lo <= k <= hi]
    if len(frames) != spec.frames:
        rng = f" numbered {spec.image_numbers[0]}..{spec.image_numbers[1]}" if spec.image_numbers else ""
        raise CorpusError(f"{where}: folder {spec.images} holds {len(frames)} frames{rng}, the manifest says "
                          f"{spec.frames}")
    absent = [e.path for e in frames if e.size is None]
    if absent:
        raise CorpusError(f"{where}: frame {absent[0]} is absent from the snapshot ({len(absent)} absent)")
    boxes = parse_boxes(snap.text(spec.boxes), spec.format, where, spec.boxes)
    if len(boxes) != spec.frames:
        raise CorpusError(f"{where}: annotation file {spec.boxes} has {len(boxes)} boxes, the manifest says "
                          f"{spec.frames} frames")
    seq_dir = out / src.split / spec.name
    for i, data in enumerate(snap.read(frames), start=1):
        suffix = Path(frames[i - 1].name).suffix.lower()
        _write(seq_dir / "img" / f"{i:06d}{'.jpg' if suffix == '.jpeg' else suffix}", data)
    (seq_dir / "groundtruth_rect.txt").write_text("".join(format_box(b) + "\n" for b in boxes))
    valid = int(np.isfinite(boxes).all(axis=1).sum())
    record = {"name": spec.name, "split": src.split, "kind": "sequence", "dataset": spec.dataset,
              "target": spec.target, "source": src.id, "repository": src.repository, "commit": src.commit,
              "images": spec.images, "image_numbers": list(spec.image_numbers) if spec.image_numbers else None,
              "boxes_file": spec.boxes, "format": spec.format, "frames": len(frames), "boxes": valid,
              "licence": src.licence, "data_terms": src.data_terms}
    (seq_dir / "source.json").write_text(json.dumps(record, indent=2) + "\n")
    return Built(record, {e.blob for e in frames})


def build_imageset(snap: Snapshot, src: SourceSpec, spec: ImageSetSpec, out: Path) -> Built:
    """Write ``<out>/images/<split>/<name>/`` (images, YOLO labels, classes.txt) after checking its counts.

    Images whose content is absent from the snapshot (4 MiB or more) or that have no label file are left out;
    ``count`` in the manifest is the number kept. Boxes are clipped to the image; those left with zero width or
    height (DOTA crops cut objects at their border) are dropped; ``boxes`` in the manifest is the number kept."""
    where = f"{src.where} imageset {spec.name}"
    labels = {e.name.rsplit(".", 1)[0]: e for e in snap.listdir(spec.labels) if e.name.endswith(".txt")}
    images = sorted((e for e in snap.listdir(spec.images) if e.name.lower().endswith(IMAGE_SUFFIXES)
                     and e.size is not None and e.name.rsplit(".", 1)[0] in labels), key=_natural)
    if len(images) != spec.count:
        raise CorpusError(f"{where}: folder {spec.images} holds {len(images)} present images with a label file in "
                          f"{spec.labels}, the manifest says {spec.count}")
    parsed = {e.name: parse_dota(snap.text(labels[e.name.rsplit('.', 1)[0]].path), where,
                                 labels[e.name.rsplit('.', 1)[0]].path) for e in images}
    classes = sorted({b[0] for boxes in parsed.values() for b in boxes})
    set_dir = out / "images" / src.split / spec.name
    kept = dropped = 0
    for entry, data in zip(images, snap.read(images)):
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise CorpusError(f"{where}: image {entry.path} cannot be decoded")
        h, w = img.shape[:2]
        _write(set_dir / "images" / entry.name, data)
        lines = []
        for cls, x0, y0, x1, y1 in parsed[entry.name]:
            x0, y0, x1, y1 = max(x0, 0.0), max(y0, 0.0), min(x1, w - 1.0), min(y1, h - 1.0)
            if x1 <= x0 or y1 <= y0:  # zero width or height (DOTA crops cut objects at the border) or outside
                dropped += 1
                continue
            kept += 1
            lines.append(f"{classes.index(cls)} {(x0 + x1) / 2 / w:.6f} {(y0 + y1) / 2 / h:.6f} "
                         f"{(x1 - x0) / w:.6f} {(y1 - y0) / h:.6f}\n")
        _write(set_dir / "labels" / (entry.name.rsplit(".", 1)[0] + ".txt"), "".join(lines).encode())
    if kept != spec.boxes:
        raise CorpusError(f"{where}: label files in {spec.labels} hold {kept} usable boxes ({dropped} of zero size "
                          f"left out), the manifest says {spec.boxes}")
    (set_dir / "classes.txt").write_text("".join(c + "\n" for c in classes))
    record = {"name": spec.name, "split": src.split, "kind": "images", "dataset": spec.dataset,
              "target": spec.target, "source": src.id, "repository": src.repository, "commit": src.commit,
              "images_dir": spec.images, "labels_dir": spec.labels, "format": spec.format, "images": len(images),
              "boxes": kept, "dropped_boxes": dropped, "classes": classes, "licence": src.licence,
              "data_terms": src.data_terms}
    (set_dir / "source.json").write_text(json.dumps(record, indent=2) + "\n")
    return Built(record, {e.blob for e in images})


def _totals(records: list[dict[str, Any]]) -> dict[str, Any]:
    totals: dict[str, Any] = {}
    for split in SPLITS:
        seqs = [r for r in records if r["split"] == split and r["kind"] == "sequence"]
        sets = [r for r in records if r["split"] == split and r["kind"] == "images"]
        totals[split] = {"sequences": len(seqs), "frames": sum(r["frames"] for r in seqs),
                         "boxes": sum(r["boxes"] for r in seqs), "image_sets": len(sets),
                         "images": sum(r["images"] for r in sets), "image_boxes": sum(r["boxes"] for r in sets),
                         "repositories": sorted({r["repository"] for r in seqs + sets})}
    return totals


def build(manifest: Path, mirrors: Path, out: Path, log: Any = sys.stdout) -> dict[str, Any]:
    """Build the whole corpus into ``out`` (replacing it only on success); return the ``corpus.json`` content."""
    sources = load_manifest(manifest)
    out = out.expanduser()
    staging = out.with_name(out.name + ".partial")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    try:
        records: list[dict[str, Any]] = []
        owner: dict[str, dict[str, str]] = {s: {} for s in SPLITS}  # split -> blob -> sequence name
        for src in sources:
            snap = Snapshot(mirrors, src)
            for spec in src.sequences or src.imagesets:
                built = (build_sequence(snap, src, spec, staging) if isinstance(spec, SequenceSpec)
                         else build_imageset(snap, src, spec, staging))
                other = "val" if src.split == "train" else "train"
                shared = next((b for b in built.blobs if b in owner[other]), None)
                if shared is not None:
                    raise CorpusError(f"{src.where} {spec.name}: a frame (blob {shared[:12]}) is also in "
                                      f"{other} sequence {owner[other][shared]}; the splits must not share frames")
                owner[src.split].update({b: spec.name for b in built.blobs})
                records.append(built.record)
                r = built.record
                print(f"{src.split:5s} {spec.name:32s} {r.get('frames', r.get('images')):6d} "
                      f"{'frames' if r['kind'] == 'sequence' else 'images'} {r['boxes']:6d} boxes  "
                      f"{src.repository}", file=log)
        corpus = {"manifest": str(manifest), "totals": _totals(records), "entries": records}
        (staging / "corpus.json").write_text(json.dumps(corpus, indent=2) + "\n")
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    old = out.with_name(out.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if out.exists():
        out.rename(old)
    staging.rename(out)
    shutil.rmtree(old, ignore_errors=True)
    return corpus


def main(argv: Optional[list[str]] = None) -> int:
    """Command line: build the corpus; one error line and exit 2 on any problem."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mirrors", type=Path, default=DEFAULT_MIRRORS,
                        help=f"folder holding the fetched snapshots <owner>+<name>/repo (default {DEFAULT_MIRRORS})")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"corpus folder (default {DEFAULT_OUT})")
    parser.add_argument("--manifest", type=Path, default=DEFAULT_MANIFEST, help="manifest (default: beside this file)")
    parser.add_argument("--list", action="store_true",
                        help="print the repositories to fetch (owner/name, commit, split) and exit; also says which "
                             "are missing from --mirrors")
    args = parser.parse_args(argv)
    try:
        if args.list:
            for src in load_manifest(args.manifest):
                base = args.mirrors / src.repository.replace("/", "+") / "repo"
                state = "" if (base / "HEAD").is_file() or (base / ".git" / "HEAD").is_file() else "  (not fetched)"
                print(f"{src.repository} {src.commit} {src.split}{state}")
            return 0
        corpus = build(args.manifest, args.mirrors, args.out)
    except CorpusError as exc:
        print(f"build.py: error: {exc}", file=sys.stderr)
        return 2
    for split, t in corpus["totals"].items():
        print(f"{split}: {t['sequences']} sequences, {t['frames']} frames, {t['boxes']} boxes; "
              f"{t['image_sets']} image sets, {t['images']} images, {t['image_boxes']} boxes; "
              f"{len(t['repositories'])} repositories")
    print(f"corpus written to {args.out.expanduser()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
