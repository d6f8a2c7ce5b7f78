"""Multi-image fusion and `screwsight run` on a short synthetic pass."""

from __future__ import annotations

import json

import numpy as np
import pytest

from screwsight.member import MemberEstimate
from screwsight.screws import ScrewDetector, ScrewTracker, map_pass
from screwsight.screws.detect import Candidate
from screwsight.screws.mapping import views_of_points
from screwsight.screws.synthetic import SyntheticScrew, render_member_view, screw_positions_along
from screwsight.sim.camera import bumblebee2_rig
from screwsight.transforms import check_rigid, invert_transform, look_at_rotation, make_transform

MEMBER = MemberEstimate(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025)
S_SCREWS = np.array([-0.11, 0.0, 0.11])


class _Frame:
    def __init__(self, index, T, L, R):
        self.index, self.T_base_camera, self._L, self._R = index, T, L, R

    def load_left(self):
        return self._L

    def load_right(self):
        return self._R


@pytest.fixture(scope="module")
def rig():
    return bumblebee2_rig()


@pytest.fixture(scope="module")
def truth():
    return screw_positions_along(MEMBER, S_SCREWS)


@pytest.fixture(scope="module")
def frames(rig, truth):
    R = look_at_rotation(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    screws = [SyntheticScrew(p, cross_angle_rad=0.5 * i) for i, p in enumerate(truth)]
    out = []
    for k, s in enumerate(np.arange(-0.10, 0.101, 1 / 30)):  # 30 images per metre
        T = make_transform(R, np.array([s, 0.003, 1.2]))
        L = render_member_view(rig.left, T, MEMBER, screws, seed=k)
        Rr = render_member_view(rig.right, T @ invert_transform(rig.T_right_left), MEMBER, screws, seed=100 + k)
        out.append(_Frame(k, T, L, Rr))
    return out


def test_map_recovers_every_screw_once(rig, truth, frames):
    res = map_pass(frames, rig, MEMBER)
    P = np.array([s.position for s in res.screws])
    assert len(P) == len(truth)
    d = np.linalg.norm(P[:, None] - truth[None], axis=2)
    # one to one, within 0.5 mm (the strip resolution is 0.6 mm; many views average)
    assert sorted(d.argmin(axis=1).tolist()) == [0, 1, 2]
    assert d.min(axis=1).max() < 5e-4
    for s in res.screws:
        assert s.views >= 3 and 0 < s.confidence <= 1
        T = check_rigid(s.T_base_tool)
        assert np.allclose(T[:3, 3], s.position)
        assert np.allclose(T[:3, 2], MEMBER.R_base_member()[:, 2])  # bit advances into the ceiling


def test_single_frame_false_alarm_is_not_mapped(rig, truth, frames):
    trk = ScrewTracker(MEMBER)
    det = ScrewDetector()
    fake_at = 3
    for f in frames:
        fd = det.detect(f.load_left(), rig.left, f.T_base_camera, MEMBER, right_gray=f.load_right(), rig=rig,
                        index=f.index)
        if f.index == fake_at:  # a glint the detector took for a head, once
            p = screw_positions_along(MEMBER, [0.05])[0]
            uv = rig.left.project((invert_transform(f.T_base_camera) @ np.append(p, 1))[:3][None])[0]
            fd.candidates.append(Candidate(uv[0], uv[1], 0.9, True, p, True, 0.9, "dark_ground", False, p))
        trk.update(fd, rig.left, f.T_base_camera)
    mapped = np.array([s.position for s in trk.screws()])
    assert len(mapped) == 3
    assert np.min(np.linalg.norm(mapped - screw_positions_along(MEMBER, [0.05])[0], axis=1)) > 0.02
    allt = trk.screws(all_tracks=True)
    fake = [s for s in allt if abs(s.position[0] - 0.05) < 0.003]
    assert fake and fake[0].views == 1 and fake[0].expected > 1


def test_run_command_writes_result_and_skips_bad_frame(tmp_path, rig, truth, frames):
    from screwsight.cli import main
    from screwsight.groundtruth import GroundTruth, Member, Screw
    from screwsight.recording import RecordingWriter

    rec = tmp_path / "rec"
    with RecordingWriter(rec, rig) as w:
        w.write(frames[0].load_left(), frames[0].load_right(), frames[0].T_base_camera, stamp=0.0, role="teach")
        for k, f in enumerate(frames[:4]):
            w.write(f.load_left(), f.load_right(), f.T_base_camera, stamp=1.0 + k, role="pass")
        gt = GroundTruth([Screw(i, p, 0.008, member_id=1) for i, p in enumerate(truth)],
                         [Member(1, "joist", MEMBER.point - [1, 0, 0], MEMBER.point + [1, 0, 0], 0.025, 0.019)])
        w.write_ground_truth(gt)
    # corrupt one pass image: that frame is skipped, the run goes on
    lines = (rec / "frames.jsonl").read_text().splitlines()
    bad = json.loads(lines[2])
    (rec / bad["left"]).write_bytes(b"not a png")
    member = tmp_path / "member.json"
    member.write_text(json.dumps({"member": {"point": MEMBER.point.tolist(), "direction": [1, 0, 0], "width": 0.025}}))
    out = tmp_path / "out.json"
    rc = main(["run", str(rec), "--member", str(member), "--json", str(out), "--overlay-dir", str(tmp_path / "ov")])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["status"] == "ok"
    assert [s["index"] for s in d["skipped"]] == [bad["index"]]
    assert len(d["frames"]) == 3
    assert all({"u", "v", "score"} <= set(c) for f in d["frames"] for c in f["candidates"])
    assert d["screws"] and all({"position", "views", "score"} <= set(s) for s in d["screws"])
    assert d["evaluation"]["map"]["precision"] == 1.0
    # the coverage is on the member line, and every mapped screw of the truth lies inside it
    (cov,) = d["coverage"]
    p0, v = MEMBER.point, MEMBER.direction
    np.testing.assert_allclose(cov["start"], p0 + cov["from_m"] * v, atol=1e-5)
    np.testing.assert_allclose(cov["end"], p0 + cov["to_m"] * v, atol=1e-5)
    for sc in d["screws"]:
        assert cov["from_m"] - 0.005 <= (np.asarray(sc["position"]) - p0) @ v <= cov["to_m"] + 0.005
    assert len(list((tmp_path / "ov").glob("*.png"))) == 3


def test_run_without_teach_frame_is_bad_input(tmp_path, rig, frames, capsys):
    """B3: no teach frame is bad input (exit 2, naming frames.jsonl) as for locate and plan; with --member a
    pass-only recording runs."""
    from screwsight.cli import main
    from screwsight.recording import RecordingWriter

    rec = tmp_path / "rec"
    with RecordingWriter(rec, rig) as w:
        for k, f in enumerate(frames[:2]):
            w.write(f.load_left(), f.load_right(), f.T_base_camera, stamp=float(k), role="pass")
    out = tmp_path / "out.json"
    assert main(["run", str(rec), "--json", str(out)]) == 2
    assert capsys.readouterr().err == (f"screwsight run: error: {rec}/frames.jsonl: no teach frame "
                                       "(frames.jsonl has no frame with role 'teach')\n")
    assert not out.exists()
    member = tmp_path / "member.json"
    member.write_text(json.dumps({"member": {"point": MEMBER.point.tolist(), "direction": [1, 0, 0], "width": 0.025}}))
    assert main(["run", str(rec), "--member", str(member), "--json", str(out)]) == 0
    assert len(json.loads(out.read_text())["frames"]) == 2


def test_saturated_frame_is_skipped_and_not_covered(rig, frames):
    """B3: an all-white pass frame is listed in ``skipped`` and left out of the coverage; a frame with a
    saturated half is still used."""
    from screwsight.screws.mapping import MAX_SATURATED_FRAC

    white = _Frame(3, frames[3].T_base_camera, np.full_like(frames[3].load_left(), 255), frames[3].load_right())
    half = frames[4].load_left().copy()
    half[: half.shape[0] // 2] = 255
    glare = _Frame(4, frames[4].T_base_camera, half, frames[4].load_right())
    res = map_pass(frames[:3] + [white, glare] + frames[5:], rig, MEMBER)
    assert [s["index"] for s in res.skipped] == [3]
    assert res.skipped[0]["reason"].startswith("left image saturated (100 % of the pixels >= 250")
    assert 3 not in res.poses and 4 in res.poses and len(res.frames) == len(frames) - 1
    without = map_pass(frames[:3] + frames[4:], rig, MEMBER, look_back=False)
    assert res.coverage_m == without.coverage_m
    assert 0.5 < MAX_SATURATED_FRAC < 1.0


def test_run_refuses_a_located_member_without_face_width(tmp_path, rig, frames, monkeypatch):
    """The paper's locator can end on one edge (width 0): a line, but no strip to detect on: exit 3, not a run."""
    import screwsight.lgs
    from screwsight.cli import main
    from screwsight.lgs.locate import LocateResult
    from screwsight.member import MemberEstimate
    from screwsight.recording import RecordingWriter

    rec = tmp_path / "rec"
    with RecordingWriter(rec, rig) as w:
        for k, f in enumerate(frames[:3]):
            w.write(f.load_left(), f.load_right(), f.T_base_camera, stamp=float(k), role="teach" if k == 0 else "pass")
    edge = LocateResult(status="ok", frame=0, member=MemberEstimate(MEMBER.point, MEMBER.direction, 0.0),
                        method="paper")
    monkeypatch.setattr(screwsight.lgs, "locate_in_recording", lambda *a, **k: edge)
    out = tmp_path / "out.json"
    assert main(["run", str(rec), "--locate-method", "paper", "--json", str(out)]) == 3
    d = json.loads(out.read_text())
    assert d["status"] == "not_found" and "no face width" in d["reason"] and d["screws"] == []


@pytest.mark.parametrize("dz", [-0.007, 0.004])
def test_map_absorbs_locator_height_error(rig, truth, frames, dz):
    """A member line several mm too low or high (scene 4 afternoon: 7.7 mm low) still maps every screw.

    The stereo gate before the head plane is measured must reach the heads
    (8.5 mm); the measured plane then puts each screw back within 0.5 mm.
    """
    off = MemberEstimate(MEMBER.point + [0.0, 0.0, dz], MEMBER.direction, MEMBER.width_m)
    res = map_pass(frames, rig, off)
    P = np.array([s.position for s in res.screws])
    assert len(P) == len(truth)
    d = np.linalg.norm(P[:, None] - truth[None], axis=2)
    assert sorted(d.argmin(axis=1).tolist()) == [0, 1, 2]
    assert d.min(axis=1).max() < 5e-4
    # the measured plane corrects the line's height error (to the strip's 0.6 mm resolution)
    assert abs(res.tracker.plane_offset_m + dz) < 6e-4


def test_head_level_prefers_heads_below_the_face():
    """Per-track stereo heights: heads at -3 mm and the face's texture 9.5 mm above them, more of it."""
    trk = ScrewTracker(MEMBER)
    heads = [-0.0031, -0.0029, -0.0030]
    face = [0.0064, 0.0066, 0.0065, 0.0063, 0.0067]
    assert abs(trk._head_level(heads + face) - (-0.003)) < 2e-4
    assert abs(trk._head_level(face[:1] + heads) - (-0.003)) < 2e-4  # the median is already on the heads
    assert abs(trk._head_level(face) - 0.0065) < 2e-4  # one level only: it is taken


def _view(rig, T, p, *, score=0.8, right=0.8, p_stereo=None, index=0):
    """One frame's detections: a candidate at the projection of ``p`` (raw px), its ray on the nominal head plane."""
    from screwsight.screws.detect import FrameDetections, backproject_to_plane

    uv = rig.left.project((invert_transform(T) @ np.append(p, 1))[:3][None])[0]
    R = MEMBER.R_base_member()
    p_base = backproject_to_plane(rig.left, T, uv[None], MEMBER.point - 0.0095 * R[:, 2], R[:, 2])[0]
    stereo = p_stereo is not None
    c = Candidate(float(uv[0]), float(uv[1]), score, True, p_base, stereo, right if stereo else None,
                  "dark_ground", False, p_stereo)
    return FrameDetections(index, "ours", [c])


def _up(x):
    R = look_at_rotation(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    return make_transform(R, np.array([x, 0.0, 1.2]))


@pytest.mark.parametrize("score, right, dh, mapped", [
    (0.8, 0.8, 0.0, True),       # a pass-end screw: both images agree, on the head plane
    (0.8, 0.8, 0.0095, False),   # on the member face (its texture), 9.5 mm above the heads
    (0.8, 0.8, 0.004, False),    # 4 mm off: ten times the ~0.4 mm of one frame's triangulation
    (0.65, 0.8, 0.0, False),     # a weak left match
    (0.8, 0.6, 0.0, False),      # a weak right match
])
def test_single_view_needs_a_strong_stereo_match_on_the_head_plane(rig, score, right, dh, mapped):
    trk = ScrewTracker(MEMBER)
    T = _up(0.0)
    p = screw_positions_along(MEMBER, [0.15])[0]  # near the image's end: expected in this one frame only
    trk.update(_view(rig, T, p, score=score, right=right, p_stereo=p - dh * MEMBER.R_base_member()[:, 2]), rig.left, T)
    out = trk.screws()
    assert len(out) == int(mapped)
    if mapped:
        assert out[0].evidence == "stereo, one view" and out[0].views == 1
        assert np.linalg.norm(out[0].position - p) < 1e-6


def test_single_view_of_a_screw_expected_in_many_images_is_not_mapped(rig):
    """Seen once out of four images that should see it: a glint, even with a good stereo match."""
    trk = ScrewTracker(MEMBER)
    p = screw_positions_along(MEMBER, [0.0])[0]
    for k, x in enumerate([0.0, 0.033, 0.066, 0.1]):
        T = _up(x)
        fd = _view(rig, T, p, p_stereo=p, index=k)
        if k:
            fd.candidates = []
        trk.update(fd, rig.left, T)
    assert trk.screws() == []
    assert trk.screws(all_tracks=True)[0].expected == 4


@pytest.mark.parametrize("travel_m, dz, mapped", [
    (0.020, 0.0, True),      # 50 images per metre at the pass start: two left views 20 mm apart
    (0.020, 0.0095, False),  # the member face's texture: parallax of a point 9.5 mm higher
    (0.015, 0.0, False),     # too short a baseline to tell the two apart (< min_mono_travel_m)
])
def test_two_left_views_short_travel(rig, travel_m, dz, mapped):
    trk = ScrewTracker(MEMBER)
    p = screw_positions_along(MEMBER, [-0.15])[0] + dz * MEMBER.R_base_member()[:, 2]
    for k, x in enumerate([0.0, travel_m]):
        T = _up(x)
        trk.update(_view(rig, T, p, score=0.75, index=k), rig.left, T)
    out = trk.screws()
    assert len(out) == int(mapped)
    if mapped:
        assert out[0].evidence == "motion" and out[0].views == 2
        assert np.linalg.norm(out[0].position - p) < 1e-4


class _MissesFirstFrames(ScrewDetector):
    """Our detector, but its seeds miss screw ``s`` in the first ``n`` frames (found only where predicted)."""

    def __init__(self, p, n):
        super().__init__()
        self.p, self.n = p, n

    def detect(self, *args, index=-1, predicted_base=None, **kw):
        fd = super().detect(*args, index=index, predicted_base=predicted_base, **kw)
        pred = np.zeros((0, 3)) if predicted_base is None else np.asarray(predicted_base).reshape(-1, 3)
        if index < self.n and not (len(pred) and np.min(np.linalg.norm(pred - self.p, axis=1)) < 0.005):
            fd.candidates = [c for c in fd.candidates if np.linalg.norm(c.p_base - self.p) > 0.005]
        return fd


def test_look_back_finds_the_views_before_the_first_detection(rig, truth, frames):
    full = map_pass(frames, rig, MEMBER)
    v_full = min(full.screws, key=lambda s: np.linalg.norm(s.position - truth[0])).views
    det = _MissesFirstFrames(truth[0], 3)
    without = map_pass(frames, rig, MEMBER, detector=det, look_back=False)
    with_lb = map_pass(frames, rig, MEMBER, detector=_MissesFirstFrames(truth[0], 3))
    near = [min(r.screws, key=lambda s: np.linalg.norm(s.position - truth[0])) for r in (without, with_lb)]
    assert near[0].views == v_full - 3
    assert near[1].views == v_full and near[1].stereo_views > near[0].stereo_views
    assert np.linalg.norm(near[1].position - truth[0]) < 5e-4
    # the views found are in their frames' detections (the per-image protocol scores them)
    assert sum(len(f.candidates) for f in with_lb.frames[:3]) == sum(len(f.candidates) for f in full.frames[:3])


def _footprints(rig, T):
    """Along-member positions of MEMBER's head line seen whole in the left / right image of pose T."""
    from screwsight.evaluate.metrics import project_screws
    from screwsight.transforms import invert_transform

    xs = np.linspace(-0.6, 0.6, 2401)
    pts = screw_positions_along(MEMBER, xs)
    inl = project_screws(pts, np.full(len(xs), 0.008), rig.left, T)[2]
    inr = project_screws(pts, np.full(len(xs), 0.008), rig.right, T @ invert_transform(rig.T_right_left))[2]
    return xs, inl, inr


def test_recall_is_over_the_pass_coverage_with_the_strict_figure_beside(rig):
    """In scope: whole head in >= 1 left image and >= 2 images in all; >= 1 left image reported beside."""
    from screwsight.groundtruth import GroundTruth, Member, Screw
    from screwsight.screws.fusion import MappedScrew
    from screwsight.screws.mapping import PassResult, evaluate_pass

    poses = {0: _up(0.0)}
    xs, inl, inr = _footprints(rig, poses[0])
    both, left_only, right_only = np.flatnonzero(inl & inr), np.flatnonzero(inl & ~inr), np.flatnonzero(~inl & inr)
    assert len(both) and len(left_only) and len(right_only)  # the baseline shifts the two footprints
    pick = [xs[both[len(both) // 2]], xs[left_only[len(left_only) // 2]], xs[right_only[len(right_only) // 2]], 0.6]
    pos = screw_positions_along(MEMBER, pick)
    gt = GroundTruth([Screw(i, p, 0.008, member_id=1) for i, p in enumerate(pos)],
                     [Member(1, "joist", MEMBER.point - [1, 0, 0], MEMBER.point + [1, 0, 0], 0.025, 0.019)])

    def evaluate(mapped, poses):
        ms = [MappedScrew(0, p, 1, 1, 1, 0.8, 0.8, np.array([0.0, 0, 1]), np.eye(4)) for p in mapped]
        res = PassResult("ours", MEMBER, poses=poses, screws=ms, stereo_frames=set(poses))
        return evaluate_pass(res, gt, rig, member_id=1)["map"]

    m = evaluate(pos[:1], poses)
    # only the stereo one is mappable; the left-only and the right-only ones are in one image each
    assert (m["true_screws"], m["matched"], m["screws_in_one_image_only"]) == (1, 1, 2)
    assert m["recall"] == 1.0 and m["precision"] == 1.0
    assert m["in_one_left_image"] == {"true_screws": 2, "matched": 1, "recall": 0.5}
    # a second frame 2 cm toward the left-only screw gives it a second left view: now in scope, and missed
    poses[1] = _up(0.02 * np.sign(pick[1]))
    assert _footprints(rig, poses[1])[1][left_only[len(left_only) // 2]]
    m = evaluate(pos[:1], poses)
    assert (m["true_screws"], m["matched"]) == (2, 1) and m["recall"] == 0.5


def test_pass_coverage_ends_where_a_head_leaves_the_images(rig):
    """Coverage of one stereo frame = the two footprints' overlap; of two left-only frames = theirs."""
    from screwsight.screws.mapping import pass_coverage

    T0, T1 = _up(0.0), _up(0.1)
    heads = MemberEstimate(screw_positions_along(MEMBER, [0.0])[0], MEMBER.direction, MEMBER.width_m)
    xs, inl, inr = _footprints(rig, T0)
    step = xs[1] - xs[0]
    (a, b), = pass_coverage({0: T0}, {0}, rig, heads, 0.008, step_m=0.0005)
    both = xs[inl & inr]
    # the two samplings differ in phase: ends agree to one step of either
    assert abs(a - both.min()) <= step + 5e-4 and abs(b - both.max()) <= step + 5e-4
    (a, b), = pass_coverage({0: T0, 1: T1}, set(), rig, heads, 0.008, step_m=0.0005)
    x1, inl1, _ = _footprints(rig, T1)
    two_left = xs[inl & inl1]
    assert abs(a - two_left.min()) <= step + 5e-4 and abs(b - two_left.max()) <= step + 5e-4
    # the union of stereo frames 0.1 m apart is one interval from frame 0's overlap start to frame 1's end
    (a, b), = pass_coverage({0: T0, 1: T1}, {0, 1}, rig, heads, 0.008, step_m=0.0005)
    assert a == pytest.approx(min(both.min(), two_left.min()), abs=step + 5e-4)
    assert pass_coverage({}, set(), rig, heads, 0.008) == []


def _right_view(rig, T_base_right, p, *, score=0.75, offset_px=0.0, index=0):
    """Another frame's right image detected alone: a candidate at the projection of ``p`` (raw right px)."""
    from screwsight.screws.detect import FrameDetections

    uv = rig.right.project((invert_transform(T_base_right) @ np.append(p, 1))[:3][None])[0] + [offset_px, 0.0]
    c = Candidate(float(uv[0]), float(uv[1]), score, True, p.copy(), False, None, "dark_ground", True, None)
    return FrameDetections(index, "ours", [c])


@pytest.mark.parametrize("left, right, dh, offset_px, mapped", [
    (0.65, 0.8, 0.0, None, False),    # weak left match, no other image: stays out (the one-view rule)
    (0.65, 0.8, 0.0, 0.3, True),      # ... found by the right image of the frame before, where predicted
    (0.65, 0.8, 0.0, 5.0, False),     # ... a candidate 5 px (3 mm) off the prediction is another point
    (0.65, 0.6, 0.0, 0.3, False),     # the frame's own pair must still agree (right NCC >= 0.7)
    (0.65, 0.8, 0.0095, 0.3, False),  # on the member face: the height gate still applies
    # A weak right match (the right check scores only the cross; scene 12's pass-end head, 10/m:
    # left 0.89, right 0.68), a strong left one: the same rule, another right image stands in for it.
    (0.89, 0.68, 0.0, None, False),
    (0.89, 0.68, 0.0, 0.3, True),
    (0.89, 0.68, 0.0, 5.0, False),
    (0.89, 0.68, 0.0095, 0.3, False),
])
def test_single_view_with_a_weak_match_needs_another_right_image(rig, left, right, dh, offset_px, mapped):
    """A pass-end head: the left camera sees it in the last frame only, the right one (120 mm ahead) before.

    One of the pair's matches weak (left < 0.7 or right < 0.7): another frame's right image must find
    it where the pair placed it; both weak: out.
    """
    trk = ScrewTracker(MEMBER)
    p = screw_positions_along(MEMBER, [0.15])[0]
    n = MEMBER.R_base_member()[:, 2]
    T = _up(0.0)
    trk.update(_view(rig, T, p, score=left, right=right, p_stereo=p - dh * n, index=1), rig.left, T)
    T_prev = _up(-0.1)
    T_base_right = T_prev @ invert_transform(rig.T_right_left)
    targets = trk.right_view_targets(0, rig.right, T_base_right)
    # the head is in the previous frame's right image: searched there when exactly one side is weak
    assert len(targets) == int((left < trk.single_min_ncc) + (right < trk.single_min_right_ncc) == 1)
    assert trk.right_view_targets(1, rig.right, T @ invert_transform(rig.T_right_left)) == []  # not its own frame
    if offset_px is not None and targets:
        trk.add_right_views(_right_view(rig, T_base_right, p, offset_px=offset_px, index=0), rig.right,
                            T_base_right, targets)
    out = trk.screws()
    assert len(out) == int(mapped)
    if mapped:
        assert out[0].evidence == "stereo, one view" and out[0].views == 1
        assert np.linalg.norm(out[0].position - p) < 1e-6


class _SeedsMiss(ScrewDetector):
    """Our detector, but its seeds never find the head at ``p`` in the left images (found only where predicted)."""

    def __init__(self, rig, p, also_right=False):
        super().__init__()
        self.left_camera, self.p, self.also_right = rig.left, p, also_right

    def detect(self, gray, camera, *args, predicted_base=None, **kw):
        fd = super().detect(gray, camera, *args, predicted_base=predicted_base, **kw)
        pred = np.zeros((0, 3)) if predicted_base is None else np.asarray(predicted_base).reshape(-1, 3)
        if (camera is self.left_camera or self.also_right) and not (
                len(pred) and np.min(np.linalg.norm(pred - self.p, axis=1)) < 0.005):
            fd.candidates = [c for c in fd.candidates if np.linalg.norm(c.p_base - self.p) > 0.01]
        return fd


@pytest.mark.parametrize("also_right, mapped", [(False, True), (True, False)])
def test_pass_end_head_missed_by_the_left_seeds_is_seeded_from_the_right_images(rig, also_right, mapped):
    """A head whole in the last left image only, which the left seeds miss: the right images before find it."""
    R = look_at_rotation(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    s_end = 0.15  # whole in the left image of the last frame (x = 0) only; in the right one of x = -0.1 too
    heads = screw_positions_along(MEMBER, [-0.15, -0.1, -0.05, 0.0, s_end])
    screws = [SyntheticScrew(p, cross_angle_rad=0.4 * i) for i, p in enumerate(heads)]
    frames = []
    for k, x in enumerate([-0.2, -0.1, 0.0]):  # 10 images per metre
        T = make_transform(R, np.array([x, 0.0, 1.2]))
        frames.append(_Frame(k, T, render_member_view(rig.left, T, MEMBER, screws, seed=k),
                             render_member_view(rig.right, T @ invert_transform(rig.T_right_left), MEMBER, screws,
                                                seed=50 + k)))
    in_left = views_of_points(heads[-1:], np.array([0.008]), {f.index: f.T_base_camera for f in frames}, set(), rig)[0]
    assert in_left[0] == 1
    plain = map_pass(frames, rig, MEMBER)
    assert np.min(np.linalg.norm([s.position for s in plain.screws] - heads[-1], axis=1)) < 5e-4  # found by seeds
    res = map_pass(frames, rig, MEMBER, detector=_SeedsMiss(rig, heads[-1], also_right))
    d = [np.linalg.norm(s.position - heads[-1]) for s in res.screws]
    assert (min(d, default=1.0) < 5e-4) == mapped
    if mapped:
        s = res.screws[int(np.argmin(d))]
        assert s.views == 1 and s.evidence == "stereo, one view"


@pytest.mark.parametrize("n_heads, n_face", [(9, 9), (10, 9), (9, 10), (4, 12), (12, 0), (3, 2)])
def test_head_level_is_the_heads_whatever_the_split_with_the_face(n_heads, n_face):
    """Heads 3.3 mm below the nominal plane, the face's texture one board thickness above them.

    An even split once put the plain median in the gap between the levels (scene 5 night 10/m).
    """
    trk = ScrewTracker(MEMBER)
    rng = np.random.default_rng(n_heads * 31 + n_face)
    heads = -0.0033 + rng.normal(0.0, 2e-4, n_heads)
    face = heads.mean() + trk.board_thickness_m + rng.normal(0.0, 3e-4, n_face)
    level = trk._head_level(list(np.concatenate([heads, face])))
    # the stereo scatter of one head's height is ~0.4 mm; the median of >= 3 heads is well inside 0.5 mm
    assert abs(level - (-0.0033)) < 5e-4


@pytest.mark.parametrize("level_m, running, gate", [
    (0.003, 0.003, None),       # may be the face, the heads 6.5 mm below (inside the initial gate)
    (-0.004, -0.004, -0.004),
    (0.007, None, None),        # above half a board: not even the running plane
    (0.0008, 0.0008, 0.0008),   # below 9.5 - 8.5 = 1 mm: were it the face, the heads would be out of the gate
    (0.0012, 0.0012, None),
])
def test_running_plane_above_half_a_board_is_not_trusted(rig, level_m, running, gate):
    """A level > board/2 above the nominal plane may be the face's texture: the detector keeps its wide gate.

    So does a level >= 1 mm up (``gate_plane_offset``): were it the face, the heads a board below it would
    still be inside the initial 8.5 mm gate, and the narrow gate around the face would reject them.
    """
    trk = ScrewTracker(MEMBER)
    z = MEMBER.R_base_member()[:, 2]
    heads = screw_positions_along(MEMBER, [-0.05, 0.0, 0.05])
    for k, x in enumerate([0.0, 0.02]):
        T = _up(x)
        fds = [_view(rig, T, p, p_stereo=p + level_m * z, index=k) for p in heads]
        fd = fds[0]
        fd.candidates = [c for f in fds for c in f.candidates]
        trk.update(fd, rig.left, T)
    for got, want in ((trk.running_plane_offset(), running), (trk.gate_plane_offset(), gate)):
        assert got is None if want is None else got == pytest.approx(want, abs=1e-6)


def test_running_plane_follows_each_new_view(rig):
    """Asked between frames (the detector's gate, the predictions), the plane is that of every view so far."""
    z = MEMBER.R_base_member()[:, 2]
    heads = screw_positions_along(MEMBER, [-0.05, 0.0, 0.05])
    levels = [0.003, 0.003, -0.004, -0.004, -0.004]
    trk = ScrewTracker(MEMBER)
    for k, level in enumerate(levels):
        T = _up(0.01 * k)
        fds = [_view(rig, T, p, p_stereo=p + level * z, index=k) for p in heads]
        fd = fds[0]
        fd.candidates = [c for f in fds for c in f.candidates]
        trk.update(fd, rig.left, T)
        got = trk.running_plane_offset()
        if k == 0:
            assert got is None  # one view per track
        else:
            # each track's median over its views so far: the levels' median
            assert got == pytest.approx(float(np.median(levels[: k + 1])), abs=1e-6)


class _CountingFrame(_Frame):
    """A frame that counts its image reads (a recording decodes a PNG per read)."""

    def __init__(self, f):
        super().__init__(f.index, f.T_base_camera, f._L, f._R)
        self.reads = 0

    def load_left(self):
        self.reads += 1
        return super().load_left()

    def load_right(self):
        self.reads += 1
        return super().load_right()


def test_the_sweeps_reuse_the_images_the_pass_read(rig, frames, monkeypatch):
    import screwsight.screws.mapping as mapping

    kept = [_CountingFrame(f) for f in frames]
    res = map_pass(kept, rig, MEMBER)
    assert [f.reads for f in kept] == [2] * len(kept)  # each image read once: left and right
    # Past the memory budget the sweeps read the frames again, to the same map.
    monkeypatch.setattr(mapping, "_KEEP_IMAGES_BYTES", 0)
    again = [_CountingFrame(f) for f in frames]
    res0 = map_pass(again, rig, MEMBER)
    assert sum(f.reads for f in again) > 2 * len(again)
    assert np.array_equal([s.position for s in res.screws], [s.position for s in res0.screws])


def test_head_level_is_the_densest_level_not_a_median_through_stray_tracks():
    """Heads near -5 mm, two stray tracks between the levels, more face tracks near +4.5 (scene 4 night, arm).

    The lower median landed on a stray track (-0.6 mm: every head and face track rejected).
    """
    trk = ScrewTracker(MEMBER)
    heads = [-0.00535, -0.00509, -0.00507, -0.00506, -0.00497, -0.00495, -0.00485, -0.00475]
    strays = [-0.00123, 0.00004]
    face = [0.00376, 0.00392, 0.00413, 0.00459, 0.00465, 0.00465, 0.00475, 0.00498, 0.00498]
    assert abs(trk._head_level(heads + strays + face) - float(np.median(heads))) < 1e-6
    assert abs(trk._head_level(strays + face) - float(np.median(face))) < 1e-6  # no heads: the face's level


class _GatedPoints(ScrewDetector):
    """A detector that sees given 3D points and applies the real detector's stereo gate to them.

    Heads ``heads`` (only ``early_head`` in frames 0 and 1: weak matches there) and member-face texture
    points ``face``; each point whole in the left image is a candidate; one the right image sees is kept only
    if its height lies in the gate ``detect`` was given (the wide 8.5 mm one around the nominal plane without
    a plane, else 5 mm below and half a board above it), as ``ScrewDetector`` does; one the right image does
    not see is a left-only candidate.
    """

    def __init__(self, rig, heads, face, early_head):
        super().__init__()
        self.rig, self.heads, self.face, self.early_head = rig, heads, face, early_head
        self.gates: list[float | None] = []

    def detect(self, gray, camera, T, member, right_gray=None, rig=None, predicted_base=None,
               plane_offset_m=None, index=0):
        from screwsight.screws.detect import FrameDetections, backproject_to_plane

        fd = FrameDetections(index, "ours")
        if camera is not self.rig.left:
            return fd  # the sweeps' right-image detections: none here
        self.gates.append(plane_offset_m)
        R = MEMBER.R_base_member()
        origin = MEMBER.point - 0.0095 * R[:, 2]
        pts = list(self.face) + ([self.heads[self.early_head]] if index < 2 else list(self.heads))
        T_br = T @ invert_transform(self.rig.T_right_left)
        for p in pts:
            uv = camera.project((invert_transform(T) @ np.append(p, 1))[:3][None])[0]
            uvr = self.rig.right.project((invert_transform(T_br) @ np.append(p, 1))[:3][None])[0]
            if not (10 <= uv[0] <= camera.width - 10 and 10 <= uv[1] <= camera.height - 10):
                continue
            seen_right = right_gray is not None and 10 <= uvr[0] <= camera.width - 10
            p_base = backproject_to_plane(camera, T, uv[None], origin, R[:, 2])[0]
            if seen_right:
                dh = float((p - origin) @ R[:, 2]) - (plane_offset_m or 0.0)
                gate = 0.0085 if plane_offset_m is None else 0.005
                top = gate if plane_offset_m is None else min(gate, 0.00475)
                if not -gate <= dh <= top:
                    continue  # seen in the right image off the gate: not a head on the plane
            fd.candidates.append(Candidate(float(uv[0]), float(uv[1]), 0.75, True, p_base, seen_right,
                                           0.8 if seen_right else None, "dark_ground", False,
                                           p if seen_right else None))
        return fd


def test_a_level_that_may_be_the_face_keeps_the_wide_gate_until_the_heads_are_found(rig):
    """The arm's flight of scene 4 at night, 10/m, the locator 4.8 mm high: heads at -4.8 mm, the face at +4.7.

    After frame 1 the tracks were one head and two face points: the level +4.7 mm (below the half-board veto)
    narrowed the gate onto the face, no head was confirmed again and the map was the face's texture. The
    level may be the face's with the heads a board below inside the initial gate: the gate stays wide.
    """
    z = MEMBER.R_base_member()[:, 2]
    heads = screw_positions_along(MEMBER, np.arange(-0.33, 0.34, 0.11)) - 0.0048 * z
    face = [MEMBER.point + [s, y, 0.0] - 0.0048 * z for s, y in [(-0.25, 0.006), (-0.17, -0.007)]]
    det = _GatedPoints(rig, heads, face, early_head=1)
    blank = np.zeros((rig.left.height, rig.left.width), np.uint8)
    frames = [_Frame(k, _up(x), blank, blank) for k, x in enumerate(np.arange(-0.3, 0.301, 0.1))]
    res = map_pass(frames, rig, MEMBER, detector=det)
    P = np.array([s.position for s in res.screws]).reshape(-1, 3)
    d = np.linalg.norm(P[:, None] - heads[None], axis=2)
    assert len(P) and d.min(axis=1).max() < 1e-4  # heads only: no face point
    # every head found in two frames, once (the first is in view of frames 0 and 1 only, missed there)
    assert sorted(d.argmin(axis=1).tolist()) == list(range(1, len(heads)))
    assert det.gates[2] is None  # after frame 1 the level was +4.7 mm: the wide gate
    assert det.gates[-1] == pytest.approx(-0.0048, abs=1e-6)  # the heads found: the gate on them


def test_without_a_trusted_plane_a_track_is_predicted_from_its_own_stereo_point(rig):
    """Scene 2 at night, locator 6.3 mm high: a head seen in frame 0, predicted on the nominal plane 4 px off in frame 1."""
    trk = ScrewTracker(MEMBER)
    z = MEMBER.R_base_member()[:, 2]
    p = screw_positions_along(MEMBER, [0.15])[0] - 0.0065 * z
    T0, T1 = _up(0.0), _up(0.1)
    trk.update(_view(rig, T0, p, p_stereo=p), rig.left, T0)
    assert trk.gate_plane_offset() is None
    (q,) = trk.predicted_points(rig.left, T1)
    # where the head's ray from frame 1 meets the nominal plane (the detector's strip)
    c = T1[:3, 3]
    origin = MEMBER.point - 0.0095 * z
    want = c + ((origin - c) @ z) / ((p - c) @ z) * (p - c)
    assert np.linalg.norm(q - want) < 1e-6
    uv = rig.left.project((invert_transform(T1) @ np.append(q, 1))[:3][None])[0]
    uv_true = rig.left.project((invert_transform(T1) @ np.append(p, 1))[:3][None])[0]
    assert np.hypot(*(uv - uv_true)) < 0.01


def _weak(rig, T, p, *, score, index):
    """A frame whose only match of ``p`` is left-only and below the detector's left-only threshold (rejected)."""
    fd = _view(rig, T, p, score=score, index=index)
    fd.outside, fd.candidates = fd.candidates, []
    return fd


@pytest.mark.parametrize("scores, weak, dz, mapped", [
    ((0.77, 0.65), (False, True), 0.0, True),     # scene 4 at night: 0.777, then 0.663 at the image border
    ((0.67, 0.65), (True, True), 0.0, True),      # scene 7 at night: 0.674 and 0.652, both below 0.68
    ((0.77, 0.65), (False, True), 0.0095, False),  # the member face's texture: its parallax puts it 9.5 mm up
    ((0.77, 0.55), (False, True), 0.0, False),    # below the detector's threshold: no view
])
def test_left_only_match_below_the_left_only_threshold_is_a_weak_view(rig, scores, weak, dz, mapped):
    """A pass-start head that only the left camera sees: a rejected left-only match still counts as a view.

    The motion parallax, not the NCC, tells a head from the face's texture
    there; the weak match is not a detection (the frame's candidates stay as
    the detector left them).
    """
    trk = ScrewTracker(MEMBER)
    p = screw_positions_along(MEMBER, [-0.15])[0] + dz * MEMBER.R_base_member()[:, 2]
    frames = []
    for k, (x, sc, w) in enumerate(zip([0.0, 0.033], scores, weak)):
        T = _up(x)
        fd = _weak(rig, T, p, score=sc, index=k) if w else _view(rig, T, p, score=sc, index=k)
        trk.update(fd, rig.left, T)
        frames.append(fd)
    out = trk.screws()
    assert len(out) == int(mapped)
    if mapped:
        assert out[0].evidence == "motion" and out[0].views == 2
        assert np.linalg.norm(out[0].position - p) < 1e-4
    assert [len(fd.candidates) for fd in frames] == [int(not w) for w in weak]


def test_a_weak_view_neither_predicts_nor_is_looked_back_for(rig):
    """Only detections start predictions and look-backs: a weak match found at a prediction would confirm itself."""
    trk = ScrewTracker(MEMBER)
    p = screw_positions_along(MEMBER, [-0.15])[0]
    T1 = _up(0.033)
    trk.update(_weak(rig, T1, p, score=0.65, index=1), rig.left, T1)
    assert len(trk.tracks) == 1 and trk.tracks[0].views == 1
    assert len(trk.predicted_points(rig.left, _up(0.066))) == 0
    assert trk.look_back_targets(0, rig.left, _up(0.0)) == []


@pytest.mark.parametrize("offset_px, right_dz, mapped", [
    (1.7, 0.0, True),       # scene 5, morning, 10/m: the left match 1.7 px off along the baseline, the right on the head
    (0.0, 0.0, True),       # the pair agrees: the one-view rule as before
    (1.7, 0.0095, False),   # the other right image found a point 9.5 mm up (the face): the rays meet off the plane
    (1.7, None, False),     # no other right image: the pair alone, off the plane
])
def test_single_view_whose_left_match_is_off_is_placed_by_its_right_views(rig, offset_px, right_dz, mapped):
    """A pass-end dark head: the left match slides onto its shadow along the baseline, the right ones do not."""
    from screwsight.screws.detect import FrameDetections, _ray_midpoints, backproject_to_plane

    trk = ScrewTracker(MEMBER)
    n = MEMBER.R_base_member()[:, 2]
    p = screw_positions_along(MEMBER, [0.15])[0]
    T = _up(0.0)
    T_r = T @ invert_transform(rig.T_right_left)
    uv = rig.left.project((invert_transform(T) @ np.append(p, 1))[:3][None])[0] + [offset_px, 0.0]
    p_base = backproject_to_plane(rig.left, T, uv[None], MEMBER.point - 0.0095 * n, n)[0]
    p_stereo = _ray_midpoints(T[:3, 3], p_base[None], T_r[:3, 3], p[None])[0]
    assert (abs(float((p_stereo - p) @ n)) > trk.single_height_gate_m) == (offset_px > 0)
    c = Candidate(float(uv[0]), float(uv[1]), 0.668, True, p_base, True, 0.81, "dark_head", False, p_stereo,
                  (T_r[:3, 3].copy(), p.copy()))
    trk.update(FrameDetections(1, "ours", [c]), rig.left, T)
    T_prev_r = _up(-0.1) @ invert_transform(rig.T_right_left)
    targets = trk.right_view_targets(0, rig.right, T_prev_r)
    assert len(targets) == 1
    if right_dz is not None:
        q = p + right_dz * n
        fd = _right_view(rig, T_prev_r, q, score=0.756, index=0)
        trk.right_view_gate_px = 50.0  # (the face point projects elsewhere: this test is about the height)
        trk.add_right_views(fd, rig.right, T_prev_r, targets)
        assert len(trk.tracks[0].right_views) == 1
    out = trk.screws()
    assert len(out) == int(mapped)
    if mapped:
        assert out[0].evidence == "stereo, one view" and out[0].views == 1
        assert np.linalg.norm(out[0].position - p) < 1e-4
