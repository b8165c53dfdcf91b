"""The synthetic aerial camera: geometry of the ground truth, occlusion, scenarios as data."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim_replay.synthetic.camera import CameraPose, SyntheticCamera
from sim_replay.synthetic.open_loop import render_sequence
from sim_replay.synthetic.paths import PathMotion
from sim_replay.synthetic.scenario import ScenarioError, builtin_scenarios, load_scenario, scenario_from_dict

MINIMAL = {"name": "t", "targets": [{"waypoints": [[0, 0], [100, 0]], "speeds": [[0, 5.0]]}]}


def _looking_down_at(n: float, e: float, h: float = 30.0) -> CameraPose:
    return CameraPose(n, e, h, 0.0, -math.pi / 2)


def test_nadir_view_puts_the_target_at_the_image_centre_with_the_right_size():
    s = scenario_from_dict({**MINIMAL, "effects": {"noise_sigma": 0.0, "motion_blur": False, "lighting_amplitude": 0.0}})
    cam = SyntheticCamera(s)
    f = cam.render(0.0, _looking_down_at(0.0, 0.0, 30.0))
    box = f.target.box_xywh
    assert box is not None and f.target.visible_fraction > 0.95
    cx, cy = box[0] + box[2] / 2, box[1] + box[3] / 2
    assert abs(cx - 320) < 3 and abs(cy - 180) < 3
    # A 4.5 m long car seen from 30 m (+1.5 m roof nearer) with fx = 320/tan(35 deg): about 4.5*fx/28.5 px tall.
    fx = 320 / math.tan(math.radians(35))
    assert box[3] == pytest.approx(4.5 * fx / 28.5, rel=0.12)
    assert box[2] == pytest.approx(1.9 * fx / 28.5, rel=0.2)


def test_target_moves_in_the_image_as_it_drives():
    s = scenario_from_dict(MINIMAL)
    cam = SyntheticCamera(s)
    pose = _looking_down_at(5.0, 0.0)
    y0 = cam.render(0.0, pose).target.box_xywh[1]
    y1 = cam.render(1.0, pose).target.box_xywh[1]
    # Camera looking straight down with yaw 0: north is up in the image (image y decreases).
    assert y1 < y0 - 20


def test_target_out_of_view_has_no_box():
    cam = SyntheticCamera(scenario_from_dict(MINIMAL))
    f = cam.render(0.0, _looking_down_at(80.0, 80.0))
    assert f.target.box_xywh is None and f.target.visible_fraction == 0.0


def test_a_sub_pixel_target_far_away_is_not_visible_instead_of_a_crash():
    """Issue 15 defect 7: a mask only faintly non-zero (no pixel more than half covered) crashed ``_truth``."""
    cam = SyntheticCamera(scenario_from_dict({**MINIMAL, "targets": [{**MINIMAL["targets"][0], "kind": "person"}]}))
    pose = CameraPose(0.145, -0.089, 270.86, -2.946, -1.57125)     # a person seen from 271 m straight down
    obj = cam.objects[0]
    mask, hull_area, _ = cam._draw_object(np.zeros((360, 640, 3), np.float32), pose, obj, obj.motion.state(0.0))
    assert 0 < mask.max() <= 127 and hull_area > 0                  # the case that crashed: faint, not empty
    f = cam.render(0.0, pose)
    assert f.target.box_xywh is None and f.target.visible_fraction == 0.0 and f.target.in_frame_fraction == 1.0
    # every nadir view from 80..400 m at sub-pixel offsets renders (some of them are the faint case)
    rng = np.random.default_rng(3)
    for _ in range(60):
        t = cam.render(0.0, CameraPose(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(80, 400),
                                       rng.uniform(-3, 3), -math.pi / 2 + rng.normal(0, 0.002)), effects=False).target
        assert (t.box_xywh is None) == (t.visible_fraction == 0.0)


def test_occluder_hides_the_target():
    data = {**MINIMAL, "occluders": [{"kind": "tree", "center_ne_m": [0, 0], "radius_m": 6.0, "height_m": 8.0}]}
    cam = SyntheticCamera(scenario_from_dict(data))
    f = cam.render(0.0, _looking_down_at(0.0, 0.0))
    assert f.target.occluded_fraction > 0.9 and f.target.visible_fraction < 0.1


@pytest.mark.slow
def test_render_is_deterministic_for_a_seed_and_differs_across_seeds():
    s = load_scenario("straight_road")
    a = render_sequence(s, num_frames=3)
    b = render_sequence(s, num_frames=3)
    np.testing.assert_array_equal(a.frames[2], b.frames[2])
    c = render_sequence(scenario_from_dict({**MINIMAL, "seed": 5}), num_frames=1)
    d = render_sequence(scenario_from_dict({**MINIMAL, "seed": 6}), num_frames=1)
    assert np.abs(c.frames[0].astype(int) - d.frames[0].astype(int)).mean() > 5
    assert a.frames[0].shape == (360, 640, 3) and a.frames[0].dtype == np.uint8


@pytest.mark.slow
def test_leaving_the_field_of_view_gives_absent_ground_truth():
    seq = render_sequence(load_scenario("leaves_fov"), num_frames=int(20 * 15))
    assert not np.isnan(seq.gt_boxes[0]).any()
    assert np.isnan(seq.gt_boxes[-1]).all()


def test_path_motion_integrates_the_speed_profile():
    m = PathMotion(np.array([[0, 0], [10, 0], [10, 10]]), np.array([[0, 0.0], [2, 2.0], [10, 2.0]]))
    assert m.distance(2.0) == pytest.approx(2.0)  # ramp 0 -> 2 m/s over 2 s
    st = m.state(7.0)  # 2 + 2*5 = 12 m: 2 m into the second leg (heading east)
    assert (st.north_m, st.east_m) == pytest.approx((10.0, 2.0))
    assert st.heading_rad == pytest.approx(math.pi / 2)
    assert m.state(100.0).speed_m_s == 0.0  # stopped at the end


def test_rounded_corners_keep_speed_and_turn_the_heading_gradually():
    """``turn_radius_m``: a right-angle corner becomes a 10 m arc; the distance along the path is still the
    integral of the speed, each step moves exactly ``speed x dt``, and the heading turns at speed / radius."""
    wp, speed = np.array([[0, 0], [60, 0], [60, 60], [120, 60], [120, 0]]), np.array([[0, 6.0]])
    m = PathMotion(wp, speed, turn_radius_m=10.0)
    assert m.length_m == pytest.approx(240.0 - 3 * (20.0 - 10.0 * math.pi / 2))  # each corner: 2 r -> r pi / 2
    dt = 0.05
    prev = m.state(0.0)
    for t in np.arange(dt, 37.5, dt):
        st = m.state(t)
        assert math.hypot(st.north_m - prev.north_m, st.east_m - prev.east_m) == pytest.approx(6.0 * dt, rel=1e-4)  # an arc step: its chord
        turn = (st.heading_rad - prev.heading_rad + math.pi) % (2 * math.pi) - math.pi
        assert abs(turn) <= 6.0 * dt / 10.0 + 1e-9
        prev = st
    mid = m.state((50.0 + 10.0 * math.pi / 4) / 6.0)  # half-way round the first (clockwise) corner
    assert mid.heading_rad == pytest.approx(math.pi / 4)
    assert math.hypot(mid.north_m - 50.0, mid.east_m - 10.0) == pytest.approx(10.0)  # on the arc round (50, 10)
    assert m.state(100.0).heading_rad == pytest.approx(-math.pi / 2)
    sharp = PathMotion(wp, speed)
    assert sharp.length_m == 240.0 and np.array_equal(sharp.polyline(), wp)  # 0 keeps the polyline as it was
    short = PathMotion(np.array([[0, 0], [4, 0], [4, 4]]), speed, turn_radius_m=10.0)  # legs too short for r
    assert short.length_m == pytest.approx(4.0 + 2.0 * math.pi / 2)  # shrunk to r = 2 m (half of each leg)
    with pytest.raises(ValueError, match="turn radius"):
        PathMotion(wp, speed, turn_radius_m=-1.0)


def test_every_builtin_scenario_loads():
    names = builtin_scenarios()
    for required in ("default", "straight_road", "turns", "speed_changes", "stop_and_go", "occlusion_trees",
                     "occlusion_bridge", "distractor_crossing", "leaves_fov"):
        assert required in names
    for n in names:
        assert load_scenario(n).description


@pytest.mark.parametrize("change, message", [
    ({"colour": 1}, "colour: unknown key"),
    ({"duration_s": -1}, "duration_s: must be > 0 and <= 3600 s, got -1"),
    ({"camera": {"hfov_deg": 200}}, "camera.hfov_deg"),
    ({"targets": []}, "exactly one target"),
    ({"targets": [{"waypoints": [[0, 0]], "speeds": [[0, 1]]}]}, "targets[0].waypoints"),
    ({"targets": [{"waypoints": [[0, 0], [1, 1]], "speeds": [[0, 1]], "kind": "tank"}]}, "unknown kind 'tank'"),
    ({"ground": {"textures": ["lava"]}}, "unknown texture 'lava'"),
    ({"occluders": [{"kind": "tree", "center_ne_m": [0, 0], "height_m": 99}]}, "occluders[0].height_m"),
])
def test_bad_scenarios_name_the_key(change, message):
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict({**MINIMAL, **change}, "x.toml")
    assert message in str(e.value) and "x.toml" in str(e.value)


BASE_TOML = """duration_s = 10.0
[vehicle]
height_m = 25.0
[ground]
margin_m = 80.0
[[targets]]
waypoints = [[0, 0], [50, 0], [50, 40]]
speeds = [[0, 5.0]]
"""


@pytest.mark.parametrize("old, new, message", [
    ("duration_s = 10.0", "duration_s = inf", "duration_s: must be > 0 and <= 3600 s, got inf"),
    ("duration_s = 10.0", "duration_s = 1e308", "duration_s: must be > 0 and <= 3600 s, got 1e+308"),
    ("[[0, 0], [50, 0], [50, 40]]", "[[0, 0], [nan, 0], [50, 40]]",
     "targets[0].waypoints[1]: must be [north_m, east_m], finite and within 10000 m of home, got [nan, 0.0]"),
    ("[[0, 0], [50, 0], [50, 40]]", "[[0, 0], [50, 0], [50, 0], [50, 40]]",
     "targets[0].waypoints[2]: must differ from the previous waypoint, got [50.0, 0.0] twice"),
    ("[[0, 0], [50, 0], [50, 40]]", "[[0, 0], [50, 0], [1e9, 40]]", "targets[0].waypoints[2]: must be [north_m"),
    ("margin_m = 80.0", "margin_m = 1e7", "ground.margin_m: must be >= 0 and <= 1000 m, got 10000000.0"),
    ("margin_m = 80.0", "margin_m = -500.0", "ground.margin_m: must be >= 0 and <= 1000 m, got -500.0"),
    ("margin_m = 80.0", "margin_m = 1000.0\nmeters_per_px = 0.02",
     "ground: the ground map would be 102500 x 102000 px (10455 Mpx, at most 64)"),
    ("margin_m = 80.0", "margin_m = 80.0\nroad_width_m = -50.0",
     "ground.road_width_m: must be >= 0.5 and <= 50 m, got -50.0"),
    ("height_m = 25.0", "height_m = 25.0\nstart_north_m = nan", "vehicle.start_north_m: must be >= -10000 and <= 10000 m, got nan"),
    ("height_m = 25.0", "height_m = 25.0\nstart_east_m = -inf", "vehicle.start_east_m: must be >= -10000 and <= 10000 m, got -inf"),
    ("height_m = 25.0", "height_m = 25.0\nfollow_distance_m = inf", "vehicle.follow_distance_m: must be > 0.5 and <= 1000 m"),
    ("height_m = 25.0", "height_m = nan", "vehicle.height_m: must be >= 1 and <= 500 m, got nan"),
    ("speeds = [[0, 5.0]]", "speeds = [[0, inf]]",
     "targets[0].speeds[0]: must be [time_s, speed_m_s] with time in [0, 3600] s and speed in [0, 60] m/s, got [0.0, inf]"),
    ("speeds = [[0, 5.0]]", "speeds = [[nan, 5.0]]", "targets[0].speeds[0]: must be [time_s, speed_m_s]"),
    ("speeds = [[0, 5.0]]", "speeds = [[0, 5.0]]\nsize_m = [4.5, inf, 1.5]", "targets[0].size_m: needs [length, width, height]"),
    ("speeds = [[0, 5.0]]", "speeds = [[0, 5.0]]\nstart_offset_m = nan", "targets[0].start_offset_m: must be >= 0"),
    ("speeds = [[0, 5.0]]", "speeds = [[0, 5.0]]\n[[occluders]]\nkind = 'tree'\ncenter_ne_m = [nan, 0]",
     "occluders[0].center_ne_m: must be [north_m, east_m], finite"),
    ("speeds = [[0, 5.0]]", "speeds = [[0, 5.0]]\n[[occluders]]\nkind = 'tree'\ncenter_ne_m = [0, 0]\nradius_m = inf",
     "occluders[0].radius_m: must be > 0 and <= 100 m, got inf"),
])
def test_out_of_range_scenario_values_are_rejected_at_load(tmp_path, old, new, message):
    """Issue 15: inf/NaN/absurd scenario values gave tracebacks or a late "target is not visible"."""
    assert old in BASE_TOML
    p = tmp_path / "bad.toml"
    p.write_text(BASE_TOML.replace(old, new, 1))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    text = str(e.value)
    assert text.startswith(f"scenario {p}: ") and message in text
    assert "\n" not in text and "; " not in text          # one line, one problem


def test_base_scenario_of_the_range_tests_is_valid_and_renders(tmp_path):
    p = tmp_path / "ok.toml"
    p.write_text(BASE_TOML)
    r = render_sequence(load_scenario(p), num_frames=2)
    assert len(r.frames) == 2


def test_replay_rejects_an_infinite_scenario_duration_with_one_line(tmp_path, capsys):
    from app.cli import main

    p = tmp_path / "inf.toml"
    p.write_text(BASE_TOML.replace("duration_s = 10.0", "duration_s = inf"))
    assert main(["replay", "--scenario", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert str(p) in err and "duration_s" in err and "inf" in err


def test_scenario_files(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = [")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "missing.toml")
