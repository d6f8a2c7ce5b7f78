"""The robust locator's fallbacks: a member edge the Hough seeds miss, found as
the partner of its other edge; screw heads masked under a lamp's falloff."""

import numpy as np
import pytest

from lgs_synth import assert_face_height_found, camera_below, member, render_pair, screwed_face_view
from screwsight.lgs import locate_member, member_errors
from screwsight.lgs.robust import (PartnerPairs, RobustParams, _gradients, _mask_heads, _running_median, find_edges,
                                   find_pairs, _partner_seeds, find_partner_edges, find_partner_pairs, refine_edge,
                                   refine_edges)
from screwsight.sim.camera import bumblebee2_rig

Z_FACE = 2.0


def _strip_image(dim_contrast=16.0, width_px=14.0, angle_deg=30.0, gap=(-40.0, 60.0), seed=0):
    """A bright face between a dark side (strong edge) and a side only
    ``dim_contrast`` darker than the face (dim edge), crossed by a dark duct
    over ``gap`` (along the strip, px from the centre); box-filtered 2x2
    supersampling puts the edges at exact subpixel places; sensor noise 2."""
    import cv2

    H, W, ss = 480, 640, 2
    vv, uu = np.mgrid[0:H * ss, 0:W * ss]
    u = (uu + 0.5) / ss - 0.5
    v = (vv + 0.5) / ss - 0.5
    c = np.array([(W - 1) / 2.0 + 3.3, (H - 1) / 2.0 - 2.1])
    t = np.deg2rad(angle_deg)
    d = np.array([np.cos(t), np.sin(t)])
    n = np.array([-d[1], d[0]])
    off = (u - c[0]) * n[0] + (v - c[1]) * n[1]
    al = (u - c[0]) * d[0] + (v - c[1]) * d[1]
    img = np.where(off < -width_px / 2, 60.0, np.where(off <= width_px / 2, 130.0, 130.0 - dim_contrast))
    img = np.where((al > gap[0]) & (al < gap[1]), 30.0, img)
    img = img.reshape(H, ss, W, ss).mean(axis=(1, 3))
    img = cv2.GaussianBlur(img, (0, 0), 0.8) + np.random.default_rng(seed).normal(0, 2.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), c, d, n


def test_partner_search_finds_a_dim_edge_broken_by_a_duct():
    img, c, d, n = _strip_image()
    p = RobustParams()
    grads = _gradients(img, p.blur_sigma_px)
    edges = find_edges(img, p, grads)
    strong_line = c - 7.0 * n
    dim_line = c + 7.0 * n

    def on(e, q):
        return abs(e.offset(q[None])[0]) < 1.0 and abs(e.d @ d) > np.cos(np.deg2rad(1.0))

    strong = [e for e in edges if on(e, strong_line)]
    assert strong, "the strong edge must be a Hough edge"
    # The test is about the fallback: the dim edge (16 grey levels: a Canny
    # gradient of about 35, under its 60) is not among the Hough edges.
    assert not any(on(e, dim_line) for e in edges)
    partners = find_partner_edges(strong[0], grads[1], grads[2], (-40.0, 40.0), p)
    found = [e for e in partners if on(e, dim_line)]
    assert len(found) == 1
    e = found[0]
    # Subpixel: 2 grey levels of noise on a 16-level step, a TLS line over
    # 150+ samples: well under 0.3 px; polarity: the face is brighter.
    ends = e.endpoints()
    assert np.abs((ends - dim_line) @ n).max() < 0.3
    assert e.n @ n < -0.99
    # Partial support: the piece on the longer side of the duct (from its
    # edge 40 px before the centre to the image border), not across the
    # 100 px gap.
    along = (ends - c) @ d
    assert along.max() < -35.0 and along.min() < -300.0
    # And the pair it makes with the strong edge is the face: 14 px wide,
    # centred on the strip.
    pairs = find_partner_pairs(edges, grads[1], grads[2], np.array([319.5, 239.5]), 96.0, find_pairs(edges, p), p)
    face = [q for q in pairs if abs(q.width_px - 14.0) < 0.5 and abs((q.centre_p - c) @ n) < 0.3]
    assert face


def test_partner_search_finds_nothing_beside_a_lone_edge():
    # A single step edge (no face): no partner of the opposite polarity.
    img, c, d, n = _strip_image(dim_contrast=0.0, width_px=400.0, gap=(1e3, 1e3))
    p = RobustParams()
    grads = _gradients(img, p.blur_sigma_px)
    edges = find_edges(img, p, grads)
    assert edges
    for e in edges:
        assert find_partner_edges(e, grads[1], grads[2], (-96.0, 96.0), p) == []


def test_batched_partner_search_is_the_one_by_one_search():
    """The partner search's batched parts give what one edge or pair at a
    time gives: refine_edges the lines of refine_edge (to rounding: a padded
    row sums in another order, 1e-9 px is a million times under the
    noise), find_pairs without the "between" test the pair of each two
    edges, and find_partner_edges the nearest partners per side that a loop
    over the seeds one by one accepts."""
    img, c, d, n = _strip_image()
    p = RobustParams()
    grads = _gradients(img, p.blur_sigma_px)
    edges = find_edges(img, p, grads)
    assert len(edges) >= 3
    one = [refine_edge(e, grads[1], grads[2], p) for e in edges]
    many = refine_edges(edges, grads[1], grads[2], p)
    assert [x is None for x in one] == [x is None for x in many]
    for x, y in zip(one, many):
        if x is not None:
            assert np.abs(x.endpoints() - y.endpoints()).max() < 1e-9
            assert abs(x.residual_px - y.residual_px) < 1e-9 and x.support_px == y.support_px
    strong = max(edges, key=lambda e: e.contrast)
    partners = find_partner_edges(strong, grads[1], grads[2], (-40.0, 40.0), p)
    assert partners
    loop, taken = [], {1.0: 0, -1.0: 0}
    for side, _, seed in _partner_seeds(strong, grads[1], grads[2], (-40.0, 40.0), p):
        e = refine_edge(seed(), grads[1], grads[2], p) if taken[side] < p.max_partners_per_side else None
        if (e is not None and e.length >= 0.5 * p.min_edge_px and e.residual_px <= p.max_edge_residual_px
                and e.contrast >= p.min_contrast):
            taken[side] += 1
            loop.append(e)
    loop.sort(key=lambda e: abs(strong.offset(e.p[None])[0]))
    assert len(loop) == len(partners)
    for x, y in zip(loop, partners):
        assert np.abs(x.endpoints() - y.endpoints()).max() < 1e-9
    joint = find_pairs([strong] + partners, p, between_test=False)
    for pe in partners:
        single = find_pairs([strong, pe], p)
        mine = [q for q in joint if q.a is strong and q.b is pe]
        assert len(single) == len(mine)
        for q1, q2 in zip(single, mine):
            assert q1.width_px == q2.width_px and q1.overlap == q2.overlap
            assert np.array_equal(q1.centre_p, q2.centre_p)


def _strips_image(seed=0):
    """Five bright faces 10-18 px wide across the centre at 30 deg, each between a dark side and a side only
    12-16 grey levels darker (a dim edge); 2x2 supersampled, sensor noise 2."""
    import cv2

    H, W, ss = 480, 640, 2
    vv, uu = np.mgrid[0:H * ss, 0:W * ss]
    u = (uu + 0.5) / ss - 0.5
    v = (vv + 0.5) / ss - 0.5
    c = np.array([(W - 1) / 2.0 + 3.3, (H - 1) / 2.0 - 2.1])
    t = np.deg2rad(30.0)
    off = -(u - c[0]) * np.sin(t) + (v - c[1]) * np.cos(t)
    img = np.full(off.shape, 60.0)
    for o, w, dim in ((-70, 12, 14), (-30, 16, 12), (5, 14, 16), (45, 10, 13), (80, 18, 15)):
        img = np.where((off > o) & (off <= o + w), 130.0, img)
        img = np.where((off > o + w) & (off <= o + w + 6), 130.0 - dim, img)
    img = img.reshape(H, ss, W, ss).mean(axis=(1, 3))
    img = cv2.GaussianBlur(img, (0, 0), 0.8) + np.random.default_rng(seed).normal(0, 2.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _partner_search_inputs():
    """The partner search's inputs on the strips image: edges, gradients, known pairs, centre, params."""
    img = _strips_image()
    p = RobustParams()
    grads = _gradients(img, p.blur_sigma_px)
    edges = find_edges(img, p, grads)
    return edges, grads, find_pairs(edges, p), np.array([319.5, 239.5]), p


def _refined(pp):
    """Seeds a partner search has refined so far."""
    return sum(sd.nxt for it in pp.items if it["sides"] is not None for sd in it["sides"])


def test_lazy_partner_pairs_are_the_nearest_of_the_whole_search():
    """The partner search asked for its first k pairs gives the k nearest of
    the whole search (the same pairs, to the last bits of a sum: its seeds
    are refined in other batches), refining fewer seeds for fewer pairs."""
    import itertools

    edges, grads, known, c, p = _partner_search_inputs()
    whole = PartnerPairs(edges, grads[1], grads[2], c, 96.0, known, p)
    every = list(whole)
    assert len(every) >= 2
    assert [q.distance_to(c) for q in every] == sorted(q.distance_to(c) for q in every)
    assert [(q.width_px, q.overlap) for q in every] == [
        (q.width_px, q.overlap) for q in find_partner_pairs(edges, grads[1], grads[2], c, 96.0, known, p)]

    for k in range(1, len(every) + 1):
        lazy = PartnerPairs(edges, grads[1], grads[2], c, 96.0, known, p)
        first = list(itertools.islice(lazy, k))
        assert len(first) == k
        for a, b in zip(first, every):
            assert np.abs(a.centre_segment() - b.centre_segment()).max() < 1e-9
            assert abs(a.width_px - b.width_px) < 1e-9
        if k == 1:
            assert _refined(lazy) < _refined(whole)


def test_partner_pairs_within_a_limit_are_those_of_the_whole_search():
    """``PartnerPairs.next_within``: the next pair of the whole search where it
    lies within the limit, else None with nothing taken (a later call goes
    on from there); asked for nothing nearer than its nearest pair, the
    search refines fewer seeds than for that pair."""
    edges, grads, known, c, p = _partner_search_inputs()
    every = find_partner_pairs(edges, grads[1], grads[2], c, 96.0, known, p)
    dist = [q.distance_to(c) for q in every]
    assert len(every) >= 2 and dist[0] < dist[1]

    lazy = PartnerPairs(edges, grads[1], grads[2], c, 96.0, known, p)
    assert lazy.next_within(0.5 * dist[0]) is None
    short = _refined(lazy)
    first = lazy.next_within(dist[0])
    assert _refined(lazy) > short
    assert lazy.next_within(0.5 * (dist[0] + dist[1])) is None
    second = lazy.next_within(np.inf)
    for a, b in zip((first, second), every):
        assert np.abs(a.centre_segment() - b.centre_segment()).max() < 1e-9 and abs(a.width_px - b.width_px) < 1e-9


def test_partner_search_looks_only_where_the_operator_aims():
    """``max_line_px`` (the locator's ``aim_centre_frac``, 48 px): the partners
    are searched only at the offsets that put the pair's centre line within
    it of the centre (here 36 px: of the strips' partner pairs, 25 and 47 px
    off, the nearer), fewer seeds than up to ``max_dist_px``."""
    edges, grads, known, c, p = _partner_search_inputs()
    wide = PartnerPairs(edges, grads[1], grads[2], c, 96.0, known, p)
    near = PartnerPairs(edges, grads[1], grads[2], c, 96.0, known, p, 36.0)
    all_wide, all_near = list(wide), list(near)
    assert max(q.line_distance_to(c) for q in all_wide) > 40.0
    assert all_near and max(q.line_distance_to(c) for q in all_near) <= 36.0 + p.search_px
    same = [q for q in all_wide if q.line_distance_to(c) <= 36.0]
    assert len(same) == len(all_near)
    for a, b in zip(all_near, same):
        assert np.abs(a.centre_segment() - b.centre_segment()).max() < 1e-9 and abs(a.width_px - b.width_px) < 1e-9

    assert _refined(near) < _refined(wide)


def test_early_stopped_band_search_decides_as_the_full_one():
    """``match_band(below=...)``: a band whose sections mostly peak under
    ``below`` stops after a majority of them, and its ``finish`` gives the
    full search's result; a band that reaches ``below`` is searched in full,
    with the full search's result."""
    from screwsight.lgs.robust import match_band

    left, right = _textured_pair(480, 640, 20.3)
    p = RobustParams()
    cp, cd = np.array([320.0, 240.0]), np.array([np.cos(0.4), np.sin(0.4)])
    args = (left, right, None, None, cp, cd, (-250.0, 250.0), 12.0, p)
    # Out of range of the true 20.3 px: no section matches; in range: all do.
    for d_range, stops in (((40.0, 100.0), True), ((12.0, 72.0), False)):
        full = match_band(*args, d_range, coarse_only=True)
        got = match_band(*args, d_range, coarse_only=True, below=p.min_band_zncc)
        assert bool(got.extras.get("below")) == stops
        if stops:
            assert np.isnan(got.coarse_zncc) and full.coarse_zncc < p.min_band_zncc
            got = got.extras["finish"]()
        assert got.coarse_zncc == pytest.approx(full.coarse_zncc, abs=1e-12)
        assert got.coarse_disparity == full.coarse_disparity


def test_running_median_is_the_median_filter():
    """The head mask's running median: scipy's median_filter along the band
    (nearest-mode ends), exactly (an odd window's median is one sample)."""
    from scipy.ndimage import median_filter

    A = np.random.default_rng(3).normal(100.0, 30.0, (157, 19))
    A[40:45, 3] = 250.0  # a head
    for win in (5, 21, 25):
        assert np.array_equal(_running_median(A, win), median_filter(A, size=(win, 1), mode="nearest"))


def test_heads_are_masked_against_the_face_beside_them():
    """A band of a face whose brightness falls by 3x along it (a lamp), with
    faint heads (+25 grey levels at the bright end, +8 at the dim end) on the
    centre line: every head sample and its halo is left out, most of the face
    between the heads is kept."""
    rng = np.random.default_rng(0)
    S, r = 400, np.arange(-4.0, 4.01, 0.5)
    s = np.arange(S, dtype=float)
    shade = 1.0 - 0.67 * s / S
    L = (90.0 * shade)[:, None] + rng.normal(0, 2.0, (S, len(r)))
    heads = np.arange(20.0, S, 45.0)
    R_HEAD = 2.0
    dist = np.min(np.hypot(s[:, None, None] - heads[None, None, :], r[None, :, None]), axis=2)
    L = L + np.where(dist <= R_HEAD, 25.0 * shade[:, None], 0.0)
    out = _mask_heads(L, R_HEAD, RobustParams())
    assert np.all(np.isnan(out[dist <= R_HEAD + 1.0]))
    far = dist > R_HEAD + RobustParams().outlier_halo_px + 2.0
    assert np.isfinite(out[far]).mean() > 0.8


@pytest.mark.slow
def test_faint_heads_under_a_lamps_falloff_do_not_pull_the_height():
    """Heads 9.5 mm below a textured face whose brightness falls from 1 to 0.3
    along the member, the heads' rim 1.5x and recess 0.6x the local face (a
    test against the whole band's median misses them in the dim part: -3.9 mm
    measured). Tolerance 1.5 mm, as for the bright heads: the face texture's
    disparity noise (about 0.05 px, 1 mm) plus margin."""
    rig = bumblebee2_rig()
    m, T, L, R = screwed_face_view(rig, z_face=Z_FACE, face_texture=40.0, face_shading=(0.3, 1.0),
                                   screw_levels=(225.0, 90.0))
    assert_face_height_found(rig, m, T, L, R)


@pytest.mark.slow
def test_a_strip_flush_with_the_slab_is_not_a_member():
    """A bright 25 mm strip painted on the slab (no relief): its width, its
    stereo and its line are a member's, but beside it the slab is at its own
    depth. Not found; the same strip 0.12 m below the slab (a joist) is."""
    rig = bumblebee2_rig()
    T = camera_below([0.004, -0.003, Z_FACE], 1.0, tilt_deg=5.0, yaw_deg=40.0, roll_axis=0.5)
    slab = Z_FACE + 0.12
    for z, expect in ((slab - 1e-4, "not_found"), (Z_FACE, "ok")):
        m = member([-1.0, -0.6, z], [1.0, 0.7, z])
        L, R = render_pair(rig, T, [(m.start, m.end, 0.025)], z_face=Z_FACE, seed=5, face_level=170,
                           face_texture=40.0)
        res = locate_member(L, R, rig, T, method="robust", horizontal=True)
        assert res.status == expect, (z, res.reason)
        if expect == "not_found":
            assert "farther" in res.reason



def test_a_band_refused_by_the_relief_test_is_not_matched_on_its_face(monkeypatch):
    """The relief test needs only the band's coarse disparity, so it comes
    before the face's own match: the flush strip of the test above (every
    other check a member's) is refused without a face match, which in a view
    with no member is most of the time of the failing locate (benchmark pair
    3: four of its five face matches)."""
    import screwsight.lgs.locate as loc

    rig = bumblebee2_rig()
    T = camera_below([0.004, -0.003, Z_FACE], 1.0, tilt_deg=5.0, yaw_deg=40.0, roll_axis=0.5)
    m = member([-1.0, -0.6, Z_FACE + 0.12 - 1e-4], [1.0, 0.7, Z_FACE + 0.12 - 1e-4])
    L, R = render_pair(rig, T, [(m.start, m.end, 0.025)], z_face=Z_FACE, seed=5, face_level=170, face_texture=40.0)
    faces = []
    match_band = loc.match_band

    def counting(*a, **kw):
        if kw.get("head_radius_px", 0.0) > 0:
            faces.append(a[4])
        return match_band(*a, **kw)

    monkeypatch.setattr(loc, "match_band", counting)
    res = locate_member(L, R, rig, T, method="robust", horizontal=True)
    assert res.status == "not_found" and "farther" in res.reason, res.reason
    assert faces == []


def test_a_band_refused_by_the_relief_test_is_still_a_surface_when_a_member_is_found():
    """A 25 mm strip on a plate 0.1 m below the member (flush with the plate:
    refused by the relief test, its face matched only once a member is found)
    is still a surface measured near the centre: the member, 0.1 m above it,
    is not the lowest thing and is refused, as when every band's face was
    matched before the relief test. Without the strip the member is found."""
    rig = bumblebee2_rig()
    T = camera_below([0.0, 0.0, Z_FACE], 1.0, tilt_deg=3.0, yaw_deg=10.0, roll_axis=0.3)
    zp = Z_FACE - 0.1
    joist = ([-1.0, 0.016, Z_FACE], [1.0, 0.016, Z_FACE], 0.025, 190)
    # The strip starts 8 mm beside the joist's edge, across it, on a plate
    # 90 mm wide (the relief test's bands beside the strip fall on the plate).
    plate = ([0.0, -0.006, zp], [0.0, -0.4, zp], 0.09, 90)
    strip = ([0.0, -0.008, zp - 1e-4], [0.0, -0.4, zp - 1e-4], 0.025, 200)
    L, R = render_pair(rig, T, [joist], z_face=Z_FACE, seed=5, face_texture=30.0)
    res = locate_member(L, R, rig, T, method="robust", horizontal=True)
    assert res.ok, res.reason
    e = member_errors(res.member, member(joist[0], joist[1]), T, horizontal=True)
    assert e["lateral_m"] < 0.003 and abs(e["height_m"]) < 0.003, e
    L, R = render_pair(rig, T, [joist, strip, plate], z_face=Z_FACE, seed=5, face_texture=30.0)
    res = locate_member(L, R, rig, T, method="robust", horizontal=True)
    assert res.status == "not_found", res.reason
    # 0.1 m above the strip's face, within the depth noise of a coarse height.
    gap = float(res.reason.split("candidates are ")[1].split(" m")[0])
    assert gap == pytest.approx(0.1, abs=0.01)

def _textured_pair(H: int, W: int, d0: float) -> tuple[np.ndarray, np.ndarray]:
    """A random smooth texture (float32) and its right view: each point ``d0`` px to the left, right(u - d0) = left(u)."""
    import cv2

    rng = np.random.default_rng(3)
    tex = cv2.GaussianBlur(rng.normal(128, 40, (H, W + 80)).astype(np.float32), (0, 0), 1.5)
    left = np.ascontiguousarray(tex[:, 40:40 + W])
    xs = np.arange(W, dtype=np.float32)[None, :] + 40 + d0
    right = cv2.remap(tex, np.broadcast_to(xs, (H, W)).astype(np.float32),
                      np.broadcast_to(np.arange(H, dtype=np.float32)[:, None], (H, W)).astype(np.float32),
                      cv2.INTER_LINEAR)
    return left, right


def test_coarse_band_search_is_the_section_by_section_search():
    """The coarse band search's second pass, all sections in one batch, gives
    each section's best disparity and ZNCC of the per-section search it
    replaced (the integers beside the first pass's best, within the range),
    also where the best is at an end of the range."""
    from screwsight.lgs.robust import _shifted, _zncc_rows, match_band, sample_image

    H, W, d0 = 240, 320, 20.3
    left, right = _textured_pair(H, W, d0)
    p = RobustParams()
    cp, cd = np.array([170.0, 120.0]), np.array([np.cos(0.4), np.sin(0.4)])
    cn = np.array([-cd[1], cd[0]])
    for d_range in ((20.0, 40.0), (5.0, 20.5), (12.0, 31.0)):  # best at the low end, the high end, inside
        bm = match_band(left, right, None, None, cp, cd, (-110.0, 110.0), 6.0, p, d_range, coarse_only=True)
        r = np.arange(-6.0, 6.0 + 1e-9, 0.5)
        ds = np.arange(np.floor(d_range[0]), np.ceil(d_range[1]) + 1e-9, 1.0)
        ds1 = ds[::p.coarse_step_px]
        nsec = max(1, int(round(220.0 / p.section_px)))
        edges_s = np.linspace(-110.0, 110.0, nsec + 1)
        sec_d, sec_z = [], []
        for a0, a1 in zip(edges_s[:-1], edges_s[1:]):
            sc = np.arange(a0, a1 + 1e-9, p.coarse_along_px)
            Pc = (cp + sc[:, None, None] * cd + r[None, :, None] * cn).reshape(-1, 2)
            Lc = sample_image(left, Pc)
            z = _zncc_rows(Lc, sample_image(right, _shifted((Pc[None, :, 0], Pc[None, :, 1]), ds1[:, None])))
            k = int(np.nanargmax(z))
            ds2 = ds[(ds >= ds1[k] - 1) & (ds <= ds1[k] + 1)]
            z2 = _zncc_rows(Lc, sample_image(right, _shifted((Pc[None, :, 0], Pc[None, :, 1]), ds2[:, None])))
            k2 = int(np.nanargmax(z2))
            sec_d.append(ds2[k2])
            sec_z.append(z2[k2])
        assert bm.coarse_zncc == pytest.approx(float(np.median(sec_z)), abs=1e-12)
        good = np.array(sec_z) >= p.min_band_zncc
        assert good.all()  # a textured plane matches everywhere in range
        assert bm.coarse_disparity == float(np.median(np.array(sec_d)[good]))
    # The true disparity, where the range holds it.
    bm = match_band(left, right, None, None, cp, cd, (-110.0, 110.0), 6.0, p, (12.0, 31.0), coarse_only=True)
    assert bm.coarse_disparity == 20.0 and bm.coarse_zncc > 0.95


def test_zncc_with_samples_missing_on_either_side_is_the_direct_one():
    """The ZNCC of templates against shifted rows where samples are missing
    (NaN: outside the image) on the template's side, the right's or both is
    the correlation over the samples finite on both sides, row by row; a row
    with fewer than half the template's samples is NaN."""
    from screwsight.lgs.robust import _zncc_batch

    rng = np.random.default_rng(7)
    K, N, M = 3, 5, 60
    L = rng.normal(100, 20, (K, M))
    R = L[:, None, :] * rng.uniform(0.5, 2.0, (K, N, 1)) + rng.normal(0, 10, (K, N, M))
    L[0, :7] = np.nan
    R[1, 2, 10:25] = np.nan
    R[2, 4, :40] = np.nan  # 20 of 60 left: under half
    z = _zncc_batch(L, R)
    for k in range(K):
        for j in range(N):
            ok = np.isfinite(L[k]) & np.isfinite(R[k, j])
            if ok.sum() < 0.5 * np.isfinite(L[k]).sum():
                assert np.isnan(z[k, j])
                continue
            a, b = L[k, ok] - L[k, ok].mean(), R[k, j, ok] - R[k, j, ok].mean()
            assert z[k, j] == pytest.approx((a @ b) / np.sqrt((a @ a) * (b @ b)), abs=1e-12)
    assert np.isnan(z[2, 4])


def test_zncc_of_float32_samples_with_some_rows_missing_is_the_float64_one():
    """Float32 samples as ``sample_image`` gives them (a bright face, grey
    levels 200 +- 3: the sums of squares cancel to 1 part in 4000), some
    shifts with samples missing and the others whole, with and without
    samples missing in the template: every row's ZNCC is the float64
    correlation over the samples finite on both sides, to 1e-5 (the
    template's squares are float32: 3e-6 here). The rows with nothing
    missing are no exception: with the float32 template's own float32 sums
    (the all-finite case's) they would be about 1e-4 off."""
    from screwsight.lgs.robust import _zncc_batch

    rng = np.random.default_rng(11)
    K, N, M = 4, 9, 700
    L = rng.normal(200.0, 3.0, (K, M)).astype(np.float32)
    R = (L[:, None, :] + rng.normal(0.0, 2.0, (K, N, M))).astype(np.float32)
    L[1, :30] = np.nan  # the template short of some samples
    R[0, 6:, :120] = np.nan  # the largest shifts past the image's side
    R[1, 8, 500:] = np.nan
    R[3, 2, 5:9] = np.nan
    z = _zncc_batch(L, R)
    for k in range(K):
        for j in range(N):
            ok = np.isfinite(L[k]) & np.isfinite(R[k, j])
            a = L[k, ok].astype(float) - L[k, ok].astype(float).mean()
            b = R[k, j, ok].astype(float) - R[k, j, ok].astype(float).mean()
            assert z[k, j] == pytest.approx((a @ b) / np.sqrt((a @ a) * (b @ b)), abs=1e-5), (k, j)


def test_band_match_gives_up_below_a_disparity_no_chunk_can_reach():
    """``match_band``'s ``give_up`` is told a disparity that no chunk it
    accepts reaches, after the coarse stage and again, tighter, after the
    chunks' integer search: on a textured plane every accepted chunk is
    below both (and near the plane's 20.3 px); answering True ends the match
    there, with no disparities."""
    import cv2

    from screwsight.lgs.robust import match_band

    H, W, d0 = 240, 320, 20.3
    left, right = _textured_pair(H, W, d0)
    rgx, rgy = cv2.Sobel(right, cv2.CV_32F, 1, 0, ksize=3, scale=0.125), cv2.Sobel(right, cv2.CV_32F, 0, 1,
                                                                                    ksize=3, scale=0.125)
    p = RobustParams()
    cp, cd = np.array([170.0, 120.0]), np.array([np.cos(0.4), np.sin(0.4)])
    told = []
    bm = match_band(left, right, rgx, rgy, cp, cd, (-110.0, 110.0), 6.0, p, (12.0, 31.0),
                    give_up=lambda ends, d: told.append((ends, d)) or False)
    ok = np.isfinite(bm.disparity)
    assert len(told) == 2 and ok.sum() >= 3
    ends, dmax = told[0]
    assert ends.shape == (len(bm.disparity), 2, 2) and dmax.shape == (len(bm.disparity),)
    assert np.all(bm.disparity[ok] < dmax[ok])
    assert np.all(np.abs(bm.disparity[ok] - d0) < 0.1)
    # The bound is the chunks' search reach (4 px) plus the 1.5 px a chunk may move, not a loose one.
    assert np.all(dmax <= d0 + 1.0 + p.chunk_search_px + 1.5)
    # Then each chunk's integer disparity plus the 1.5 px: every accepted chunk is among them, below.
    ends2, dmax2 = told[1]
    assert len(dmax2) >= ok.sum() and np.all(dmax2 <= d0 + 1.0 + 1.5)
    hit = [k for k in range(len(ends)) if any(np.array_equal(ends[k], e) for e in ends2)]
    assert set(np.flatnonzero(ok)) <= set(hit)
    assert np.all(bm.disparity[ok] < dmax2[[hit.index(k) for k in np.flatnonzero(ok)]])
    # Each chunk's point lies on its stretch of the centre line, between its ends.
    for (e0, e1), q in zip(ends, bm.uv):
        t = (q - e0) @ (e1 - e0) / ((e1 - e0) @ (e1 - e0))
        assert -1e-9 <= t <= 1 + 1e-9 and np.linalg.norm(e0 + t * (e1 - e0) - q) < 1e-9
    cut = match_band(left, right, rgx, rgy, cp, cd, (-110.0, 110.0), 6.0, p, (12.0, 31.0),
                     give_up=lambda ends, d: True)
    assert cut.extras["given_up"] and len(cut.disparity) == 0 and cut.coarse_disparity == bm.coarse_disparity


def test_a_band_set_aside_far_above_the_member_is_not_matched(monkeypatch):
    """A 25 mm strip flush with the slab, 0.12 m above a joist and nearer the
    image centre: refused by the relief test first, it is measured as a
    surface only if it could be below the joist's face less the 30 mm
    margin, which its stereo search cannot reach (its face and edge matches
    give up after their coarse stage). The joist is found with the same line
    as when the strip is measured in full."""
    import screwsight.lgs.locate as loc

    rig = bumblebee2_rig()
    # Looking straight up: the strip's depth is the same along it (tilted, its
    # far end's stereo search reaches below the joist's face and it is measured).
    T = camera_below([0.0, 0.0, Z_FACE], 1.0, tilt_deg=0.0, yaw_deg=10.0)
    zs = Z_FACE + 0.12 - 1e-4
    joist = ([-1.0, 0.04, Z_FACE], [1.0, 0.04, Z_FACE], 0.025, 190)
    strip = ([-1.0, -0.005, zs], [1.0, -0.005, zs], 0.025, 200)
    L, R = render_pair(rig, T, [joist, strip], z_face=Z_FACE, seed=5, face_texture=30.0)
    calls = []
    match_band = loc.match_band

    def recording(*a, **kw):
        out = match_band(*a, **kw)
        calls.append((kw.get("give_up") is not None, bool(out.extras.get("given_up"))))
        return out

    monkeypatch.setattr(loc, "match_band", recording)
    res = locate_member(L, R, rig, T, method="robust", horizontal=True)
    assert res.ok, res.reason
    e = member_errors(res.member, member(joist[0], joist[1]), T, horizontal=True)
    assert e["lateral_m"] < 0.003 and abs(e["height_m"]) < 0.003, e
    # The strip's face and its edges' band (the face's fallback) both gave up.
    assert sum(given for _, given in calls) == 2, calls
    # Measured in full (never giving up), the strip changes nothing.
    monkeypatch.setattr(loc, "_above_at", lambda *a: False)
    calls.clear()
    full = locate_member(L, R, rig, T, method="robust", horizontal=True)
    assert not any(given for _, given in calls)
    assert np.array_equal(full.member.point, res.member.point) and full.member.width_m == res.member.width_m


def test_above_at_bounds_the_heights_of_a_segment_below_a_disparity():
    """``_above_at``: every point of an image segment at any disparity under
    ``d`` is above ``z`` exactly when both ends at ``d`` are (the camera looks
    up; height rises with distance along each ray and is linear along the
    segment at one disparity)."""
    from screwsight.lgs.locate import _above_at, _Geometry

    rig = bumblebee2_rig()
    T = camera_below([0.0, 0.0, Z_FACE], 1.0, tilt_deg=8.0, yaw_deg=25.0, roll_axis=0.4)
    geom = _Geometry(rig, T)
    seg = np.array([[100.0, 60.0], [540.0, 420.0]])
    d = 50.0
    zmin = geom.points(seg, np.full(2, d))[:, 2].min()
    assert _above_at(geom, zmin - 0.01, seg[None], [d]) and not _above_at(geom, zmin + 0.01, seg[None], [d])
    # Several segments: all of them must be above.
    far = np.array([[300.0, 200.0], [340.0, 240.0]])
    assert not _above_at(geom, zmin - 0.01, np.stack([far, seg]), [d, 80.0])
    t = np.linspace(0, 1, 50)[:, None]
    uv = seg[0] + t * (seg[1] - seg[0])
    for dd in (49.9, 45.0, 30.0, 5.0):
        assert np.all(geom.points(uv, np.full(len(uv), dd))[:, 2] > zmin - 1e-9)
    # A camera looking down sees nothing "from below": never given up.
    T_down = T.copy()
    T_down[:3, :3] = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    assert not _above_at(_Geometry(rig, T_down), -10.0, seg[None], [d])


def _valley_face_view(line_mm: float = 4.0, dist: float = 1.0):
    """A 25 mm face (150) ending on one side in a dark line ``line_mm`` wide (95: a bend strip and the
    flange, shaded away from the light) against a slab as bright as the face (135-175), on the other in a
    step to a dark band on the slab (85): scene 6's morning teach view.

    Returns ``(rig, member, T, left, right)``."""
    m = member([-1.0, -0.6, Z_FACE], [1.0, 0.7, Z_FACE])
    ax = (m.end - m.start) / np.linalg.norm(m.end - m.start)
    lat = np.cross([0.0, 0.0, 1.0], ax)
    T = camera_below((m.start + m.end) / 2 + 0.004 * lat, dist, tilt_deg=4.0, yaw_deg=30.0, roll_axis=0.5)
    line = -(m.width / 2 - line_mm / 2e3) * lat - [0.0, 0.0, 2e-4]  # on the face, drawn over it
    dark = 0.1 * lat + [0.0, 0.0, 0.12 - 1e-4]  # on the slab, from under the face's centre outward
    L, R = render_pair(rig := bumblebee2_rig(), T, [(m.start + line, m.end + line, line_mm / 1e3, 95),
                                                    (m.start, m.end, m.width, 150),
                                                    (m.start + dark, m.end + dark, 0.2, 85)],
                       z_face=Z_FACE, seed=5, slab_level=(135, 175), face_texture=20.0)
    return rig, m, T, L, R


@pytest.mark.slow
def test_a_face_ending_in_a_dark_line_against_a_bright_slab_is_found():
    """The dark line's inner flank, where the face's gradient maximum is, lies inside the face by half the
    line and the blur: the face measured 19.7 mm (refused, under 25 mm - 20 %) and the member was not found
    (scene 6's teach view, docs/lgs.md step 5). Its edge is moved onto the line's centre: 22.8 mm, half the
    line inside the face's 25 mm."""
    rig, m, T, L, R = _valley_face_view()
    res = locate_member(L, R, rig, T, method="robust", horizontal=True)
    assert res.ok, res.reason
    assert 22.0e-3 < res.member.width_m < 25.5e-3
    e = member_errors(res.member, m, T, horizontal=True)
    assert e["angle_deg"] < 0.1 and abs(e["lateral_m"]) < 1.5e-3 and abs(e["height_m"]) < 1.5e-3, e


def test_face_boundary_moves_an_edge_onto_a_thin_line_and_leaves_a_step():
    """``face_boundary``: a face's edge that is the inner flank of a dark line 3 px wide against a side as
    bright as the face moves onto the line's centre (within 0.3 px); a plain step edge, and an edge whose
    dark line beyond is wider than ``valley_px`` allows, stay where they are."""
    import cv2

    from screwsight.lgs.robust import EdgeLine, face_boundary

    H, W = 200, 400
    v = np.arange(H)[:, None] + np.zeros((1, W))
    # The slab 160 above row 90, a dark line 95 on rows 90-92 (89.5-92.5 px, centre 91), the face 150 on
    # rows 93-103, dark below.
    img = np.where(v < 90, 160.0, np.where(v < 93, 95.0, np.where(v < 104, 150.0, 90.0)))
    img = cv2.GaussianBlur(img, (0, 0), 0.7)
    f, gx, gy = _gradients(img.astype(np.float32), 1.0)
    p = RobustParams()
    up = refine_edge(EdgeLine(np.array([0.0, 93.0]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), 20.0, 380.0,
                              360.0, 10.0), gx, gy, p)
    low = refine_edge(EdgeLine(np.array([0.0, 104.0]), np.array([1.0, 0.0]), np.array([0.0, -1.0]), 20.0, 380.0,
                               360.0, 10.0), gx, gy, p)
    assert up.p[1] > 92.0  # the line's inner flank, not its centre
    moved = face_boundary(up, np.array([0.0, -1.0]), gx, gy, p)
    assert abs(moved.p[1] - 91.0) < 0.3 and np.allclose(moved.d, up.d) and np.allclose(moved.n, up.n)
    assert face_boundary(low, np.array([0.0, 1.0]), gx, gy, p) is low
    wide = np.where(v < 84, 160.0, np.where(v < 93, 95.0, np.where(v < 104, 150.0, 90.0)))
    f, gx, gy = _gradients(cv2.GaussianBlur(wide, (0, 0), 0.7).astype(np.float32), 1.0)
    assert face_boundary(refine_edge(up, gx, gy, p), np.array([0.0, -1.0]), gx, gy, p).p[1] > 92.0


def test_a_wide_band_is_searched_at_a_fixed_count_of_offsets_across(monkeypatch):
    """A band 80 px wide (a pair of edges far apart, or a member very near) is
    sampled at ``COARSE_ACROSS_SAMPLES`` offsets across it, not every 0.5 px
    (161): a quarter of the samples, the same disparity on a textured plane."""
    import screwsight.lgs.robust as rb

    H, W, d0 = 240, 320, 20.3
    left, right = _textured_pair(H, W, d0)
    p = RobustParams()
    cp, cd = np.array([170.0, 120.0]), np.array([np.cos(0.4), np.sin(0.4)])
    sizes = []
    sample_image = rb.sample_image

    def counting(img, pts):
        out = sample_image(img, pts)
        sizes.append(out.size)
        return out

    monkeypatch.setattr(rb, "sample_image", counting)
    bm = rb.match_band(left, right, None, None, cp, cd, (-60.0, 60.0), 40.0, p, (12.0, 31.0), coarse_only=True)
    assert bm.coarse_disparity == 20.0 and bm.coarse_zncc > 0.95
    along = len(np.arange(-60.0, 60.0 + 1e-9, p.coarse_along_px))  # one section of 120 px
    assert sizes[0] == along * rb.COARSE_ACROSS_SAMPLES  # the left band's samples
    sizes.clear()
    narrow = rb.match_band(left, right, None, None, cp, cd, (-60.0, 60.0), 6.0, p, (12.0, 31.0), coarse_only=True)
    assert narrow.coarse_disparity == 20.0 and sizes[0] == along * 25  # every 0.5 px across 12 px
