"""Malformed datasets: errors name the sequence and the file; ``skip_bad`` reports and skips."""
from __future__ import annotations

import pytest

from app.cli import main
from dataset_layouts import moving_boxes, write_boxes
from sim_replay.datasets import DatasetError, load_dataset


def test_missing_frame_names_sequence_and_file(layouts):
    root = layouts.otb_like("otb", {"Basket": 6, "Car": 5})
    (root / "Car" / "img" / "0003.jpg").unlink()
    with pytest.raises(DatasetError) as e:
        load_dataset("otb", root)
    assert "sequence Car: frame image" in str(e.value) and "Car/img/0003.jpg not found" in str(e.value)
    assert e.value.sequence == "Car"


def test_missing_frame_in_uav123_range(layouts):
    root = layouts.uav123("UAV123_10fps", {"uav6": ("uav6", 1, 37)})
    (root / "data_seq" / "UAV123_10fps" / "uav6" / "000020.jpg").unlink()
    with pytest.raises(DatasetError, match=r"uav6: frame 19 image .*000020\.jpg not found"):
        load_dataset("uav123_10fps", root, sequences=["uav6"])


def test_annotation_count_mismatch(layouts):
    root = layouts.paired("uavtrack112", "data_seq", "anno", {"bike1": 5}, "%05d.jpg")
    write_boxes(root / "anno" / "bike1.txt", moving_boxes(7))
    with pytest.raises(DatasetError, match=r"bike1: annotation file .*bike1\.txt has 7 entries but the sequence "
                                           r"has 5 frames"):
        load_dataset("uavtrack112", root)


def test_bad_annotation_line_and_missing_annotation(layouts):
    root = layouts.otb_like("otb", {"Basket": 3})
    (root / "Basket" / "groundtruth_rect.txt").write_text("1,2,3,4\n1,2,x,4\n1,2,3,4\n")
    with pytest.raises(DatasetError, match=r"Basket: .*groundtruth_rect\.txt line 2: not a number"):
        load_dataset("otb", root)
    (root / "Basket" / "groundtruth_rect.txt").write_text("1,2,3,4\n1,2,3\n1,2,3,4\n")
    with pytest.raises(DatasetError, match="line 2: expected 4 values"):
        load_dataset("otb", root)
    (root / "Basket" / "groundtruth_rect.txt").unlink()
    with pytest.raises(DatasetError, match=r"Basket: annotation file .*groundtruth_rect\.txt not found"):
        load_dataset("otb", root)


def test_invalid_first_frame_box(layouts):
    root = layouts.otb_like("otb", {"Basket": 3})
    (root / "Basket" / "groundtruth_rect.txt").write_text("NaN,NaN,NaN,NaN\n1,2,3,4\n1,2,3,4\n")
    with pytest.raises(DatasetError, match="Basket: the first frame has no valid ground-truth box"):
        load_dataset("otb", root)


def test_unreadable_image_is_reported_when_read(layouts):
    root = layouts.otb_like("otb", {"Basket": 3})
    (root / "Basket" / "img" / "0002.jpg").write_bytes(b"this is not a jpeg")
    seq = load_dataset("otb", root).get("Basket")
    seq.frame(0)
    with pytest.raises(DatasetError, match=r"Basket: cannot read image .*0002\.jpg \(frame 1"):
        seq.frame(1)


def test_skip_bad_reports_and_skips(layouts):
    root = layouts.otb_like("otb", {"Basket": 4, "Car": 4, "Dog": 3})
    (root / "Car" / "img" / "0002.jpg").unlink()
    (root / "Dog" / "img" / "0003.jpg").unlink()  # the last frame: a count mismatch naming the frame folder
    seen = []
    ds = load_dataset("otb", root, skip_bad=True, on_skip=lambda n, r: seen.append((n, r)))
    assert [s.name for s in ds] == ["Basket"]
    assert [n for n, _ in ds.skipped] == ["Car", "Dog"] and seen == ds.skipped
    assert "frame image" in seen[0][1] and "0002.jpg not found" in seen[0][1]
    assert "has 3 entries but the sequence has 2 frames" in seen[1][1] and "Dog/img/0001.jpg" in seen[1][1]


def test_whole_dataset_problems(tmp_path, layouts):
    with pytest.raises(DatasetError, match="not found"):
        load_dataset("dtb70", tmp_path / "nowhere")
    with pytest.raises(DatasetError, match="no dataset folder given"):
        load_dataset("visdrone", None)
    with pytest.raises(DatasetError, match=r"UAV123_10fps .* not found"):
        load_dataset("uav123_10fps", tmp_path)
    with pytest.raises(DatasetError, match="unknown dataset format 'vot'"):
        load_dataset("vot", tmp_path)
    root = layouts.otb_like("otb", {"Basket": 3})
    with pytest.raises(DatasetError, match="unknown sequence.*Nope"):
        load_dataset("otb", root, sequences=["Nope"])


def test_cli_reports_dataset_errors_without_traceback(layouts, tmp_path, capsys):
    root = layouts.otb_like("otb", {"Basket": 3})
    (root / "Basket" / "img" / "0002.jpg").unlink()
    assert main(["evaluate", "--dataset", "otb", "--root", str(root), "--results", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "sglafollow: error: sequence Basket" in err and "0002.jpg" in err and "Traceback" not in err
    assert main(["evaluate", "--dataset", "vot", "--root", str(root), "--results", str(tmp_path)]) == 2
    assert "not a known format" in capsys.readouterr().err
