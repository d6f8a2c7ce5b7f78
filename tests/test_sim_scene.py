"""Scene generator and camera poses of the simulator (no rendering)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from screwsight.groundtruth import GroundTruth
from screwsight.sim.camera import BASELINE_M, bumblebee2_rig
from screwsight.sim.poses import PosesError, load_poses, pass_poses, teach_pose
from screwsight.sim.scene import BOARD_THICKNESS_M, SceneError, generate_scene, parse_seed
from screwsight.transforms import check_rigid, invert_transform, transform_points


def test_rig_is_a_bumblebee2_with_a_real_rectification():
    rig = bumblebee2_rig()
    L, R = rig.left, rig.right
    assert (L.width, L.height) == (640, 480)
    hfov = math.degrees(2 * math.atan(320 / L.fx))
    assert 64.0 < hfov < 68.0  # 3.8 mm lens, 7.4 um pixels
    assert rig.baseline_m == pytest.approx(BASELINE_M, abs=1e-12)
    assert L.D[0] < -0.2  # barrel
    assert not np.array_equal(L.K, R.K)
    # The right camera is rotated: rectification rotations are not identity.
    angle = math.degrees(np.arccos((np.trace(rig.T_right_left[:3, :3]) - 1) / 2))
    assert 0.1 < angle < 1.0
    assert not np.allclose(L.R, np.eye(3), atol=1e-4)


def test_default_scene_geometry(sim_scene):
    gt = sim_scene.ground_truth
    joists = sim_scene.joists()
    assert len(joists) == 9
    # 303 mm spacing: neighbouring centre lines.
    ys = sorted(float(m.start[1]) for m in joists)
    assert np.allclose(np.diff(ys), 0.303, atol=1e-9)
    assert {m.width for m in joists} == {0.025, 0.050}  # single and double joists
    carrying = [m for m in gt.members if m.kind == "carrying"]
    assert carrying and all(m.width == 0.012 and m.depth == 0.038 for m in carrying)
    # Carrying channels are perpendicular to and on top of the joists.
    for c in carrying:
        assert abs(float(c.direction @ joists[0].direction)) < 1e-9
        assert c.start[2] == pytest.approx(sim_scene.face_z_m + 0.019)
    assert 0.3 <= sim_scene.slab_gap_m <= 0.8
    assert sim_scene.central_member().id == 5 and sim_scene.central_member().kind == "joist"


def test_screws_where_the_boards_left_them(sim_scene):
    gt = sim_scene.ground_truth
    screws = gt.screws
    d = np.array([s.head_diameter for s in screws])
    assert d.min() >= 0.007 and d.max() <= 0.0085
    # Density: about 30 per square metre of ceiling (joist length x spacing).
    area = sim_scene.params["length_m"] * sim_scene.params["n_joists"] * 0.303
    assert 25 <= len(screws) / area <= 35
    finishes = {s.finish for s in screws}
    assert finishes == {"zinc", "phosphate"}
    tilted = [s for s in screws if abs(s.axis[2] + 1) > 1e-9]
    assert 0 < len(tilted) < 0.15 * len(screws)
    assert sim_scene.params["n_missing"] > 0
    for s in screws:
        assert np.linalg.norm(s.axis) == pytest.approx(1.0)
        m = gt.member(s.member_id)
        # Face centre: the board thickness along the shank below the joist face,
        # on the face (within the jitter) of its member.
        entry = s.position - s.axis * (BOARD_THICKNESS_M / -s.axis[2])
        assert entry[2] == pytest.approx(sim_scene.face_z_m, abs=1e-9)
        assert m.distance_to_line(entry) < m.width / 2
        if abs(s.axis[2] + 1) < 1e-12:
            assert s.position[2] == pytest.approx(sim_scene.face_z_m - BOARD_THICKNESS_M, abs=1e-12)
    # Spacing along one joist: about 110 mm.
    xs = np.sort([s.position[0] for s in gt.screws_on(5)])
    gaps = np.diff(xs)
    assert 0.09 < np.median(gaps) < 0.13


def test_ground_truth_round_trips_through_json(sim_scene):
    gt = sim_scene.ground_truth
    back = GroundTruth.from_dict(json.loads(json.dumps(gt.to_dict())))
    assert back.screws == gt.screws and back.members == gt.members


def test_seeds_are_deterministic_and_differ():
    a, b, c = generate_scene(11), generate_scene("11"), generate_scene(12)
    assert a.mjcf == b.mjcf and a.ground_truth.to_dict() == b.ground_truth.to_dict()
    assert a.mjcf != c.mjcf
    # A random scene is yawed and still has its joists at the spacing asked for.
    s = generate_scene(3, joist_spacing_m=0.455)
    ys = sorted(float(transform_points(invert_transform(s.T_base_ceiling), m.start)[1]) for m in s.joists())
    assert np.allclose(np.diff(ys), 0.455, atol=1e-9)


@pytest.mark.parametrize("seed", [-1, "x", "1.5", True, None, 2.0])
def test_bad_seed_is_one_line(seed):
    with pytest.raises(SceneError) as e:
        parse_seed(seed)
    assert "seed" in str(e.value) and "\n" not in str(e.value)


def test_bad_spacing():
    with pytest.raises(SceneError, match="joist_spacing_m"):
        generate_scene("default", joist_spacing_m=1.5)


def test_pass_poses_look_straight_up_along_the_member(sim_scene):
    m = sim_scene.ground_truth.member(5)
    poses = pass_poses(m, images_per_m=30, offset_m=0.3, length_m=1.0)
    assert len(poses) == 31
    centres = np.array([T[:3, 3] for T in poses])
    assert np.allclose(np.diff(centres, axis=0), m.direction / 30, atol=1e-12)
    for T in poses:
        check_rigid(T)
        assert np.allclose(T[:3, 2], [0, 0, 1])  # optical axis up
        assert np.allclose(T[:3, 0], m.direction)  # image u along the member
        assert float(m.distance_to_line(T[:3, 3])) == pytest.approx(0.3, abs=1e-12)
        assert T[2, 3] == pytest.approx(m.start[2] - 0.3, abs=1e-12)


@pytest.mark.parametrize("kw, what", [({"images_per_m": 0}, "images_per_m"), ({"images_per_m": float("nan")}, "images_per_m"),
                                      ({"offset_m": float("inf")}, "offset_m"), ({"length_m": -1.0}, "pass length"),
                                      ({"length_m": float("nan")}, "pass length")])
def test_pass_poses_refuses_impossible_parameters_as_poses_errors(sim_scene, kw, what):
    # A ScrewsightError (one line, exit 2 from the CLI), not a ValueError traceback.
    with pytest.raises(PosesError, match=what):
        pass_poses(sim_scene.ground_truth.member(5), **kw)


def test_teach_pose_puts_the_member_near_the_image_centre(sim_scene):
    rig = bumblebee2_rig()
    T, mid = teach_pose(sim_scene, None)
    m = sim_scene.ground_truth.member(mid)
    assert T[2, 3] == pytest.approx(m.start[2] - 1.0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        T, mid = teach_pose(sim_scene, rng)
        m = sim_scene.ground_truth.member(mid)
        check_rigid(T)
        # Tilt from vertical at most 10 deg; distance about 1 m.
        assert math.degrees(math.acos(T[2, 2])) <= 10.0 + 1e-9
        p = transform_points(invert_transform(T), m.point_at(np.linspace(0, m.length, 3001)))
        uv = rig.left.project(p, distort=False)
        # The member's centre line passes within 40 mm x f / 1.1 m of the image centre.
        dist_px = np.min(np.hypot(uv[:, 0] - rig.left.cx, uv[:, 1] - rig.left.cy))
        assert dist_px < 0.045 * rig.left.fx / 0.85
        assert 0.85 < np.median(p[:, 2][np.abs(uv[:, 0] - 320) < 50]) < 1.2


def test_load_poses_forms_and_errors(tmp_path):
    T = np.eye(4)
    T[2, 3] = 0.5
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"poses": [{"T_base_camera": T.tolist(), "role": "teach"}, T.tolist()]}))
    poses, roles, joints = load_poses(f)
    assert len(poses) == 2 and roles == ["teach", None] and np.array_equal(poses[1], T)
    bad = {"missing.json": None, "notjson.json": "[1, 2", "empty.json": "[]",
           "notrigid.json": json.dumps([(2 * np.eye(4)).tolist()]),
           "role.json": json.dumps([{"T_base_camera": T.tolist(), "role": "fly"}])}
    for name, text in bad.items():
        p = tmp_path / name
        if text is not None:
            p.write_text(text)
        with pytest.raises(PosesError) as e:
            load_poses(p)
        msg = str(e.value)
        assert name in msg and "\n" not in msg
