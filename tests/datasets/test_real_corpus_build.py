"""tools/real_corpus/build.py: rebuilds the real corpus from git snapshots, checks counts, keeps splits apart.

The snapshots here are real git repositories made in a temporary folder (frames written with OpenCV, committed
with git), laid out as the session's fetch tool leaves them (``<mirrors>/<owner>+<name>/repo/.git``).
"""
from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from sim_replay.datasets import load_dataset

ROOT = Path(__file__).resolve().parents[2]
BUILD = ROOT / "tools" / "real_corpus" / "build.py"


def _load_build():
    spec = importlib.util.spec_from_file_location("real_corpus_build", BUILD)
    module = importlib.util.module_from_spec(spec)
    sys.modules["real_corpus_build"] = module
    spec.loader.exec_module(module)
    return module


build = _load_build()


def _git(cwd: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True,
                          env={"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
                               "GIT_COMMITTER_EMAIL": "t@t", "PATH": "/usr/bin:/bin"}).stdout


def _frame(i: int, salt: int = 0) -> np.ndarray:
    img = np.full((48, 64, 3), (40 + 7 * i + salt) % 255, np.uint8)
    cv2.rectangle(img, (10 + i, 12), (22 + i, 30), (255, 255, 255), -1)
    return img


def _snapshot(mirrors: Path, repository: str, files: dict[str, bytes]) -> str:
    """Commit ``files`` into ``<mirrors>/<owner>+<name>/repo`` (a clone with a work tree); return the commit."""
    repo = mirrors / repository.replace("/", "+") / "repo"
    repo.mkdir(parents=True)
    _git(repo, "init", "-q")
    for rel, data in files.items():
        (repo / rel).parent.mkdir(parents=True, exist_ok=True)
        (repo / rel).write_bytes(data)
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", "data")
    return _git(repo, "rev-parse", "HEAD").strip()


def _jpg(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


@pytest.fixture()
def mirrors(tmp_path: Path) -> dict[str, object]:
    m = tmp_path / "mirrors"
    # a UAV123-style folder holding frames 000005..000012 with a sub-sequence annotated on 000007..000011
    uav = {f"data_seq/group9/{k:06d}.jpg": _jpg(_frame(k)) for k in range(5, 13)}
    uav["anno/group9_2.txt"] = b"".join(b"%d,12,13,19\n" % (10 + k) for k in range(7, 12))
    # a TLP-style sequence (frame,x,y,w,h,lost) whose third frame is lost
    tlp = {f"TinyTLP/Run/img/{k:05d}.jpg": _jpg(_frame(k, 90)) for k in range(1, 5)}
    tlp["TinyTLP/Run/groundtruth_rect.txt"] = b"1,5,6,7,8,0\n2,5,6,7,8,0\n3,5,6,7,8,1\n4,6,6,7,8,0\n"
    # a VOT-style polygon sequence
    vot = {f"ball/imgs/{k:08d}.jpg": _jpg(_frame(k, 150)) for k in range(1, 4)}
    vot["ball/groundtruth.txt"] = b"".join(b"%d,20,%d,10,%d,10,%d,20\n" % (k, k + 9, k + 9, k) for k in range(1, 4))
    # a validation sequence in another repository, OTB layout
    val = {f"seq/Boat/img/{k:04d}.jpg": _jpg(_frame(k, 200)) for k in range(1, 7)}
    val["seq/Boat/groundtruth_rect.txt"] = b"".join(b"%d\t20\t8\t6\n" % (3 + k) for k in range(1, 7))
    # a DOTA-style image set: header lines, then oriented boxes
    dota = {"example/images/P1.png": cv2.imencode(".png", np.zeros((50, 100, 3), np.uint8))[1].tobytes(),
            "example/labelTxt/P1.txt": b"imagesource:GoogleEarth\ngsd:0.3\n10 10 30 10 30 20 10 20 ship 0\n"
                                       b"50 5 60 5 60 45 50 45 plane 1\n1 5 1 5 1 9 1 9 ship 2\n"}
    commits = {"a/uav": _snapshot(m, "a/uav", uav), "b/tlp": _snapshot(m, "b/tlp", tlp),
               "c/vot": _snapshot(m, "c/vot", vot), "d/val": _snapshot(m, "d/val", val),
               "e/dota": _snapshot(m, "e/dota", dota)}
    return {"dir": m, "commits": commits}


def _manifest(tmp_path: Path, commits: dict[str, str], *, uav_frames: int = 5, val_repo: str = "d/val",
              val_images: str = "seq/Boat/img", val_boxes: str = "seq/Boat/groundtruth_rect.txt",
              val_frames: int = 6) -> Path:
    text = f"""
[[source]]
id = "uav"
repository = "a/uav"
commit = "{commits['a/uav']}"
licence = "none"
data_terms = "test"
kind = "sequence"
split = "train"

[[source.sequence]]
name = "uav-group9_2"
dataset = "UAV123@10fps"
target = "person"
images = "data_seq/group9"
image_numbers = [7, 11]
boxes = "anno/group9_2.txt"
format = "xywh"
frames = {uav_frames}

[[source]]
id = "tlp"
repository = "b/tlp"
commit = "{commits['b/tlp']}"
licence = "none"
data_terms = "test"
kind = "sequence"
split = "train"

[[source.sequence]]
name = "tlp-Run"
dataset = "TinyTLP"
target = "person"
images = "TinyTLP/Run/img"
boxes = "TinyTLP/Run/groundtruth_rect.txt"
format = "tlp"
frames = 4

[[source]]
id = "vot"
repository = "c/vot"
commit = "{commits['c/vot']}"
licence = "MIT (code)"
data_terms = "test"
kind = "sequence"
split = "train"

[[source.sequence]]
name = "vot-ball"
dataset = "VOT2015"
target = "ball"
images = "ball/imgs"
boxes = "ball/groundtruth.txt"
format = "vot_polygon"
frames = 3

[[source]]
id = "dota"
repository = "e/dota"
commit = "{commits['e/dota']}"
licence = "none"
data_terms = "test"
kind = "images"
split = "train"

[[source.imageset]]
name = "dota-ex"
dataset = "DOTA"
target = "objects"
images = "example/images"
labels = "example/labelTxt"
format = "dota"
count = 1
boxes = 2

[[source]]
id = "val"
repository = "{val_repo}"
commit = "{commits[val_repo]}"
licence = "none"
data_terms = "test"
kind = "sequence"
split = "val"

[[source.sequence]]
name = "val-Boat"
dataset = "UAV123@10fps"
target = "boat"
images = "{val_images}"
boxes = "{val_boxes}"
format = "xywh"
frames = {val_frames}
"""
    path = tmp_path / "manifest.toml"
    path.write_text(text)
    return path


def test_builds_normalised_layout_readable_by_the_otb_reader(tmp_path, mirrors):
    out = tmp_path / "corpus"
    corpus = build.build(_manifest(tmp_path, mirrors["commits"]), mirrors["dir"], out, log=open("/dev/null", "w"))

    train = load_dataset("otb", out / "train")
    by_name = {s.name: s for s in train.sequences}
    assert sorted(by_name) == ["tlp-Run", "uav-group9_2", "vot-ball"]
    uav = by_name["uav-group9_2"]
    assert len(uav) == 5
    # the sub-sequence starts at file number 7: its first frame is that image, renumbered 000001.jpg
    first = cv2.imread(str(out / "train" / "uav-group9_2" / "img" / "000001.jpg"))
    assert np.abs(first.astype(int) - _frame(7).astype(int)).mean() < 3
    assert not (out / "train" / "uav-group9_2" / "img" / "000006.jpg").exists()
    np.testing.assert_allclose(uav.ground_truth[0], [17, 12, 13, 19])
    # TLP: the lost frame becomes an absent box, the others keep x,y,w,h
    tlp = (out / "train" / "tlp-Run" / "groundtruth_rect.txt").read_text().splitlines()
    assert tlp == ["5,6,7,8", "5,6,7,8", "NaN,NaN,NaN,NaN", "6,6,7,8"]
    assert list(by_name["tlp-Run"].valid) == [True, True, False, True]
    # VOT polygon (0-based corners) -> enclosing 1-based box
    vot = (out / "train" / "vot-ball" / "groundtruth_rect.txt").read_text().splitlines()
    assert vot[0] == "2,11,9,10"

    val = load_dataset("otb", out / "val")
    assert [s.name for s in val.sequences] == ["val-Boat"]
    np.testing.assert_allclose(val.sequences[0].ground_truth[0], [4, 20, 8, 6])

    labels = (out / "images" / "train" / "dota-ex" / "labels" / "P1.txt").read_text().splitlines()
    classes = (out / "images" / "train" / "dota-ex" / "classes.txt").read_text().splitlines()
    assert classes == ["plane", "ship"]
    cls, cx, cy, w, h = labels[0].split()
    assert cls == "1" and float(cx) == pytest.approx(0.2) and float(cy) == pytest.approx(0.3)
    assert float(w) == pytest.approx(0.2) and float(h) == pytest.approx(0.2)

    t = corpus["totals"]
    assert t["train"]["sequences"] == 3 and t["train"]["frames"] == 12 and t["train"]["boxes"] == 11
    assert t["train"]["images"] == 1 and t["train"]["image_boxes"] == 2
    dota = json.loads((out / "images" / "train" / "dota-ex" / "source.json").read_text())
    assert dota["boxes"] == 2 and dota["dropped_boxes"] == 1  # the zero-width box is left out
    assert t["val"]["sequences"] == 1 and t["val"]["repositories"] == ["d/val"]
    on_disk = json.loads((out / "corpus.json").read_text())
    assert on_disk["totals"] == t
    src = json.loads((out / "train" / "uav-group9_2" / "source.json").read_text())
    assert src["repository"] == "a/uav" and src["commit"] == mirrors["commits"]["a/uav"]


def _run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BUILD), *args], capture_output=True, text=True)


def test_frame_count_mismatch_names_source_and_path_and_keeps_the_old_corpus(tmp_path, mirrors):
    out = tmp_path / "corpus"
    good = _manifest(tmp_path, mirrors["commits"])
    assert _run_cli("--manifest", str(good), "--mirrors", str(mirrors["dir"]), "--out", str(out)).returncode == 0
    bad = _manifest(tmp_path, mirrors["commits"], uav_frames=6)
    r = _run_cli("--manifest", str(bad), "--mirrors", str(mirrors["dir"]), "--out", str(out))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "source uav (a/uav@" in r.stderr and "data_seq/group9" in r.stderr and "manifest says 6" in r.stderr
    assert (out / "train" / "uav-group9_2" / "groundtruth_rect.txt").is_file()  # the previous build survives
    assert not (tmp_path / "corpus.partial").exists()


def test_list_names_every_repository_and_what_is_not_fetched(tmp_path, mirrors):
    m = _manifest(tmp_path, mirrors["commits"])
    r = _run_cli("--manifest", str(m), "--mirrors", str(mirrors["dir"]), "--list")
    assert r.returncode == 0
    lines = r.stdout.splitlines()
    assert f"a/uav {mirrors['commits']['a/uav']} train" in lines and len(lines) == 5
    r = _run_cli("--manifest", str(m), "--mirrors", str(tmp_path / "empty"), "--list")
    assert all(line.endswith("(not fetched)") for line in r.stdout.splitlines())


def test_box_count_mismatch_names_the_annotation_file(tmp_path, mirrors):
    m = _manifest(tmp_path, mirrors["commits"], val_frames=5, val_images="seq/Boat/img")
    with pytest.raises(build.CorpusError, match=r"source val .*seq/Boat/img holds 6 frames"):
        build.build(m, mirrors["dir"], tmp_path / "o", log=open("/dev/null", "w"))
    # frames right but the annotation file is another sequence's (5 lines for 6 frames)
    m = _manifest(tmp_path, mirrors["commits"], val_repo="a/uav", val_images="data_seq/group9",
                  val_boxes="anno/group9_2.txt", val_frames=8)
    with pytest.raises(build.CorpusError, match=r"annotation file anno/group9_2.txt has 5 boxes"):
        build.build(m, mirrors["dir"], tmp_path / "o", log=open("/dev/null", "w"))


def test_frames_shared_by_train_and_val_are_refused(tmp_path, mirrors):
    # the val entry points at the train repository's frames 7..11 again (same blobs)
    m = _manifest(tmp_path, mirrors["commits"], val_repo="a/uav", val_images="data_seq/group9",
                  val_boxes="anno/group9_2.txt", val_frames=8)
    text = m.read_text().replace('name = "val-Boat"\n', 'name = "val-Boat"\nimage_numbers = [7, 11]\n')
    m.write_text(text.replace("frames = 8", "frames = 5"))
    with pytest.raises(build.CorpusError, match=r"also in train sequence uav-group9_2"):
        build.build(m, mirrors["dir"], tmp_path / "o", log=open("/dev/null", "w"))


def test_missing_snapshot_and_commit_are_named(tmp_path, mirrors):
    m = _manifest(tmp_path, mirrors["commits"])
    with pytest.raises(build.CorpusError, match=r"source uav \(a/uav@.*no snapshot at .*a\+uav/repo"):
        build.build(m, tmp_path / "elsewhere", tmp_path / "o", log=open("/dev/null", "w"))
    m.write_text(m.read_text().replace(mirrors["commits"]["b/tlp"], "0" * 40))
    with pytest.raises(build.CorpusError, match=r"source tlp .*commit 0{40} is not in the snapshot"):
        build.build(m, mirrors["dir"], tmp_path / "o", log=open("/dev/null", "w"))


def test_malformed_box_line_is_named():
    with pytest.raises(build.CorpusError, match=r"gt.txt line 2: expected 4 values, got 3"):
        build.parse_boxes("1,2,3,4\n1,2,3\n", "xywh", "source s", "gt.txt")
    with pytest.raises(build.CorpusError, match=r"gt.txt line 1: box .* positive size"):
        build.parse_boxes("1,2,0,4\n", "xywh", "source s", "gt.txt")
    with pytest.raises(build.CorpusError, match=r"gt.txt line 2: frame number 3, expected 2"):
        build.parse_boxes("1,1,1,1,1,0\n3,1,1,1,1,0\n", "tlp", "source s", "gt.txt")


def test_shipped_manifest_is_consistent():
    """The project's manifest parses, names each sequence once, and keeps train and val repositories apart."""
    sources = build.load_manifest(build.DEFAULT_MANIFEST)
    repos = {split: {s.repository for s in sources if s.split == split} for split in ("train", "val")}
    assert repos["train"] and repos["val"] and not repos["train"] & repos["val"]
    seqs = {split: {q.name for s in sources if s.split == split for q in s.sequences} for split in ("train", "val")}
    assert len(seqs["val"]) >= 8
    # a video cut into sub-sequences (truck4_1 / truck4_2) must not straddle the splits
    stem = lambda n: n.rsplit("_", 1)[0] if n.rsplit("_", 1)[-1].isdigit() else n  # noqa: E731
    assert not {stem(n) for n in seqs["train"]} & {stem(n) for n in seqs["val"]}
