"""Dataset readers on tiny generated datasets in each distributed layout (real JPEG files)."""
from __future__ import annotations

import numpy as np
import pytest

from dataset_layouts import moving_boxes, write_boxes, write_frames
from sim_replay.datasets import FORMATS, InMemorySequence, load_dataset
from sim_replay.datasets.annotations import read_box_file
from sim_replay.datasets.uav123_table import UAV123_10FPS_SEQUENCES, UAV123_ATTRIBUTES, UAV123_SEQUENCES


def _check_sequence(seq, n):
    assert seq.num_frames == n == len(seq.frame_paths) == len(seq)
    assert seq.ground_truth.shape == (n, 4) and seq.ground_truth.dtype == np.float64
    np.testing.assert_allclose(seq.ground_truth, moving_boxes(n))
    assert seq.valid.all()
    img = seq.frame(n - 1)
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    # marker block: BGR (k, 0, 255) on disk -> RGB (255, 0, k); JPEG is lossy, so approximately
    assert abs(int(img[3, 3, 0]) - 255) < 8 and abs(int(img[3, 3, 2]) - n) < 8


def test_every_issue_format_is_registered():
    assert set(FORMATS) == {"uav123", "uav123_10fps", "dtb70", "uavdt", "uavtrack112", "uavtrack112_l",
                            "visdrone", "got10k", "lasot", "otb", "synthetic"}


def test_otb_and_dtb70(layouts):
    root = layouts.otb_like("otb", {"Basket": 6, "Car": 5})
    ds = load_dataset("otb", root)
    assert [s.name for s in ds] == ["Basket", "Car"] and ds.format == "otb"
    _check_sequence(ds.get("Basket"), 6)
    root = layouts.otb_like("dtb70", {"Animal1": 4}, digits=5, sep="\t")
    _check_sequence(load_dataset("dtb70", root).get("Animal1"), 4)


def test_otb_two_target_sequences(layouts):
    root = layouts.otb_like("otb", {"Jogging": 4})
    (root / "Jogging" / "groundtruth_rect.txt").rename(root / "Jogging" / "groundtruth_rect.1.txt")
    write_boxes(root / "Jogging" / "groundtruth_rect.2.txt", moving_boxes(4))
    assert [s.name for s in load_dataset("otb", root)] == ["Jogging-1", "Jogging-2"]


@pytest.mark.parametrize("fmt,frames,anno,pattern,suffix", [
    ("uavtrack112", "data_seq", "anno", "%05d.jpg", ".txt"),
    ("uavtrack112_l", "data_seq", "anno", "%05d.jpg", ".txt"),
    ("visdrone", "sequences", "annotations", "img%07d.jpg", ".txt"),
    ("uavdt", "data_seq", "anno", "img%06d.jpg", "_gt.txt"),
])
def test_paired_folder_layouts(layouts, fmt, frames, anno, pattern, suffix):
    root = layouts.paired(fmt, frames, anno, {"S0101": 5, "S0202": 3}, pattern, suffix, sep=" ")
    ds = load_dataset(fmt, root)
    assert [s.name for s in ds] == ["S0101", "S0202"]
    _check_sequence(ds.get("S0101"), 5)
    assert ds.get("S0101").attributes is None and ds.attribute_names == []


def test_uavdt_attributes(layouts):
    root = layouts.paired("uavdt", "data_seq", "anno", {"M0101": 3}, "img%06d.jpg", "_gt.txt")
    (root / "anno" / "att").mkdir()
    (root / "anno" / "att" / "M0101_att.txt").write_text("1,0,0,1,0,0,0,1\n")
    seq = load_dataset("uavdt", root).get("M0101")
    assert seq.attributes["Background Clutter"] and seq.attributes["Small Object"]
    assert not seq.attributes["Camera Rotation"] and sum(seq.attributes.values()) == 3


def test_got10k_absence_and_cover_labels(layouts):
    root = layouts.got10k({"GOT-10k_Val_000001": 5})
    seq_dir = root / "val" / "GOT-10k_Val_000001"
    (seq_dir / "absence.label").write_text("0\n0\n1\n0\n0\n")
    (seq_dir / "cover.label").write_text("8\n8\n0\n8\n0\n")
    seq = load_dataset("got10k", root).get("GOT-10k_Val_000001")  # root holding val/
    assert seq.valid.tolist() == [True, True, False, True, False]
    assert np.isnan(seq.ground_truth[2]).all() and np.isnan(seq.ground_truth[4]).all()
    assert load_dataset("got10k", root / "val").sequences[0].name == "GOT-10k_Val_000001"  # the split folder


def test_lasot_occlusion_and_out_of_view(layouts):
    root = layouts.lasot({"airplane-1": 5, "bird-3": 4})
    d = root / "airplane" / "airplane-1"
    (d / "full_occlusion.txt").write_text("0,0,1,0,0\n")
    (d / "out_of_view.txt").write_text("0,0,0,0,1\n")
    ds = load_dataset("lasot", root)
    assert [s.name for s in ds] == ["airplane-1", "bird-3"]
    assert ds.get("airplane-1").valid.tolist() == [True, True, False, True, False]
    _check_sequence(ds.get("bird-3"), 4)


def test_official_uav123_tables():
    for table in (UAV123_SEQUENCES, UAV123_10FPS_SEQUENCES):
        assert len(table) == 123 and len({s.name for s in table}) == 123
    t30 = {s.name: s for s in UAV123_SEQUENCES}
    t10 = {s.name: s for s in UAV123_10FPS_SEQUENCES}
    assert (t30["bird1_2"].folder, t30["bird1_2"].start_frame, t30["bird1_2"].end_frame) == ("bird1", 775, 1477)
    assert (t30["car6_5"].start_frame, t30["car6_5"].end_frame) == (3925, 4861)
    assert (t10["uav1_3"].folder, t10["uav1_3"].start_frame, t10["uav1_3"].end_frame) == ("uav1", 825, 1157)
    assert t30["car1_s"].folder == "car1_s" and t30["person1_s"].num_frames == 1600
    # the 10 fps set is every third frame of the 30 fps one
    for name, s in t10.items():
        assert abs(s.end_frame - (t30[name].end_frame + 2) // 3) <= 2, name


def test_uav123_10fps_sub_sequence_frame_range(layouts):
    root = layouts.uav123("UAV123_10fps", {"bird1_2": ("bird1", 259, 493), "uav6": ("uav6", 1, 37)},
                          folder_frames={"bird1": 500, "uav6": 37})
    att = root / "anno" / "UAV123_10fps" / "att"
    att.mkdir()
    (att / "bird1_2.txt").write_text("1,0,0,0,1,0,0,0,0,0,1,0\n")
    ds = load_dataset("uav123_10fps", root, sequences=["bird1_2", "uav6"])
    seq = ds.get("bird1_2")
    assert seq.num_frames == 235 and seq.fps == 10.0
    assert seq.frame_paths[0].name == "000259.jpg" and seq.frame_paths[-1].name == "000493.jpg"
    assert abs(int(seq.frame(0)[3, 3, 2]) - 259 % 250) < 8  # frame 0 is image 259
    assert seq.attributes == {a: a in ("Scale Variation", "Full Occlusion", "Camera Motion")
                              for a in UAV123_ATTRIBUTES}
    assert ds.get("uav6").attributes is None
    assert ds.attribute_names == list(UAV123_ATTRIBUTES)
    # the archive folder one level above data_seq/ (Dataset_UAV123_10fps/UAV123_10fps/...) is accepted too
    archive = root.parent / "archive"
    archive.mkdir()
    root.rename(archive / "UAV123_10fps")
    assert load_dataset("uav123_10fps", archive, sequences=["uav6"]).sequences[0].num_frames == 37


def test_uav123_30fps_reads_its_own_folders(layouts):
    root = layouts.uav123("UAV123", {"uav6": ("uav6", 1, 109)})
    seq = load_dataset("uav123", root, sequences=["uav6"]).sequences[0]
    assert seq.num_frames == 109 and "UAV123" in seq.frame_paths[0].parts and seq.fps == 30.0


def test_annotation_separators_nan_and_zero_size(tmp_path):
    p = tmp_path / "gt.txt"
    p.write_text("1,2,3,4\n5\t6\t7\t8\n9 10 11 12\n1, 2,\t3 4\nNaN,NaN,NaN,NaN\n3,4,0,5\n\n\n")
    boxes = read_box_file(p, "s")
    assert boxes.shape == (6, 4) and boxes[3].tolist() == [1, 2, 3, 4]
    write_frames(tmp_path / "otb" / "S" / "img", range(1, 7), "%04d.jpg")
    (tmp_path / "otb" / "S" / "groundtruth_rect.txt").write_text(p.read_text())
    seq = load_dataset("otb", tmp_path / "otb").get("S")
    assert seq.valid.tolist() == [True, True, True, True, False, False]
    assert np.isnan(seq.ground_truth[4:]).all()


def test_in_memory_sequence_interface():
    frames = np.zeros((3, 10, 12, 3), np.uint8)
    seq = InMemorySequence("mem", frames, np.array([[1, 1, 4, 4], [2, 2, 4, 4], [0, 0, 0, 0]], float))
    assert seq.frame_paths is None and seq.valid.tolist() == [True, True, False]
    assert seq.frame(1).shape == (10, 12, 3)
    with pytest.raises(IndexError):
        seq.frame(3)
