"""The verdict at the top of the report: a good flight passes every goal, a bad one fails them, a metric the
flight did not measure is "not measured" (never a pass); the goals are the documented ones; the page is
well-formed HTML (html.parser), self-contained (no script, no external URL) and in the documented order."""
from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urlparse

import cv2
import numpy as np
import pytest

from report_records import make_frame, make_truth
from sim_replay.report import FLIGHT_GOALS, Mark, write_report

FAST = {"capture_to_tracker": 0.5, "tracker": 5.0, "filter_controller": 0.3, "send": 0.2, "total": 6.0}
SLOW = {"capture_to_tracker": 1.0, "tracker": 28.0, "filter_controller": 0.5, "send": 0.5, "total": 30.0}
CENTRED = (310.0, 230.0, 20.0, 20.0)   # centre (320, 240) = the centre of the 640 x 480 image
OFF_CENTRE = (350.0, 230.0, 20.0, 20.0)  # 40 px right: 5 % of the 800 px diagonal
DOC = Path(__file__).resolve().parents[2] / "docs" / "report.md"


def _good_flight() -> list[dict]:
    """Centred, at the follow distance, fast; one occlusion under which the target is lost and re-acquired."""
    frames = []
    for i in range(100):
        state = "coasting" if 40 <= i < 45 else "lost" if 45 <= i < 50 else "acquiring" if 50 <= i < 53 \
            else "following"
        occluded = 40 <= i < 50
        frames.append(make_frame(i, 0.1 * i, state=state, box=None if occluded else CENTRED, latency=FAST,
                                 truth=make_truth(CENTRED, visible=0.0 if occluded else 1.0, distance_m=10.0)))
    return frames


def _bad_flight() -> list[dict]:
    """Off centre, 1 m too far, slow, lost once with the target in plain view, out of view for the last second."""
    frames = []
    for i in range(100):
        state = "lost" if 60 <= i < 65 else "coasting" if i >= 90 else "following"
        gone = i >= 90
        frames.append(make_frame(i, 0.1 * i, state=state, box=None if state != "following" else OFF_CENTRE,
                                 latency=SLOW, truth=make_truth(None if gone else OFF_CENTRE,
                                                                visible=0.0 if gone else 1.0, distance_m=11.0)))
    return frames


def _marks(summary) -> dict[str, Mark]:
    return {check.goal.key: check.mark for check in summary.verdict}


def test_good_flight_passes_every_goal(record_path, tmp_path):
    summary = write_report(record_path(_good_flight()), tmp_path / "good")
    assert _marks(summary) == {g.key: Mark.PASS for g in FLIGHT_GOALS}
    values = {c.goal.key: c.measurement.value for c in summary.verdict}
    assert values["target_in_frame"] == pytest.approx(100.0)  # the 10 occluded frames are left out
    assert values["centring"] == pytest.approx(0.0) and values["distance"] == pytest.approx(0.0)
    assert values["lost_episodes"] == 0 and values["loop_latency"] == pytest.approx(6.0)
    lost = next(c for c in summary.verdict if c.goal.key == "lost_episodes")
    assert "1 lost episode, 1 after an occlusion" in lost.measurement.detail


def test_bad_flight_fails_every_goal(record_path, tmp_path):
    summary = write_report(record_path(_bad_flight()), tmp_path / "bad")
    assert _marks(summary) == {g.key: Mark.FAIL for g in FLIGHT_GOALS}
    values = {c.goal.key: c.measurement.value for c in summary.verdict}
    assert values["target_in_frame"] == pytest.approx(90.0)
    assert values["centring"] == pytest.approx(5.0)
    assert values["distance"] == pytest.approx(10.0)
    assert values["lost_episodes"] == 1
    assert values["loop_latency"] == pytest.approx(30.0)


def test_unmeasured_goals_are_not_measured_never_passed(record_path, tmp_path):
    frames = [make_frame(i, 0.1 * i, latency={}) for i in range(20)]  # a real flight: no truth, no latencies
    summary = write_report(record_path(frames, scenario=None), tmp_path / "real")
    marks = _marks(summary)
    for key in ("target_in_frame", "centring", "distance", "loop_latency"):
        assert marks[key] is Mark.NOT_MEASURED
    assert marks["lost_episodes"] is Mark.PASS  # no lost episode at all: none outside occlusions either
    details = {c.goal.key: c.measurement.detail for c in summary.verdict}
    assert "not a simulation" in details["centring"] and "latency_ms" in details["loop_latency"]
    page = summary.html_path.read_text(encoding="utf-8")
    assert page.count('class="mark not-measured"') == 4

    frames[5:8] = [make_frame(i, 0.1 * i, state="lost", box=None, latency={}) for i in range(5, 8)]
    lost = next(c for c in write_report(record_path(frames, scenario=None), tmp_path / "lost").verdict
                if c.goal.key == "lost_episodes")
    assert lost.mark is Mark.NOT_MEASURED and "1 lost episode;" in lost.measurement.detail


def test_value_at_the_goal_meets_it():
    by_key = {g.key: g for g in FLIGHT_GOALS}
    assert by_key["target_in_frame"].met_by(99.0) and not by_key["target_in_frame"].met_by(98.99)
    assert by_key["loop_latency"].met_by(10.0) and not by_key["loop_latency"].met_by(10.01)
    assert by_key["lost_episodes"].met_by(0) and not by_key["lost_episodes"].met_by(1)


def test_every_goal_is_documented_with_its_threshold_and_unit():
    doc = DOC.read_text(encoding="utf-8")
    for goal in FLIGHT_GOALS:
        assert f"| {goal.label} | {goal.shown} |" in doc, f"docs/report.md lacks the row of goal {goal.key}"


class _Page(HTMLParser):
    """Checks nesting (every element closed in order, void elements aside) and collects links and structure."""

    VOID = {"meta", "br", "img", "source", "hr", "input", "link", "wbr"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.links: list[str] = []
        self.tags: list[str] = []
        self.order: list[str] = []  # ids of the sections and the details element, in page order
        self.marks: list[str] = []
        self._in_mark = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append(tag)
        self.links += [v for k, v in attrs.items() if k in ("src", "href", "poster", "data", "action") and v]
        if tag in ("h2", "details") and attrs.get("id"):
            self.order.append(attrs["id"])
        self._in_mark = tag == "span" and "mark" in (attrs.get("class") or "")
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in self.VOID:
            self.stack.pop()

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
        else:
            self.stack.pop()

    def handle_data(self, data):
        if self._in_mark:
            self.marks.append(data)
            self._in_mark = False


def _parse(page: str) -> _Page:
    parser = _Page()
    parser.feed(page)
    parser.close()
    assert not parser.errors and not parser.stack, (parser.errors, parser.stack)
    return parser


def _real_video(path: Path) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (64, 48))
    assert writer.isOpened()
    for i in range(10):
        writer.write(np.full((48, 64, 3), 20 * i, np.uint8))
    writer.release()
    return path


@pytest.mark.parametrize("flight", ["good", "bad"])
def test_page_is_well_formed_self_contained_and_ordered(record_path, tmp_path, flight):
    frames = _good_flight() if flight == "good" else _bad_flight()
    video = _real_video(tmp_path / "annotated.mp4")
    summary = write_report(record_path(frames), tmp_path / "report", video_path=video)
    page = summary.html_path.read_text(encoding="utf-8")
    parsed = _parse(page)
    assert parsed.order == ["verdict", "video", "plots", "metrics"]
    assert parsed.tags[0] == "html" and "script" not in parsed.tags and "link" not in parsed.tags
    assert "iframe" not in parsed.tags and "object" not in parsed.tags
    assert parsed.marks == [c.mark.value for c in summary.verdict]
    for link in parsed.links:
        url = urlparse(link)
        assert not url.scheme and not url.netloc and not link.startswith("/"), f"not a relative link: {link}"
        assert (summary.out_dir / link).resolve().is_file(), f"link to a missing file: {link}"
    assert "url(" not in page and "@import" not in page and "http" not in page
    # the video is embedded with a link fallback and a poster still written beside the page
    assert summary.poster_path == summary.out_dir / "video_poster.jpg" and cv2.imread(str(summary.poster_path)) \
        is not None
    assert '<source src="../annotated.mp4" type="video/mp4">' in page and 'poster="video_poster.jpg"' in page
    assert page.count('href="../annotated.mp4"') == 2
    # the full table is folded, grouped by section, with units
    folded = page[page.index("<details"):page.index("</details>")]
    for heading in ("Overview", "Centring error", "Lost episodes outside occlusions", "Latency per stage"):
        assert f"<h3>{heading}" in folded
    assert "<td>mean_fraction_of_desired</td>" in folded and "fraction of follow distance" in folded
