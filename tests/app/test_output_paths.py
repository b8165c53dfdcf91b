"""The up-front output checks create nothing, accept what can be written and name what cannot."""
from __future__ import annotations

import pytest

from common.errors import UserError
from app.output_paths import check_output_dir, check_output_file, check_video_file


def test_writable_paths_pass_and_nothing_is_created_or_truncated(tmp_path):
    existing = tmp_path / "r.txt"
    existing.write_text("keep me\n")
    assert check_output_file(existing, "--output") == existing
    assert existing.read_text() == "keep me\n"
    assert check_output_file(tmp_path / "new" / "deeper" / "r.txt", "--output").name == "r.txt"
    assert check_output_dir(tmp_path / "new" / "folder", "--out").name == "folder"
    assert check_video_file(tmp_path / "v.avi", "--video").suffix == ".avi"
    assert check_output_file("/dev/null", "--output").name == "null"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.txt"]  # no folder, no probe file left behind


@pytest.mark.parametrize("make, check, message", [
    (lambda d: d, lambda p: check_output_file(p, "--output"), "is a folder"),
    (lambda d: d / "f.txt" / "x.txt", lambda p: check_output_file(p, "--output"), "is a file, not a folder"),
    (lambda d: d / "f.txt", lambda p: check_output_dir(p, "--out"), "exists and is not a folder"),
    (lambda d: d / "f.txt" / "sub", lambda p: check_output_dir(p, "--out"), "is a file, not a folder"),
    (lambda d: d / "clip.txt", lambda p: check_video_file(p, "--video"), "file name for the video"),
    (lambda d: "/proc/no-such-folder/v.mp4", lambda p: check_video_file(p, "--video"), "does not accept new files"),
])
def test_unwritable_paths_are_named(tmp_path, make, check, message):
    (tmp_path / "f.txt").write_text("a file\n")
    path = make(tmp_path)
    with pytest.raises(UserError, match=message) as err:
        check(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)
