"""The pass under a member: geometry, spacing, the workspace cut, skips, out of reach, files, CLI."""

import csv
import io
import json
import math

import numpy as np
import pytest

from screwsight.cli import main
from screwsight.planning.ik import PA10Arm
from screwsight.planning.pa10 import DH_D, JOINT_LOWER, JOINT_UPPER, SHOULDER_HEIGHT_M
from screwsight.member import MemberEstimate as Member
from screwsight.planning.trajectory import OutOfReachError, PlanningError, plan_pass
from screwsight.transforms import invert_transform, transform_points

POS_TOL_M = 1e-4
ROT_TOL_RAD = math.radians(0.01)

# The default scene's central joist: along base x through the origin, face 1.5 m up.
DEFAULT = Member(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025)
# An estimate off-axis, turned, and not quite horizontal (an LGS fit without --horizontal).
_d = np.array([0.9, 0.35, 0.03])
TILTED = Member(np.array([0.15, 0.25, 1.45]), _d / np.linalg.norm(_d), 0.025)


@pytest.fixture(scope="module")
def arm7():
    return PA10Arm(dof=7)


@pytest.fixture(scope="module")
def plans(arm7):
    return {name: plan_pass(m, arm7) for name, m in (("default", DEFAULT), ("tilted", TILTED))}


def line_distance(p, q, v):
    d = p - q
    return np.linalg.norm(d - np.outer(d @ v, v), axis=1)


@pytest.mark.parametrize("name", ["default", "tilted"])
def test_pass_parallel_and_at_the_offset(plans, name):
    plan = plans[name]
    m = plan.member
    P = np.array([T[:3, 3] for T in plan.waypoints])
    assert len(P) > 20
    # Parallel to the estimated member: every chord of the pass has the member's direction.
    chords = P[1:] - P[0]
    cosines = (chords @ m.direction) / np.linalg.norm(chords, axis=1)
    angles = np.arctan2(np.linalg.norm(np.cross(chords, m.direction), axis=1), cosines)
    assert np.max(angles) < 1e-9
    # At the requested offset from the member's face line.
    np.testing.assert_allclose(line_distance(P, m.point, m.direction), 0.3, atol=1e-9)
    # Below it: the offset points down (negative z component).
    assert np.all(P[:, 2] < (m.point + np.outer((P - m.point) @ m.direction, m.direction))[:, 2])


@pytest.mark.parametrize("name", ["default", "tilted"])
def test_camera_looks_at_the_member_along_image_x(plans, name):
    plan = plans[name]
    m = plan.member
    for T in plan.waypoints:
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(R[:, 0], m.direction, atol=1e-12)  # image x along the member
        assert R[:, 2] @ m.direction == pytest.approx(0.0, abs=1e-12)  # optical axis across it
        # The member's centre line crosses the optical axis 0.3 m ahead: the image centre.
        hit = transform_points(invert_transform(T), m.point + m.direction * ((T[:3, 3] - m.point) @ m.direction))
        np.testing.assert_allclose(hit, [0.0, 0.0, 0.3], atol=1e-9)
    if name == "default":
        # Horizontal member: the camera looks straight up.
        np.testing.assert_allclose(plan.waypoints[0][:3, 2], [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("N", [5, 30, 100])
def test_waypoint_spacing(arm7, N):
    plan = plan_pass(DEFAULT, arm7, images_per_m=N)
    P = np.array([T[:3, 3] for T in plan.waypoints])
    np.testing.assert_allclose(np.linalg.norm(np.diff(P, axis=0), axis=1), 1.0 / N, atol=1e-12)
    np.testing.assert_allclose(np.diff(plan.lambdas), 1.0 / N, atol=1e-12)
    assert plan.spacing_m == 1.0 / N
    # The whole workspace interval is used: no room for another waypoint at either end.
    assert plan.lambdas[0] - plan.lambda_range[0] < 1.0 / N
    assert plan.lambda_range[1] - plan.lambdas[-1] < 1.0 / N


@pytest.mark.parametrize("N", [4, 101, 0, -30])
def test_images_per_m_out_of_range(arm7, N):
    with pytest.raises(PlanningError, match="images_per_m"):
        plan_pass(DEFAULT, arm7, images_per_m=N)


@pytest.mark.parametrize("name", ["default", "tilted"])
def test_joints_reach_the_waypoints_within_limits(arm7, plans, name):
    plan = plans[name]
    for T, q in zip(plan.waypoints, plan.joints):
        assert np.all(q >= JOINT_LOWER) and np.all(q <= JOINT_UPPER)
        F = arm7.fk(q)
        assert np.linalg.norm(F[:3, 3] - T[:3, 3]) < POS_TOL_M
        c = (np.trace(F[:3, :3].T @ T[:3, :3]) - 1) / 2
        assert np.arccos(np.clip(c, -1, 1)) < ROT_TOL_RAD
    # A continuous flight: neighbouring waypoints 33 mm apart need no big joint swing.
    assert np.max(np.abs(np.diff(np.array(plan.joints), axis=0))) < 0.5


def wrist_distance(arm, T_base_camera):
    T_f = T_base_camera @ invert_transform(arm.T_flange_camera)
    w = T_f[:3, 3] - DH_D[6] * T_f[:3, 2]
    return float(np.linalg.norm(w - [0, 0, SHOULDER_HEIGHT_M]))


def test_pass_is_cut_at_the_workspace_boundary(arm7):
    # Ask for 3 m of member; the arm reaches only part of it: cut at both ends, and where.
    plan = plan_pass(DEFAULT, arm7, lambda_range=(-1.5, 1.5))
    assert [c["side"] for c in plan.cut] == ["start", "end"]
    from screwsight.planning.trajectory import pass_pose

    for c in plan.cut:
        lam = c["lambda"]
        assert "workspace boundary" in c["reason"]
        np.testing.assert_allclose(c["point"], [lam, 0.0, 1.2], atol=1e-12)
        outward = 1.0 if c["side"] == "end" else -1.0
        # Inside: reachable. 1 mm outside: no IK from any start.
        assert arm7.ik(pass_pose(DEFAULT, 0.3, lam)).ok
        assert not arm7.ik(pass_pose(DEFAULT, 0.3, lam + outward * 1e-3), n_restarts=6).ok
        # Without joint limits in the way the boundary is where the wrist centre runs out of
        # upper arm + forearm: 0.930 m from the shoulder.
        assert wrist_distance(arm7, pass_pose(DEFAULT, 0.3, lam)) == pytest.approx(0.93, abs=2e-4)
    lo, hi = plan.lambda_range
    assert -1.5 < lo < plan.lambdas[0] and plan.lambdas[-1] < hi < 1.5
    assert "cut at the end" in plan.summary()


def test_pass_inside_the_workspace_is_not_cut(arm7):
    plan = plan_pass(DEFAULT, arm7, lambda_range=(-0.3, 0.3))
    assert plan.cut == [] and plan.skipped == []
    assert plan.lambdas[0] == pytest.approx(-0.3, abs=1e-12)
    assert plan.lambdas[-1] == pytest.approx(0.3, abs=1e-12)
    assert len(plan.waypoints) == 19


def test_pass_leaving_the_workspace_midway(arm7):
    plan = plan_pass(DEFAULT, arm7, lambda_range=(-0.2, 1.5))
    assert [c["side"] for c in plan.cut] == ["end"]
    assert plan.lambdas[0] == pytest.approx(-0.2, abs=1e-12)
    assert plan.lambdas[-1] <= plan.cut[0]["lambda"] < 1.0


class FlakyArm(PA10Arm):
    """The PA-10 whose IK fails for the camera within 5 mm of x = 0.1 m (a fault injected)."""

    def ik(self, T_base_camera, q_seed=None, n_restarts=6, max_iter=200):
        r = super().ik(T_base_camera, q_seed, n_restarts, max_iter)
        if abs(T_base_camera[0, 3] - 0.1) < 0.005:
            r.ok, r.reason = False, "injected IK failure"
        return r


def test_ik_failure_skips_the_waypoint_and_goes_on(arm7, plans):
    good = plans["default"]
    plan = plan_pass(DEFAULT, FlakyArm())
    assert len(plan.skipped) == 1
    s = plan.skipped[0]
    assert s["lambda"] == pytest.approx(0.1, abs=1e-12) and s["reason"] == "injected IK failure"
    assert all(abs(lam - 0.1) > 0.01 for lam in plan.lambdas)
    # The rest of the pass is unchanged: same first and last waypoint, one fewer in between.
    assert plan.lambdas[0] == pytest.approx(good.lambdas[0]) and plan.lambdas[-1] == pytest.approx(good.lambdas[-1])
    assert len(plan.waypoints) == len(good.waypoints) - 1
    assert s["index"] not in plan.indices and s["index"] - 1 in plan.indices and s["index"] + 1 in plan.indices
    assert "skipped waypoint" in plan.summary()


def test_member_out_of_reach(arm7):
    far = Member(np.array([0.0, 0.0, 3.5]), np.array([1.0, 0.0, 0.0]), 0.025)
    with pytest.raises(OutOfReachError) as ei:
        plan_pass(far, arm7)
    # Pass line 0.3 m below the face, at z = 3.2; the shoulder at z = 0.317.
    assert ei.value.distance_m == pytest.approx(3.2 - SHOULDER_HEIGHT_M, abs=1e-12)
    assert "2.883 m" in str(ei.value) and "out of reach" in str(ei.value)
    beside = Member(np.array([0.0, 1.2, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025)
    with pytest.raises(OutOfReachError) as ei:
        plan_pass(beside, arm7)
    assert ei.value.distance_m == pytest.approx(math.hypot(1.2, 1.2 - SHOULDER_HEIGHT_M), abs=1e-12)


def test_member_within_the_sphere_but_not_reachable_looking_up(arm7):
    # Pass line 1.095 m above the shoulder: inside the 1.104 m bound on the camera, but
    # looking up the wrist centre is 0.155 m lower, 0.94 m from the shoulder at best,
    # beyond upper arm + forearm (0.93 m). IK along the line decides, not the sphere.
    m = Member(np.array([0.0, 0.0, SHOULDER_HEIGHT_M + 1.095 + 0.3]), np.array([1.0, 0.0, 0.0]), 0.025)
    with pytest.raises(OutOfReachError, match="out of reach") as ei:
        plan_pass(m, arm7)
    assert ei.value.distance_m == pytest.approx(1.095, abs=1e-9)
    assert ei.value.distance_m < ei.value.reach_m
    assert "wrist centre" in str(ei.value)


def test_vertical_member_is_refused(arm7):
    m = Member(np.array([0.0, 0.0, 1.5]), np.array([0.0, 0.05, 1.0]) / np.linalg.norm([0, 0.05, 1]), 0.025)
    with pytest.raises(PlanningError, match="vertical"):
        plan_pass(m, arm7)


def test_four_dof_pass_over_the_base_is_exact(plans):
    # The default joist passes over the base axis: the restricted arm's vertical plane
    # contains the pass, so even its image orientation is right.
    plan = plan_pass(DEFAULT, PA10Arm(dof=4), lambda_range=(-0.3, 0.3))
    assert plan.dof == 4 and len(plan.waypoints) == 19
    arm = PA10Arm(dof=4)
    for T, q in zip(plan.waypoints, plan.joints):
        np.testing.assert_array_equal(q[[2, 4, 6]], 0.0)
        F = arm.fk(q)
        assert np.linalg.norm(F[:3, 3] - T[:3, 3]) < POS_TOL_M
        assert F[:3, 2] @ T[:3, 2] > math.cos(ROT_TOL_RAD)
    assert max(plan.rot_err_rad) < ROT_TOL_RAD


def test_four_dof_off_axis_reports_the_orientation_residual():
    m = Member(np.array([0.0, 0.3, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025)
    arm = PA10Arm(dof=4)
    plan = plan_pass(m, arm, lambda_range=(0.2, 0.5))
    # The restricted arm's image x points away from the base axis, so its angle to the
    # member is the azimuth of the waypoint seen from the base; the optical axis is vertical.
    for T, q, rerr in zip(plan.waypoints, plan.joints, plan.rot_err_rad):
        F = arm.fk(q)
        assert np.linalg.norm(F[:3, 3] - T[:3, 3]) < POS_TOL_M
        assert F[:3, 2] @ [0, 0, 1] > math.cos(1e-4)
        yaw = math.atan2(np.cross(F[:3, 0], T[:3, 0]) @ [0, 0, 1], F[:3, 0] @ T[:3, 0])
        assert abs(yaw) == pytest.approx(rerr, abs=1e-4)
    assert max(plan.rot_err_rad) > math.radians(20)
    assert "orientation residual" in plan.summary()


def test_json_and_csv(plans):
    plan = plans["tilted"]
    doc = json.loads(json.dumps(plan.to_json()))
    assert len(doc["waypoints"]) == len(plan.waypoints)
    w0 = doc["waypoints"][0]
    np.testing.assert_allclose(w0["T_base_camera"], plan.waypoints[0])
    np.testing.assert_allclose(w0["joints"], plan.joints[0])
    assert doc["spacing_m"] == pytest.approx(1 / 30) and doc["dof"] == 7
    rows = list(csv.DictReader(io.StringIO(plan.to_csv())))
    assert len(rows) == len(plan.waypoints)
    np.testing.assert_allclose([float(rows[3][k]) for k in ("x_m", "y_m", "z_m")], plan.waypoints[3][:3, 3], atol=1e-9)
    np.testing.assert_allclose(float(rows[3]["E1_rad"]), plan.joints[3][3], atol=1e-12)


def test_cli_plan(tmp_path, capsys):
    mj = tmp_path / "locate.json"
    mj.write_text(json.dumps({"status": "ok", "frame": 0, "member": DEFAULT.to_json()}))
    out = tmp_path / "plan.json"
    assert main(["plan", "--member", str(mj), "--images-per-m", "10", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["status"] == "ok" and doc["images_per_m"] == 10
    rows = list(csv.DictReader(io.StringIO((tmp_path / "plan.csv").read_text())))
    assert len(rows) == len(doc["waypoints"]) > 5
    assert "wrote" in capsys.readouterr().out

    far = tmp_path / "far.json"
    far.write_text(json.dumps({"status": "ok", "member": {"point": [0, 0, 3.5], "direction": [1, 0, 0], "width": 0.025}}))
    assert main(["plan", "--member", str(far), "--out", str(tmp_path / "far_plan.json")]) == 3
    err = capsys.readouterr().err
    assert "out of reach" in err and "2.883 m" in err
    doc = json.loads((tmp_path / "far_plan.json").read_text())
    assert doc["status"] == "out_of_reach" and doc["distance_m"] == pytest.approx(2.883)
    assert not (tmp_path / "far_plan.csv").exists()

    assert main(["plan", "--member", str(mj), "--images-per-m", "200", "--out", str(out)]) == 2
    assert "--images-per-m: must be <= 100" in capsys.readouterr().err
    assert main(["plan", "--member", str(tmp_path / "missing.json"), "--out", str(out)]) == 2
    assert "missing.json" in capsys.readouterr().err
