"""Our detector and the paper's on synthetic stereo views with exactly known screws."""

from __future__ import annotations

import numpy as np
import pytest

from screwsight.sim.camera import bumblebee2_rig
from screwsight.member import MemberEstimate
from screwsight.screws import ScrewDetector, detect_paper
from screwsight.screws.detect import _ray_midpoints
from screwsight.screws.strip import BOARD_THICKNESS_M
from screwsight.screws.synthetic import SyntheticScrew, project_base, render_member_view, screw_positions_along
from screwsight.transforms import invert_transform, look_at_rotation, make_transform

MEMBER = MemberEstimate(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025)


def pass_pose(s: float, offset: float = 0.3, lateral: float = 0.0) -> np.ndarray:
    """Camera 0.3 m below the face, looking up, the member along image u."""
    R = look_at_rotation(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    return make_transform(R, np.array([s, lateral, 1.5 - offset]))


@pytest.fixture(scope="session")
def rig():
    return bumblebee2_rig()


@pytest.fixture(scope="session")
def scene():
    pos = screw_positions_along(MEMBER, np.arange(-0.33, 0.34, 0.11), t_m=0.0)
    pos[1] += MEMBER_lateral(0.003)
    screws = [SyntheticScrew(p, cross_angle_rad=0.4 * i, dark=(i == 3)) for i, p in enumerate(pos)]
    return screws


def MEMBER_lateral(t: float) -> np.ndarray:
    return t * MEMBER.R_base_member()[:, 1]


def stereo(rig, T, screws, seed=0):
    L = render_member_view(rig.left, T, MEMBER, screws, seed=seed)
    R = render_member_view(rig.right, T @ invert_transform(rig.T_right_left), MEMBER, screws, seed=seed + 1)
    return L, R


@pytest.fixture(scope="session")
def frame(rig, scene):
    T = pass_pose(0.02, lateral=0.004)
    L, R = stereo(rig, T, scene)
    return T, L, R


def _in_view(rig, T, screws, margin=12):
    uv = project_base(rig.left, T, np.array([s.position for s in screws]))
    ok = (uv[:, 0] > margin) & (uv[:, 0] < 640 - margin) & (uv[:, 1] > margin) & (uv[:, 1] < 480 - margin)
    return uv, ok


def test_ours_finds_every_head_in_view_and_nothing_else(rig, scene, frame):
    T, L, R = frame
    fd = ScrewDetector().detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
    uv, ok = _in_view(rig, T, scene)
    assert ok.sum() >= 4
    got = fd.uv()
    # one candidate per head in view, none elsewhere
    assert len(got) == ok.sum()
    d = np.linalg.norm(got[:, None] - uv[ok][None], axis=2)
    # Subpixel: the template centre vs the projected head centre; the synthetic
    # heads are anti-aliased, so 0.3 px is the interpolation's scale, not luck.
    assert d.min(axis=0).max() < 0.3
    # 3D on the head plane within 0.3 mm (0.5 strip pixel at 0.6 mm/px)
    P = np.array([s.position for s in scene])[ok]
    for c in fd.candidates:
        assert np.min(np.linalg.norm(P - c.p_base, axis=1)) < 3e-4


def test_ours_stereo_triangulates_the_heads(rig, scene, frame):
    T, L, R = frame
    fd = ScrewDetector().detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
    st = [c for c in fd.candidates if c.stereo]
    assert len(st) >= 2
    P = np.array([s.position for s in scene])
    for c in st:
        # depth error of 0.1 px disparity at 0.29 m, b = 0.12 m, f = 490: z^2 / (f b) * 0.1 = 0.14 mm; allow 1 mm
        assert np.min(np.linalg.norm(P - c.p_stereo, axis=1)) < 1e-3
        # The right match's ray (for the fusion's right views): from the right camera's
        # centre through the head, and the pair's point is where it meets the left ray.
        c_r, q = c.right_ray
        assert np.allclose(c_r, (T @ invert_transform(rig.T_right_left))[:3, 3])
        d = (q - c_r) / np.linalg.norm(q - c_r)
        k = int(np.argmin(np.linalg.norm(P - c.p_stereo, axis=1)))
        assert np.linalg.norm(np.cross(P[k] - c_r, d)) < 1e-3
        assert np.linalg.norm(_ray_midpoints(T[:3, 3], c.p_base[None], c_r, q[None])[0] - c.p_stereo) < 1e-9
    assert all(c.right_ray is None for c in fd.candidates if not c.stereo)


def test_ours_stereo_points_are_as_good_as_subpixel_disparity(rig, scene):
    # Along a pass the heads fall at every pixel phase. The right-image match is
    # placed where its template sat (the rounded pixel) plus its subpixel peak: a
    # position made of the left candidate's subpixel offset plus the integer step
    # instead put the match up to 0.5 px off along the baseline (0.7 mm in depth
    # at 0.29 m: z^2 / (f b) = 1.43 mm per px), median 0.43 mm.
    P = np.array([s.position for s in scene])
    errs = []
    for k, s in enumerate(np.linspace(-0.1, 0.1, 9)):
        T = pass_pose(s, lateral=0.004)
        L, R = stereo(rig, T, scene, seed=50 + 2 * k)
        fd = ScrewDetector().detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
        errs += [np.min(np.linalg.norm(P - c.p_stereo, axis=1)) for c in fd.candidates if c.stereo]
    errs = np.array(errs)
    assert len(errs) >= 20
    # 0.15 px of disparity (1.43 mm / px: 0.21 mm) and the left position's 0.3 px
    # across (0.6 mm / px strip: 0.18 mm): 0.3 mm in the median, 0.4 at most.
    assert np.median(errs) < 3e-4 and errs.max() < 4e-4


def test_ours_rejects_a_head_lookalike_off_the_head_plane(rig, scene):
    # A head-like pattern painted on the member face (9.5 mm above the heads):
    # it images like a screw in the left view, but its disparity is wrong.
    T = pass_pose(0.0)
    fake_pos = MEMBER.point + np.array([0.055, 0.0, 0.0])
    screws = scene + [SyntheticScrew(fake_pos)]
    L, R = stereo(rig, T, screws, seed=5)
    fd = ScrewDetector().detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
    fake_uv = project_base(rig.left, T, fake_pos)[0]
    assert all(np.hypot(c.u - fake_uv[0], c.v - fake_uv[1]) > 6 for c in fd.candidates)
    assert any(np.hypot(c.u - fake_uv[0], c.v - fake_uv[1]) < 6 for c in fd.outside)


def test_ours_ignores_heads_outside_the_strip(rig, scene):
    T = pass_pose(0.0)
    off = screw_positions_along(MEMBER, [0.06], t_m=0.045)[0]  # 45 mm beside the centre line: off the member
    L, R = stereo(rig, T, scene + [SyntheticScrew(off)], seed=7)
    fd = ScrewDetector().detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
    uv = project_base(rig.left, T, off)[0]
    assert all(np.hypot(c.u - uv[0], c.v - uv[1]) > 10 for c in fd.candidates + fd.outside)


def test_paper_detector_eq1_and_limited_area(rig, scene):
    T = pass_pose(0.0)
    off = screw_positions_along(MEMBER, [0.06], t_m=0.045)[0]
    L, _ = stereo(rig, T, scene + [SyntheticScrew(off)], seed=7)
    fd = detect_paper(L, rig.left, T, MEMBER)
    allc = fd.candidates + fd.outside
    assert len(allc) >= 1  # Eq. 1 always yields the maximum
    scores = np.array([c.score for c in allc])
    assert scores.max() == pytest.approx(fd.max_corr)
    assert np.all(scores >= 0.99 * fd.max_corr - 1e-6)
    # the kept ones are inside the strip polygon, the dropped ones outside
    assert all(c.in_strip for c in fd.candidates) and not any(c.in_strip for c in fd.outside)
    uv_off = project_base(rig.left, T, off)[0]
    assert all(np.hypot(c.u - uv_off[0], c.v - uv_off[1]) > 10 for c in fd.candidates)


def test_paper_template_scale_follows_distance(rig):
    # the template side follows f D / Z: 490 * 8 mm / 300 mm = 13 px
    from screwsight.screws.template import head_diameter_px

    assert head_diameter_px(0.008, 0.3, rig.left.fx) == pytest.approx(rig.left.fx * 0.008 / 0.3)


def test_board_thickness_is_the_papers_board():
    assert BOARD_THICKNESS_M == pytest.approx(0.0095)


def _direct_zncc(patches: np.ndarray, templates: np.ndarray) -> np.ndarray:
    """Zero-mean NCC the textbook way: both sides normalised."""
    def norm(a):
        a = a - a.mean(axis=-1, keepdims=True)
        return a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    return norm(patches.astype(np.float64)) @ norm(templates.astype(np.float64)).T


def test_factorised_bank_scores_equal_direct_ncc():
    from screwsight.screws.detect import _TemplateSet

    det = ScrewDetector()
    rng = np.random.default_rng(4)
    tpl = np.stack([b.image.ravel() for b in det.bank])[:, det._bank.pix[:, 0] * det.tsize + det._bank.pix[:, 1]]
    patches = rng.integers(0, 256, (50, tpl.shape[1])).astype(np.float32)
    patches[0] = 200.0  # a saturated, constant patch: no shape, score 0
    got = det._bank.zncc(patches)
    want = _direct_zncc(patches, tpl)
    assert got.shape == (50, 48)
    # float32 products of 8-bit values: 1e-5 of the [-1, 1] range
    assert np.abs(got - want)[1:].max() < 1e-5
    assert np.all(got[0] == 0.0)
    # a template's own image scores 1
    own = _TemplateSet.of(tpl[:3], det._bank.pix).zncc(np.round(tpl[:3] * 200 + 20).astype(np.float32))
    assert np.allclose(np.diag(own), 1.0, atol=2e-3)  # rounded to 8 bits


def test_best_template_score_is_the_max_of_every_templates_score():
    det = ScrewDetector()
    rng = np.random.default_rng(5)
    patches = rng.integers(0, 256, (6, 23, 3, len(det._cross.pix))).astype(np.float32)
    patches[2, 4, 1] = 17.0  # constant: no shape, score 0
    got = det._cross.zncc_best(patches)
    want = det._cross.zncc(patches).max(axis=-1)
    assert got.shape == (6, 23, 3)
    # the same products summed in another order: float32 rounding of [-1, 1] values
    assert np.abs(got - want).max() < 1e-6
    assert got[2, 4, 1] == 0.0


def test_patches_are_the_template_pixels_around_each_point():
    from screwsight.screws.detect import _patches, _window_index

    rng = np.random.default_rng(6)
    S = rng.integers(0, 256, (40, 60)).astype(np.float32)
    pix = np.array([[0, 0], [0, 4], [2, 2], [4, 1]])  # (row, col) in a 5x5 template
    reach, size = 2, 5 + 2 * 2
    rows, cols = np.array([4, 20, 35]), np.array([4, 30, 55])  # windows touching the image's edges
    got = _patches(S, rows, cols, size, _window_index(size, pix, reach))
    assert got.shape == (3, 25, 4)
    for k in range(3):
        for a in range(5):
            for b in range(5):
                # offset (a, b): template corner at window pixel (a, b), the window centred on the point
                top, left = rows[k] - size // 2 + a, cols[k] - size // 2 + b
                assert np.array_equal(got[k, 5 * a + b], S[top + pix[:, 0], left + pix[:, 1]])


def test_subpixel_peak_of_a_quadratic_is_exact():
    from screwsight.screws.detect import _peak_offsets

    r0, c0 = np.array([2.3, 1.0, 3.45]), np.array([1.8, 2.5, 2.0])
    rr, cc = np.mgrid[0:5, 0:5]
    z = np.stack([1.0 - 0.1 * (rr - r) ** 2 - 0.2 * (cc - c) ** 2 for r, c in zip(r0, c0)])
    a, b = np.rint(r0).astype(int), np.clip(np.rint(c0).astype(int), 1, 3)
    dy, dx = _peak_offsets(z, a, b)
    # a parabola through three samples of a quadratic is the quadratic; offsets clamp to +-0.5
    assert dy == pytest.approx(np.clip(r0 - a, -0.5, 0.5), abs=1e-12)
    assert dx == pytest.approx(np.clip(c0 - b, -0.5, 0.5), abs=1e-12)


def test_member_estimate_changed_in_place_is_seen():
    det = ScrewDetector()
    m = MemberEstimate(np.array([0.0, 0.0, 1.5]), np.array([2.0, 0.0, 0.0]), 0.025)
    first = det._member(m)
    assert det._member(m) is first  # reused while unchanged
    assert first.direction == pytest.approx([1.0, 0.0, 0.0])  # normalised
    m.point[1] = 0.01
    assert det._member(m).point[1] == pytest.approx(0.01)


def test_seed_response_is_opencvs_ccoeff_normed(rig, frame):
    import cv2

    T, L, _ = frame
    det = ScrewDetector()
    S = det.strip_for(MEMBER, T, rig.left, rig.left.size).warp(L)
    S2 = cv2.resize(S[: S.shape[0] // 2 * 2, : S.shape[1] // 2 * 2], (S.shape[1] // 2, S.shape[0] // 2),
                    interpolation=cv2.INTER_AREA)
    got = det._seed_response(S2)
    want = np.maximum(*[np.abs(cv2.matchTemplate(S2, t, cv2.TM_CCOEFF_NORMED)) for t in det._seed_tpls])
    h = det._seed_tpls[0].shape[0] // 2
    assert np.abs(got[h:-h, h:-h] - want).max() < 1e-4
    assert np.all(got[:h] == 0) and np.all(got[:, :h] == 0)


def test_pass_makes_maps_once_and_finds_what_new_maps_find(rig, scene):
    reuse, fresh = ScrewDetector(), ScrewDetector(reuse_tol_px=-1.0)
    for k, (s, lateral) in enumerate(((-0.04, 0.004), (0.04, 0.004), (0.0, 0.0045))):
        T = pass_pose(s, lateral=lateral)
        L, R = stereo(rig, T, scene, seed=10 + 2 * k)
        a = reuse.detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
        b = fresh.detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
        assert len(a.candidates) == len(b.candidates) >= 3
        # the same heads at the same places: the reused map is the new pose's
        # map (to float rounding), or a new one is made
        d = np.linalg.norm(a.uv()[:, None] - b.uv()[None], axis=2).min(axis=1)
        assert d.max() < 1e-3
        if k == 1:
            assert reuse.maps_made == 2  # left and right, once for the two frames 8 cm apart
    # the third frame moved 0.5 mm across the member (0.8 px): new maps
    assert reuse.maps_made == 4
    assert fresh.maps_made == 6


def test_a_predicted_head_stays_predicted_when_a_plain_seed_finds_it_too(rig, scene, frame):
    """NMS keeps the strongest candidate per head; a prediction on that head must carry over.

    Otherwise a plain seed on the same pixel (equal or higher score) takes the head and
    holds it to the unpredicted threshold (scene 7 night, 30/m: a pass-start head lost).
    """
    T, L, R = frame
    uv, ok = _in_view(rig, T, scene)
    P = np.array([s.position for s in scene])[ok]
    det = ScrewDetector()
    plain = det.detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
    assert len(plain.candidates) == ok.sum() and not any(c.predicted for c in plain.candidates)
    # these heads are strong: the plain seeds find every one, so each predicted seed meets a plain one
    fd = det.detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig, predicted_base=P[:2])
    flagged = [c for c in fd.candidates if c.predicted]
    assert len(fd.candidates) == ok.sum() and len(flagged) == 2
    for c in flagged:
        assert np.min(np.linalg.norm(P[:2] - c.p_base, axis=1)) < 3e-4


def test_right_camera_detections_between_left_frames_keep_the_left_maps(rig, scene):
    """The fusion's sweeps detect in right images (the right camera alone) between left frames of a pass."""
    det = ScrewDetector()
    T0, T1 = pass_pose(-0.02, lateral=0.004), pass_pose(0.02, lateral=0.004)
    L0, R0 = stereo(rig, T0, scene, seed=30)
    L1, R1 = stereo(rig, T1, scene, seed=32)
    det.detect(L0, rig.left, T0, MEMBER, right_gray=R0, rig=rig)
    det.detect(R0, rig.right, T0 @ invert_transform(rig.T_right_left), MEMBER)
    a = det.detect(L1, rig.left, T1, MEMBER, right_gray=R1, rig=rig)
    # once each: the left strip and its right-image strip, and the right camera's own strip
    assert det.maps_made == 3
    b = ScrewDetector().detect(L1, rig.left, T1, MEMBER, right_gray=R1, rig=rig)
    assert len(a.candidates) == len(b.candidates) >= 3
    assert np.abs(a.uv() - b.uv()).max() < 1e-3


def test_detectors_share_their_templates_read_only():
    a, b = ScrewDetector(), ScrewDetector(threshold=0.7)
    assert a.bank is b.bank and a._bank is b._bank
    with pytest.raises(ValueError):
        a.bank[0].image[0, 0] = 1.0
    assert ScrewDetector(res_m=0.0005).tsize > a.tsize  # another resolution, its own bank


def test_cross_search_coarse_to_fine_finds_the_best_place_of_the_whole_square(rig, scene, frame):
    """Scored every 2 px then pixel by pixel around the best, the cross lands where scoring all 121 places does."""
    from screwsight.screws.detect import _patches, _peak_offsets, _window_index

    T, L, R = frame
    det = ScrewDetector()
    warp = det.strip_for(MEMBER, T, rig.left, rig.left.size)
    S = warp.warp(L)
    uv, ok = _in_view(rig, T, scene)
    d = np.array([s.position for s in scene])[ok] - warp.origin
    rows = ((d @ warp.R_base_member[:, 1]) - warp.t0) / warp.res
    cols = ((d @ warp.R_base_member[:, 0]) - warp.s0) / warp.res
    # start 1-3 px off each head, as the whole-head match may leave it
    rng = np.random.default_rng(5)
    r0, c0 = rows + rng.uniform(-3, 3, len(rows)), cols + rng.uniform(-3, 3, len(cols))
    r, c = det._centre_on_cross(S, r0, c0)
    # the reference: every place of the +-5 px square
    k, n = det.cross_search_px, det.tsize + 2 * det.cross_search_px
    ri, ci = np.rint(r0).astype(int), np.rint(c0).astype(int)
    res = det._cross.zncc_best(_patches(S, ri, ci, n, _window_index(n, det._cross.pix, k))).reshape(-1, 2 * k + 1,
                                                                                                   2 * k + 1)
    a, b = np.divmod(res.reshape(len(res), -1).argmax(axis=1), 2 * k + 1)
    assert np.all((a > 1) & (a < 2 * k - 1) & (b > 1) & (b < 2 * k - 1))  # inside: the subpixel step is defined
    dy, dx = _peak_offsets(res, a, b)
    # The same whole pixel, and the same subpixel step to float32 rounding: the
    # scores are float32 products whose summation order the BLAS picks by the
    # matrix's shape (25 places or 121), a few ulp of a score; the parabola's
    # curvature (>= ~0.01 near a peak) turns that into < 1e-5 px.
    assert np.array_equal(np.floor(r - dy + 0.5), ri - k + a) and np.array_equal(np.floor(c - dx + 0.5), ci - k + b)
    assert np.abs(r - (ri - k + a + dy)).max() < 1e-5 and np.abs(c - (ci - k + b + dx)).max() < 1e-5
    # and the cross is the head's: within 0.3 px of the true centre
    assert np.hypot(r - rows, c - cols).max() < 0.3


def test_right_map_reused_up_to_its_own_tolerance(rig, scene):
    """The right map only places the check's windows: reused past the left map's tolerance, the same stereo points."""
    from screwsight.transforms import rotation_about

    T0 = pass_pose(0.0, lateral=0.004)
    T1 = T0.copy()
    # 0.04 deg about the image rows: both maps' nodes move ~0.34 px
    T1[:3, :3] = T0[:3, :3] @ rotation_about(np.array([1.0, 0.0, 0.0]), np.radians(0.04))
    L0, R0 = stereo(rig, T0, scene, seed=40)
    L1, R1 = stereo(rig, T1, scene, seed=42)
    wide, narrow = ScrewDetector(reuse_tol_px=0.4), ScrewDetector(reuse_tol_px=0.4, right_reuse_tol_px=0.3)
    for det in (wide, narrow):
        det.detect(L0, rig.left, T0, MEMBER, right_gray=R0, rig=rig)
    a = wide.detect(L1, rig.left, T1, MEMBER, right_gray=R1, rig=rig)
    b = narrow.detect(L1, rig.left, T1, MEMBER, right_gray=R1, rig=rig)
    assert (wide.maps_made, narrow.maps_made) == (2, 3)  # left + right once; the narrow one remakes its right map
    sa = np.array([c.p_stereo for c in a.candidates if c.stereo])
    sb = np.array([c.p_stereo for c in b.candidates if c.stereo])
    assert len(sa) == len(sb) >= 2
    # 0.34 px of window shift moves the right subpixel peak <= ~0.2 px (0.12 mm in the plane), x Z / b = 2.4 in height
    assert np.abs(sa - sb).max() < 3e-4


@pytest.mark.parametrize("end", [0, -1])
def test_a_whole_head_at_the_image_end_is_searched(rig, end):
    """A head whose template window just fits inside the image is searched, at either end of the strip.

    The bank's +-1 px search around a seed once had to fit inside the image too, which cut one strip
    column (0.4-0.6 px at the image's ends) off where a whole head is in view (scene 11 at night, 30/m:
    a pass-start head at u = 7.20 px in its second image, the search from 7.38: one view, unmapped).
    The places of that search whose window leaves the image are not scored.
    """
    from screwsight.evaluate.metrics import project_screws

    T = pass_pose(0.0)
    det = ScrewDetector()
    ps, w = det._pass_strips(MEMBER, T, rig.left, (rig.left.width, rig.left.height))
    row = int(round(-w.t0 / w.res))  # the member's centre line
    col = np.flatnonzero(ps.inside[row])[end]
    # the old reach (window and search inside the image) stops one column short of it
    assert not ps.inside[row, col - 1 if end == 0 else col + 1]
    p = w.plane_points(np.array([float(row)]), np.array([float(col)]))[0]
    uv, dpx, whole = project_screws(p[None], np.array([0.008]), rig.left, T)
    assert whole[0]
    L, R = stereo(rig, T, [SyntheticScrew(p)])
    fd = det.detect(L, rig.left, T, MEMBER, right_gray=R, rig=rig)
    d = [np.hypot(c.u - uv[0, 0], c.v - uv[0, 1]) for c in fd.candidates]
    assert len(d) == 1 and d[0] < 1.0
