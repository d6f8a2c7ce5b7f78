"""locate_member on synthetic stereo pairs, its bad-input handling, and the
stereo-to-3D step on real images (Middlebury 2014 Motorcycle)."""

import numpy as np
import pytest

from lgs_synth import assert_face_height_found, camera_below, member, render_pair, screwed_face_view
from screwsight.camera import PinholeCamera, StereoRig
from screwsight.errors import ImageError, TransformError
from screwsight.lgs import locate_member, member_errors
from screwsight.sim.camera import bumblebee2_rig

Z_FACE = 2.0


@pytest.fixture(scope="session")
def rig():
    return bumblebee2_rig()


@pytest.fixture(scope="session")
def scene_one(rig):
    """One joist (25 mm face) with screws every 0.3 m; the camera 1 m below,
    tilted 8 deg, the member at 55 deg to the image rows."""
    m = member([-1.0, -0.3, Z_FACE], [1.0, 0.5, Z_FACE])
    d = (m.end - m.start) / np.linalg.norm(m.end - m.start)
    aim = m.start + 1.0 * np.linalg.norm(m.end - m.start) / 2 * d + np.array([0.004, -0.006, 0.0])
    T = camera_below(aim, 1.0, tilt_deg=8.0, yaw_deg=np.degrees(np.arctan2(d[1], d[0])) + 55.0, roll_axis=0.7)
    screws = [m.start + t * (m.end - m.start) - [0, 0, 0.0] for t in np.arange(0.05, 1.0, 0.14)]
    L, R = render_pair(rig, T, [(m.start, m.end, 0.025)], z_face=Z_FACE, screws=screws, seed=1)
    return L, R, T, m


@pytest.mark.slow
@pytest.mark.parametrize("horizontal", [False, True])
def test_robust_measures_the_member(rig, scene_one, horizontal):
    L, R, T, m = scene_one
    res = locate_member(L, R, rig, T, method="robust", horizontal=horizontal)
    assert res.status == "ok", res.reason
    e = member_errors(res.member, m, T, horizontal=horizontal)
    # Exact synthetic geometry; the errors left are the edges' subpixel noise
    # (0.1 px over 500 px of edge: < 0.05 deg) and the disparity's (0.05 px at
    # 59 px: 1 mm at 1 m). Tolerances: the targets for the mean.
    assert e["angle_deg"] < 0.3
    assert e["lateral_m"] < 0.003
    assert abs(e["height_m"]) < 0.003
    assert abs(res.member.width_m - 0.025) < 0.0025
    # The point is on the face (z of the face), the segment in the image.
    assert abs(res.member.point[2] - Z_FACE) < 0.003
    assert res.segment_px.shape == (2, 2) and np.all((res.segment_px >= 0) & (res.segment_px <= 640))
    js = res.to_json()
    assert js["status"] == "ok" and len(js["member"]["point"]) == 3 and js["member"]["width"] > 0
    assert js["n_points_3d"] >= 3 and "total" in js["timings_ms"]


def test_paper_method_runs_on_the_same_pair(rig, scene_one):
    L, R, T, m = scene_one
    res = locate_member(L, R, rig, T, method="paper", horizontal=True)
    assert res.status == "ok", res.reason
    e = member_errors(res.member, m, T, horizontal=True)
    # The paper's own figure is 1.9 +- 0.7 deg; on a clean synthetic pair it
    # must at least be within its worst case (2.6 deg).
    assert e["angle_deg"] < 2.6
    assert res.n_points_3d > 50  # dense stereo along the segment


def test_saturated_and_blank_frames_are_not_found(rig):
    T = camera_below([0, 0, Z_FACE], 1.0)
    for v in (255, 0):
        img = np.full((480, 640, 3), v, np.uint8)
        for method in ("robust", "paper"):
            res = locate_member(img, img, rig, T, method=method)
            assert res.status == "not_found" and "saturated or blank" in res.reason
            assert res.member is None and res.to_json()["member"] is None


def test_no_member_in_view_is_not_found(rig):
    T = camera_below([0, 0, Z_FACE], 1.0)
    L, R = render_pair(rig, T, [], z_face=Z_FACE, seed=2)
    res = locate_member(L, R, rig, T)
    assert res.status == "not_found" and res.member is None and res.reason


def test_member_seen_end_on_is_not_found(rig):
    # A 40 mm stub seen from below: a small square, no long edges.
    T = camera_below([0, 0, Z_FACE], 1.0)
    L, R = render_pair(rig, T, [([-0.02, 0.0, Z_FACE], [0.02, 0.0, Z_FACE], 0.025)], z_face=Z_FACE, seed=3)
    res = locate_member(L, R, rig, T)
    assert res.status == "not_found" and res.member is None


def test_sample_image_is_bilinear_with_nan_outside():
    """:func:`sample_image` on a linear ramp, where bilinear interpolation is
    exact: any point count (the 4096-wide fold and its remainder), any shape.
    Tolerance: cv2.remap rounds the position to 1/32 px, so the error is at
    most (|a| + |b|) / 64 grey levels for a ramp a u + b v + c."""
    from screwsight.lgs.robust import sample_image

    H, W, a, b, c = 48, 64, 0.75, -0.5, 30.0
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float32)
    img = (a * uu + b * vv + c).astype(np.float32)
    rng = np.random.default_rng(0)
    for n in (1, 7, 4096, 4097, 9000):
        P = np.stack([rng.uniform(0.5, W - 1.5, n), rng.uniform(0.5, H - 1.5, n)], axis=1)
        s = sample_image(img, P)
        assert s.shape == (n,) and s.dtype == np.float32
        assert np.max(np.abs(s - (a * P[:, 0] + b * P[:, 1] + c))) <= (abs(a) + abs(b)) / 64 + 1e-4
    P = rng.uniform(0.5, 40.0, (3, 5, 2))
    assert sample_image(img, P).shape == (3, 5)
    out = np.array([[-2.0, 10.0], [W + 1.0, 10.0], [10.0, -2.0], [10.0, H + 1.0]])
    assert np.all(np.isnan(sample_image(img, out)))
    assert sample_image(img, np.zeros((0, 2))).shape == (0,)


def _edge_samples(p, d, s, off, rng, noise_px=0.05):
    """Subpixel samples of a straight edge through ``p`` along unit ``d``:
    positions ``s`` along it, extra normal offsets ``off`` (outliers)."""
    n = np.array([-d[1], d[0]])
    return p + s[:, None] * d + (off + rng.normal(0.0, noise_px, len(s)))[:, None] * n


def test_edge_line_fits_batched_equal_one_at_a_time_and_recover_the_line():
    """Three edges fitted at once give each edge's own fit, and each fit is
    the true line: 0.05 px noise over 100+ samples leaves < 0.02 px and
    < 0.05 deg; samples 4 px off (a screw head) are dropped; of two runs
    split by a 120 px gap (> the 40 px merge gap) the longer is the extent."""
    from screwsight.lgs.robust import EdgeLine, RobustParams, _fit_edge_lines

    rng = np.random.default_rng(1)
    prm = RobustParams()
    step = 4.0
    truth, pts, gid = [], [], []
    for k, (ang, run2) in enumerate(((0.3, False), (1.2, True), (2.5, False))):
        d = np.array([np.cos(ang), np.sin(ang)])
        p = np.array([300.0, 200.0]) + 40.0 * k
        s = np.arange(-200.0, 200.0, step)
        if run2:  # a short second run beyond a 120 px gap
            s = np.concatenate([s, np.arange(320.0, 360.0, step)])
        off = np.zeros(len(s))
        off[::9] = 4.0  # outliers
        pts.append(_edge_samples(p, d, s, off, rng))
        gid.append(np.full(len(s), k))
        truth.append((p, d))
    pts, gid = np.concatenate(pts), np.concatenate(gid)
    g0 = rng.uniform(5.0, 10.0, len(pts))
    seeds = [EdgeLine(p, d, np.array([-d[1], d[0]]), -200.0, 200.0, 400.0, 8.0) for p, d in truth]
    batched = _fit_edge_lines(seeds, prm, pts, g0, gid, step)
    for k, (e, (p, d)) in enumerate(zip(batched, truth)):
        m = gid == k
        one = _fit_edge_lines([seeds[k]], prm, pts[m], g0[m], np.zeros(m.sum(), dtype=np.intp), step)[0]
        for attr in ("p", "d", "n"):
            assert np.allclose(getattr(e, attr), getattr(one, attr), atol=1e-9)
        assert abs(e.s0 - one.s0) < 1e-9 and abs(e.s1 - one.s1) < 1e-9 and abs(e.residual_px - one.residual_px) < 1e-9
        assert np.degrees(np.arccos(min(1.0, abs(e.d @ d)))) < 0.05
        assert abs((e.p - p) @ e.n) < 0.02
        assert e.residual_px < 0.1  # the outliers are out
        assert abs(e.length - 396.0) < 8.0  # the main run only
        assert e.n @ seeds[k].n > 0 and e.d @ seeds[k].d > 0


def test_find_pairs_takes_faces_not_unrelated_edges():
    """Two parallel edges of opposite polarity 12 px apart are one face (its
    width and centre line measured); the same with the same polarity, or
    with a third long edge between them, or not overlapping, is not."""
    from screwsight.lgs.robust import EdgeLine, find_pairs

    d = np.array([np.cos(0.4), np.sin(0.4)])
    n = np.array([-d[1], d[0]])
    c = np.array([320.0, 240.0])

    def edge(off, sign, s0=-150.0, s1=150.0):
        return EdgeLine(c + off * n, d, sign * n, s0, s1, s1 - s0, 10.0, 0.1)

    face = [edge(-6.0, 1.0), edge(6.0, -1.0)]  # bright face: normals point inwards
    (pr,) = find_pairs(face)
    assert abs(pr.width_px - 12.0) < 1e-9 and abs((pr.centre_p - c) @ n) < 1e-9
    assert abs(pr.overlap[1] - pr.overlap[0] - 300.0) < 1e-6 and pr.distance_to(c) < 1e-9
    assert find_pairs([edge(-6.0, 1.0), edge(6.0, 1.0)]) == []  # same polarity
    # Two long edges between them: two members, not one face; one (a double
    # joist's seam) is allowed.
    assert all(abs(p.width_px - 12.0) > 1.0 for p in find_pairs(face + [edge(-1.0, 1.0), edge(1.0, -1.0)]))
    assert any(abs(p.width_px - 12.0) < 1e-9 for p in find_pairs(face + [edge(0.0, 1.0)]))
    assert find_pairs([edge(-6.0, 1.0, -150.0, -50.0), edge(6.0, -1.0, 50.0, 150.0)]) == []  # no overlap


def test_find_edges_near_keeps_exactly_the_edges_near_the_centre():
    """``near`` drops the seeds whose line misses the circle; with fewer
    distinct lines than ``max_seeds`` the edges it keeps are those of the
    full search (same seeds, same refinement)."""
    import cv2

    from screwsight.lgs.robust import RobustParams, find_edges

    # Five bright 12 px bars at 30 deg, 110 px apart, on a noisy grey ground.
    rng = np.random.default_rng(2)
    img = (60.0 + rng.normal(0.0, 2.0, (480, 640))).astype(np.float32)
    d, n = np.array([np.cos(0.52), np.sin(0.52)]), np.array([-np.sin(0.52), np.cos(0.52)])
    for off in (-220.0, -110.0, 0.0, 110.0, 220.0):
        c = np.array([320.0, 240.0]) + off * n
        quad = np.array([c - 800 * d - 6 * n, c + 800 * d - 6 * n, c + 800 * d + 6 * n, c - 800 * d + 6 * n])
        cv2.fillPoly(img, [np.round(quad).astype(np.int32)], 160.0)
    gl = np.clip(cv2.GaussianBlur(img, (0, 0), 1.0), 0, 255).astype(np.uint8)
    prm = RobustParams()
    full = find_edges(gl, prm)
    c, rad = np.array([319.5, 239.5]), 150.0
    near = find_edges(gl, prm, near=(c, rad))
    assert 0 < len(near) < len(full)
    key = lambda e: (round(float(e.p[0]), 9), round(float(e.p[1]), 9))  # noqa: E731
    assert {key(e) for e in near} <= {key(e) for e in full}
    # Every full-search edge well inside the circle is kept (the seed is
    # within search_px of its refined line).
    inner = {key(e) for e in full if abs(e.offset(c[None])[0]) < rad - prm.search_px - 1.0}
    assert inner <= {key(e) for e in near}


@pytest.mark.slow
def test_two_members_equally_near_the_centre_are_ambiguous(rig):
    # Two parallel joists 0.15 m apart, the camera aimed exactly between them.
    T = camera_below([0, 0, Z_FACE], 1.0, yaw_deg=60.0)
    ms = [([-1, -0.075, Z_FACE], [1, -0.075, Z_FACE], 0.025), ([-1, 0.075, Z_FACE], [1, 0.075, Z_FACE], 0.025)]
    L, R = render_pair(rig, T, ms, z_face=Z_FACE, seed=4)
    res = locate_member(L, R, rig, T)
    assert res.status == "not_found" and res.ambiguous and "two members" in res.reason and res.member is None
    # the result file keeps the spec's two statuses and states the ambiguity beside them
    out = res.to_json()
    assert out["status"] == "not_found" and out["ambiguous"] is True and out["member"] is None


def test_bad_input_raises_named_errors(rig, scene_one):
    L, R, T, _ = scene_one
    with pytest.raises(ImageError, match="left image"):
        locate_member(L[:100], R, rig, T)
    with pytest.raises(ImageError, match="dtype"):
        locate_member(L.astype(np.float32), R, rig, T)
    bad = T.copy()
    bad[0, 0] = 2.0
    with pytest.raises(TransformError, match="T_base_camera"):
        locate_member(L, R, rig, bad)


def _middlebury():
    skdata = pytest.importorskip("skimage.data")
    try:
        left, right, disp = skdata.stereo_motorcycle()
    except Exception as exc:  # pragma: no cover - the data ships in the wheel
        pytest.skip(f"Middlebury Motorcycle not available offline: {exc}")
    # Calibration from the function's docstring (images down-sampled by 4).
    f, cx, cy, doffs, B = 994.978, 311.193, 254.877, 31.086, 0.193001
    H, W = disp.shape
    K = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
    Kr = K.copy()
    Kr[0, 2] += doffs  # the right image's principal point is doffs further right
    lc = PinholeCamera(W, H, K, np.zeros(5), P=np.hstack([K, np.zeros((3, 1))]), name="left")
    rc = PinholeCamera(W, H, Kr, np.zeros(5), P=np.hstack([Kr, [[-f * B], [0.0], [0.0]]]), name="right")
    T = np.eye(4)
    T[0, 3] = -B
    return left, right, disp, StereoRig(lc, rc, T), f, B, doffs


def test_stereo_depth_on_middlebury_motorcycle():
    """Depth along strong straight edges against the ground truth.

    The pair is already rectified; the rig carries its calibration, the
    right camera's principal point ``doffs`` px further right, so
    ``StereoRig.points_from_disparity`` turns our image disparity d into
    ``Z = f B / (d + doffs)``. The edges are matched by the locator's band
    matcher (:func:`screwsight.lgs.robust.match_band`) on a band across each
    edge.

    Tolerance: the matcher's subpixel accuracy on real edges is about 0.2 px
    (noise and the 4x down-sampling's blur); the ground truth is exact to
    about 0.05 px at this scale but, AT an object's edge, is either the
    foreground's or the background's value, which we test against with the
    3x3 median. So: median |d - d_gt| <= 0.4 px, and the depth error within
    ``Z^2 / (f B) * 0.4 px`` (about 11 mm at the 2.3 m of the motorcycle).
    """
    import cv2

    from screwsight.lgs.robust import RobustParams, _gradients, find_edges, match_band, refine_edge

    left, right, disp, rig, f, B, doffs = _middlebury()
    gl, gr = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
    # Shorter edges than a member's (the motorcycle has few long straight ones).
    prm = RobustParams(chunk_px=20.0, min_edge_px=40.0, hough_votes=40, max_seeds=80)
    fl, _, _ = _gradients(gl, prm.blur_sigma_px)
    fr, gxr, gyr = _gradients(gr, prm.blur_sigma_px)
    est, gt, z_est, z_gt = [], [], [], []
    fl_, gxl, gyl = _gradients(gl, prm.blur_sigma_px)
    for e in find_edges(gl, prm):
        if abs(e.d[1]) < 0.5:  # within 30 deg of the rows: aperture
            continue
        e = refine_edge(e, gxl, gyl, prm, (e.s0, e.s1))  # full-density pass, as the locator does
        if e is None:
            continue
        bm = match_band(fl, fr, gxr, gyr, e.p, e.d, (e.s0, e.s1), 3.0, prm, (5.0, 80.0))
        for (u, v), d in zip(bm.uv, bm.disparity):
            if not np.isfinite(d):
                continue
            win = disp[int(round(v)) - 1:int(round(v)) + 2, int(round(u)) - 1:int(round(u)) + 2]
            win = win[np.isfinite(win)]
            if len(win) < 5:
                continue
            g = float(np.median(win))
            est.append(d)
            gt.append(g)
            z_est.append(rig.points_from_disparity([u], [v], [d])[0, 2])
            z_gt.append(rig.points_from_disparity([u], [v], [g])[0, 2])
    est, gt, z_est, z_gt = map(np.asarray, (est, gt, z_est, z_gt))
    assert len(est) >= 8, "too few matched edge samples"
    # The rig's maths: Z = f B / (d + doffs), exactly.
    assert np.allclose(z_gt, f * B / (gt + doffs), rtol=1e-12)
    assert np.median(np.abs(est - gt)) <= 0.4
    tol = z_gt ** 2 / (f * B) * 0.4
    assert np.median(np.abs(z_est - z_gt) / tol) <= 1.0


@pytest.mark.slow
def test_screw_heads_below_the_face_do_not_pull_its_height(rig):
    """A textured face with screw heads hanging 9.5 mm below it (the board
    thickness), every 110 mm: the height is the FACE's. Heads are 0.56 px of
    disparity nearer at 1 m; a face-inside match that let them in with a
    third of the weight would be 3 mm low. Tolerance: 1.5 mm, the face
    texture's disparity noise (about 0.05 px, 1 mm) plus margin."""
    m, T, L, R = screwed_face_view(rig, z_face=Z_FACE, face_texture=60.0)
    assert_face_height_found(rig, m, T, L, R)


def test_a_fitted_line_that_is_no_member_is_refused():
    """A line within 10 deg of vertical: no underside face to pass under."""
    from screwsight.lgs.locate import _not_a_member
    from screwsight.member import MemberEstimate

    level = MemberEstimate(np.array([0.0, 0, 1.5]), np.array([1.0, 0, 0]), 0.025)
    assert _not_a_member(level) is None
    steep = np.array([np.sin(np.radians(9.0)), 0.0, np.cos(np.radians(9.0))])  # 9 deg from vertical
    assert "vertical" in _not_a_member(MemberEstimate(level.point, steep, 0.025))
    tilted = np.array([np.sin(np.radians(11.0)), 0.0, np.cos(np.radians(11.0))])  # 11 deg: a steep but real member
    assert _not_a_member(MemberEstimate(level.point, tilted, 0.025)) is None


def test_find_edges_near_gives_its_seeds_to_the_lines_near_the_centre():
    """The ``max_seeds`` strongest Hough lines are taken among those that pass near the centre: 68 long
    stripe edges across the top and the bottom of the view (640 votes each) no longer take every seed
    from a member's two edges at the centre (250 px long, 250 votes; Table 1 seed 2, C 9: the member's
    edges were the 35th-38th Hough lines, a case-C view of carrying channels and a duct)."""
    import cv2

    from screwsight.lgs.robust import RobustParams, find_edges

    rng = np.random.default_rng(4)
    img = (60.0 + rng.normal(0.0, 2.0, (480, 640))).astype(np.float32)
    for top in list(range(0, 136, 8)) + list(range(344, 476, 8)):
        img[top:top + 4, :] = 150.0  # 4 px stripes, 4 px apart: two edges each, far from the centre
    c = np.array([319.5, 239.5])
    d = np.array([np.cos(0.52), np.sin(0.52)])
    n = np.array([-d[1], d[0]])
    quad = np.array([c - 125 * d - 6 * n, c + 125 * d - 6 * n, c + 125 * d + 6 * n, c - 125 * d + 6 * n])
    cv2.fillPoly(img, [np.round(quad).astype(np.int32)], 130.0)
    gl = np.clip(cv2.GaussianBlur(img, (0, 0), 1.0), 0, 255).astype(np.uint8)
    prm = RobustParams()
    full = find_edges(gl, prm)
    assert len(full) >= prm.max_seeds - 5  # the stripes' edges (refined, duplicates dropped)
    on_member = lambda e: abs(abs(e.offset(c[None])[0]) - 6.0) < 1.5 and abs(e.d @ d) > 0.999  # noqa: E731
    assert not any(on_member(e) for e in full)  # the whole image's strongest lines are the stripes'
    near = find_edges(gl, prm, near=(c, 100.0))
    assert sum(on_member(e) for e in near) == 2


def _range_view(base: int, k: int, distance_m: float):
    """View ``k`` of the range sweep (``tools/range_sweep.py``): scene ``base + k``, its teach pose at
    ``distance_m``, lighting A/B/C by ``k``; ``(scene, member id, capture, rig, T_base_camera)``."""
    from screwsight.evaluate.table1 import capture_teach

    scene, T, mid, cap, rig = capture_teach(base + k, np.random.default_rng([k, int(distance_m * 100)]), "ABC"[k % 3],
                                            k, distance_m=distance_m)
    return scene, mid, cap, rig, T


def _errors_on(cap, rig, T, member, **kw) -> dict | None:
    """``member_errors`` of the robust, horizontal locate of a range view (``kw`` for ``locate_member``), or
    None where it finds nothing."""
    res = locate_member(cap.left, cap.right, rig, T, method="robust", horizontal=True, **kw)
    return member_errors(res.member, member, T, horizontal=True) if res.ok else None


def _on_member_but_off_without(monkeypatch, view: tuple, name: str, value, off_m: float) -> None:
    """The range view ``view`` (``_range_view``'s arguments) is located on its member (3 mm), and with the
    locator's function ``name`` answering ``value`` (the rule undone) ``off_m`` or more beside it."""
    import screwsight.lgs.locate as loc

    scene, mid, cap, rig, T = _range_view(*view)
    member = scene.ground_truth.member(mid)
    e = _errors_on(cap, rig, T, member)
    assert e is not None and e["lateral_m"] < 0.003 and abs(e["height_m"]) < 0.003, e
    monkeypatch.setattr(loc, name, lambda *a, **kw: value)
    old = _errors_on(cap, rig, T, member)
    assert old is not None and old["lateral_m"] > off_m, old


@pytest.mark.slow
def test_a_band_on_the_slab_above_a_joist_whose_pair_was_missed_is_refused(monkeypatch):
    """The range sweep's scene 808 at 0.5 m (lighting C, ``tools/range_sweep.py``'s
    view k = 8): the target joist's far edge is no Hough seed and, in the
    partner search, the two nearest seeds on its side are the rolled strips'
    shading inside its face (4 and 10 px from the near edge, the far edge at 24
    px: at 0.45 m a 4 mm strip is 4 px), so no pair of it is formed. A band on
    the slab 0.35 m above it, 25.9 px wide (46 mm at 0.82 m, a "double joist"),
    13 px from the centre, was verified and returned. The strips beside the
    edges near the centre are surfaces now: the joist's face beside its near
    edge matches at 120-121 px (ZNCC 0.97), 0.33 m below the band, which the
    lowest-surface rule then refuses."""
    import screwsight.lgs.locate as loc

    scene, mid, cap, rig, T = _range_view(800, 8, 0.5)
    res = locate_member(cap.left, cap.right, rig, T, method="robust", horizontal=True)
    assert res.status == "not_found", (res.member, res.reason)
    assert "above a surface measured near the image centre" in res.reason, res.reason
    gap = float(res.reason.split("candidates are ")[1].split(" m")[0])
    assert 0.3 <= gap <= 0.4
    # Without the strips: the band on the slab, 0.35 m above the joist's face.
    monkeypatch.setattr(loc, "_strip_heights", lambda *a, **kw: [])
    old = locate_member(cap.left, cap.right, rig, T, method="robust", horizontal=True)
    assert old.ok and old.member.point[2] - scene.ground_truth.member(mid).start[2] > 0.3


@pytest.mark.slow
def test_a_band_straddling_the_members_edge_is_not_returned(monkeypatch):
    """The range sweep's scene 804 at 0.35 m (lighting B, ``tools/range_sweep.py``'s
    view k = 4): at 0.35 m the face's inner lines are resolved (here the screw
    row's edge, 4.4 px inside the face), and one of them with a step on the slab
    beyond the member's other edge, 33 px apart, made a "face" of 28.1 mm
    that straddles that edge and matches at the face's depth (its strong edge
    dominates the band). It was the pair nearest the centre: returned 10.0 mm
    beside the member. The slab's step matches 71-72 px (ZNCC 0.98-0.99) where
    the band matches 141-143 px: an edge 0.3 m behind the face is not its
    edge. Now the member's own pair (28.1 px) is measured and returned."""
    # Without the edges' own match: the band beside the member, 10 mm off.
    _on_member_but_off_without(monkeypatch, (800, 4, 0.35), "_edge_behind_m", None, 0.008)


@pytest.mark.slow
def test_a_face_whose_inner_lines_are_resolved_is_paired():
    """The range sweep's scene 801 at 0.35 m (lighting B): the face's outline
    (contrast 17-20) holds three Hough lines of its inner structure (contrast
    6-9: a rolled strip's boundary and the screw row's edge, 8-10 px inside),
    so the "nothing between" test, one edge at most, refused the member's own
    pair. Its other pairs measured 16.5-17.4 mm ("not a member's") and the
    view was returned 20.1 mm off, then (edges behind the face refused)
    ``not_found``. In a pair 20 px or wider only edges as strong as its weaker
    edge count (``inner_lines_px``): the member's pair is measured and
    returned."""
    from screwsight.lgs.robust import RobustParams

    scene, mid, cap, rig, T = _range_view(800, 1, 0.35)
    member = scene.ground_truth.member(mid)
    e = _errors_on(cap, rig, T, member)
    assert e is not None and e["lateral_m"] < 0.003 and abs(e["height_m"]) < 0.003, e
    # Every edge between counted, as before: the member is not found.
    assert _errors_on(cap, rig, T, member, params=RobustParams(inner_lines_px=np.inf)) is None


@pytest.mark.slow
def test_a_double_joist_is_not_returned_as_one_of_its_halves(monkeypatch):
    """The range sweep's scene 908 at 0.7 m (lighting C): a double joist whose
    face holds a line 2.7 px off its centre; that line with the face's far
    edge (20.3 px, 28.8 mm) was verified as a joist 20 px from the centre,
    nearer than the double's own pair (33.9 px, 27 px off), which was then
    never measured (a clean candidate verified, the rest waited) and would
    have lost to its straighter edges: returned 10.6 mm beside the double's
    centre line. A pair that holds a verified band is measured, and a
    joist-wide band inside a double joist's is its part: the double is
    returned."""
    # Without: one of its halves, 10 mm or more beside its centre line.
    _on_member_but_off_without(monkeypatch, (900, 8, 0.7), "_holds", False, 0.01)


@pytest.mark.slow
def test_a_neighbour_found_where_the_target_was_missed_is_not_returned():
    """The range sweep's scene 802 at 2.0 m (lighting C, ``tools/range_sweep.py``'s
    view k = 2): the target joist, 5.7 px wide there, gives no member-like
    pair; its neighbour, 303 mm away, is 69 px from the centre (150 px at 1 m),
    inside the 96 px of ``max_centre_frac``, and was returned. Its line passes
    0.26 m from the optical axis, where the teach poses aim within 40 mm of the
    member: beyond ``max_aim_offset_m`` (0.1 m), so ``not_found``."""
    from screwsight.lgs.robust import RobustParams

    scene, mid, cap, rig, T = _range_view(800, 2, 2.0)
    res = locate_member(cap.left, cap.right, rig, T, method="robust", horizontal=True)
    assert res.status == "not_found", (res.member, res.reason)
    assert "beside where the camera looks" in res.reason, res.reason
    # Without the limit: the neighbour, about one joist spacing off the target.
    old = locate_member(cap.left, cap.right, rig, T, method="robust", horizontal=True,
                        params=RobustParams(max_aim_offset_m=np.inf))
    assert old.ok
    e = member_errors(old.member, scene.ground_truth.member(mid), T, horizontal=True)
    assert 0.28 < e["lateral_m"] < 0.33, e
