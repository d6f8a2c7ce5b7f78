"""The closed loop in the simulator: teach, locate, plan, fly, record; and the demo's report."""

import json

import numpy as np
import pytest

from screwsight.cli import main
from screwsight.planning.ik import PA10Arm
from screwsight.planning.pa10 import JOINT_LOWER, JOINT_UPPER
from screwsight.recording import Recording

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def world():
    from screwsight.sim.scene import generate_scene
    from screwsight.sim.world import World

    # The demo's ceiling (the central joist over the base, 1.5 m up); short passes keep it cheap.
    w = World(generate_scene("default"), lighting="morning")
    yield w
    w.close()


def perfect_locator(scene, error_deg=0.5):
    """A stand-in for the LGS locator: the true central joist, turned by ``error_deg`` about z.

    The loop's own behaviour (teach, plan, fly, record) is tested with it, apart from the
    locator's accuracy (the locator has its own tests; ``test_demo_report`` runs the real one).
    """
    from screwsight.lgs.locate import LocateResult, MemberEstimate
    from screwsight.transforms import rotation_about

    m = scene.central_member()

    def locate(left, right, rig, T_base_camera, horizontal=True):
        d = rotation_about([0, 0, 1], np.radians(error_deg)) @ m.direction
        p = m.point_at(0.5 * m.length + float((T_base_camera[:3, 3] - m.point_at(0.5 * m.length)) @ m.direction))
        return LocateResult("ok", member=MemberEstimate(p, d, m.width))

    return locate


@pytest.fixture(scope="module")
def loop(world, tmp_path_factory):
    from screwsight.pipeline import run_closed_loop

    out = tmp_path_factory.mktemp("loop") / "rec"
    return run_closed_loop(out, world.scene, world=world, images_per_m=10, pass_length_m=0.25,
                           locator=perfect_locator(world.scene))


def test_closed_loop_completes(loop):
    assert loop.status == "ok", loop.reason
    assert loop.locate.ok
    assert loop.member_errors["angle_deg"] == pytest.approx(0.5, abs=1e-9)
    # The pass follows the estimate, not the truth: the plan's direction is the turned one.
    d = loop.plan.waypoints[-1][:3, 3] - loop.plan.waypoints[0][:3, 3]
    assert np.degrees(np.arctan2(d[1], d[0])) == pytest.approx(0.5, abs=1e-9)
    assert len(loop.flown_poses) == len(loop.plan.waypoints) == 3
    rec = Recording(loop.recording)
    assert rec.teach is not None and rec.teach.index == 0
    assert [f.role for f in rec.frames] == ["teach", "pass", "pass", "pass"]
    assert rec.ground_truth is not None and len(rec.ground_truth.screws) > 0


def test_recorded_poses_are_fk_of_recorded_joints(loop):
    arm = PA10Arm(dof=7)
    rec = Recording(loop.recording)
    for f in rec.frames:
        q = np.asarray(f.joints)
        assert q.shape == (7,)
        assert np.all(q >= JOINT_LOWER) and np.all(q <= JOINT_UPPER)
        np.testing.assert_allclose(f.T_base_camera, arm.fk(q), atol=1e-12)
    # ... and not the plan: the servo's tracking error moves the camera a little (< 1 mm),
    # and the recording has where it really was.
    diffs = [np.linalg.norm(f.T_base_camera[:3, 3] - W[:3, 3]) for f, W in zip(rec.passes, loop.plan.waypoints)]
    assert 1e-6 < max(diffs) < 1e-3
    # Waypoints 1/N apart along the estimated member.
    P = np.array([f.T_base_camera[:3, 3] for f in rec.passes])
    np.testing.assert_allclose(np.linalg.norm(np.diff(P, axis=0), axis=1), 0.1, atol=1e-3)


def test_plan_from_the_recording(loop, tmp_path, capsys):
    # `screwsight plan REC` locates on the teach frame and anchors the grid at the teach pose.
    out = tmp_path / "plan.json"
    assert main(["plan", str(loop.recording), "--images-per-m", "10", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["status"] == "ok" and doc["source"] == str(loop.recording)
    T_teach = Recording(loop.recording).teach.T_base_camera
    m = doc["member"]
    lam_teach = float((T_teach[:3, 3] - np.asarray(m["point"])) @ np.asarray(m["direction"]))
    lams = np.array([w["lambda"] for w in doc["waypoints"]])
    # The grid point nearest the teach camera's foot is the foot itself.
    assert np.min(np.abs(lams - lam_teach)) < 1e-9
    np.testing.assert_allclose(np.diff(lams), 0.1, atol=1e-12)
    assert doc["length_m"] > 0.9  # the whole reachable stretch, as in the demo
    assert (tmp_path / "plan.csv").exists()


def test_demo_report(world, tmp_path, capsys):
    from screwsight.pipeline import run_demo

    out = tmp_path / "demo"
    assert run_demo(out, world=world, images_per_m=10, pass_length_m=0.25) == 0
    text = capsys.readouterr().out
    assert "LGS member:   angle error" in text and "pass:" in text and "frames" in text
    for name in ("report.md", "teach_overlay.png", "top_view.png", "plan.json", "plan.csv", "result.json"):
        assert (out / name).is_file(), name
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "ok" and len(result["member"]["direction"]) == 3
    md = (out / "report.md").read_text()
    assert "LGS angle error" in md and "![top_view](top_view.png)" in md
    rep = json.loads((out / "report.json").read_text())
    assert rep["pass_frames"] == 3
    if "screws_present" in rep:
        # Only numbers the run measured: found <= present, and the screws listed are the screws mapped.
        assert 0 <= rep["screws_found"] <= rep["screws_present"]
        assert rep["screws_mapped"] == len(result["screws"])


def test_demo_refuses_to_write_its_report_into_a_recording(world, tmp_path, capsys):
    from screwsight.cli import main

    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "frames.jsonl").write_text("")
    (rec / "result.json").write_text("{}")  # the user's run result, which the demo would replace
    assert main(["demo", "--out", str(rec)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{rec}: is a recording (frames.jsonl)" in err
    assert sorted(p.name for p in rec.iterdir()) == ["frames.jsonl", "result.json"]
    assert (rec / "result.json").read_text() == "{}"


def test_no_member_found_means_no_motion(world, tmp_path):
    # The operator points the camera at the floor: no member in view. The loop stops after
    # the teach frame: no plan, no pass frames, the reason says why.
    from screwsight.pipeline import run_closed_loop
    from screwsight.transforms import look_at_rotation, make_transform

    T_down = make_transform(look_at_rotation([0, 0, -1], [1, 0, 0]), [0.5, 0.2, 0.8])
    res = run_closed_loop(tmp_path / "rec", world.scene, world=world, T_base_camera_teach=T_down, teach_attempts=1)
    assert res.status == "not_found" and "teach frame" in res.reason
    assert res.plan is None and res.flown_poses == []
    rec = Recording(tmp_path / "rec")
    assert [f.role for f in rec.frames] == ["teach"]
    # The teach frame's pose is the arm's, looking down as asked.
    np.testing.assert_allclose(rec.teach.T_base_camera[:3, 2], [0, 0, -1], atol=1e-3)


def test_random_teach_pose(world):
    # The paper's Table 1 starts: random poses about 1 m below a joist, tilted and turned,
    # drawn until the arm can take one.
    from screwsight.pipeline import _reach_teach

    arm = PA10Arm(dof=7)
    rng = np.random.default_rng(1)
    tilts = []
    for _ in range(5):
        q, member_id = _reach_teach(arm, world.scene, None, None, "random", rng)
        assert np.all(q >= JOINT_LOWER) and np.all(q <= JOINT_UPPER)
        T = arm.fk(q)
        m = world.scene.ground_truth.member(member_id)
        z = T[:3, 2]
        tilts.append(np.degrees(np.arccos(z[2])))
        # The optical axis meets the member's face plane 0.9-1.1 m ahead.
        dist = (m.start[2] - T[2, 3]) / z[2]
        assert 0.9 - 1e-6 < dist < 1.1 + 1e-6
    assert max(tilts) < 10.0 + 1e-6 and max(tilts) > 0.5


def test_operator_refuses_the_wrong_member(world):
    # The paper's operator accepts the detection as the target or not: one of the
    # neighbouring joist (0.303 m to the side) is refused, the aimed-at one accepted.
    from types import SimpleNamespace

    from screwsight.lgs.locate import MemberEstimate
    from screwsight.pipeline import _operator_verdict

    target = world.scene.central_member()
    def located(y):
        return SimpleNamespace(ok=True, reason=None, member=MemberEstimate(
            np.array([0.4, y, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025))

    assert _operator_verdict(located(0.001), world.scene, target.id) == ""
    assert "not the one aimed at" in _operator_verdict(located(0.303), world.scene, target.id)
    # On the right member's line in plan view but 0.7 m too low: a phantom, refused.
    low = located(0.0)
    low.member.point[2] = 0.8
    assert "700 mm from the member" in _operator_verdict(low, world.scene, target.id)
    assert _operator_verdict(SimpleNamespace(ok=False, reason="no member in view"), world.scene, target.id) \
        == "no member in view"


def test_member_out_of_reach_means_no_motion(world, tmp_path, monkeypatch):
    # A locator that puts the member 2 m higher than it is: the planner finds no reachable
    # waypoint, the arm does not move, the reason gives the distance.
    from screwsight.lgs.locate import LocateResult, MemberEstimate
    from screwsight.pipeline import run_closed_loop

    def high(left, right, rig, T, horizontal=True):
        return LocateResult("ok", member=MemberEstimate(np.array([0.4, 0.0, 3.5]), np.array([1.0, 0, 0]), 0.025))

    from screwsight import pipeline

    # The operator's check refuses a line 2 m off the joist aimed at ...
    res = run_closed_loop(tmp_path / "rec", world.scene, world=world, locator=high, teach_attempts=1)
    assert res.status == "not_found" and "mm from the member" in res.reason
    # ... so let it through to see the planner refuse it.
    monkeypatch.setattr(pipeline, "OPERATOR_GATE_M", 10.0)
    res = run_closed_loop(tmp_path / "rec2", world.scene, world=world, locator=high, teach_attempts=1)
    assert res.status == "out_of_reach" and "2.883 m" in res.reason and "nothing moved" in res.reason
    assert res.plan is None and res.flown_poses == []
    assert [f.role for f in Recording(tmp_path / "rec2").frames] == ["teach"]
