"""Never a made-up line: Table 1's "found" includes the height, and the locator
refuses a member-like band high above a surface it measured near the centre."""

import numpy as np
import pytest

from screwsight.evaluate.table1 import (WRONG_HEIGHT_M, capture_run, classify, format_markdown, summarise)
from screwsight.lgs import locate_member, member_errors
from screwsight.sim.scene import CARRYING_DEPTH_M, JOIST_DEPTH_M


def test_a_line_off_the_lgs_frame_is_not_found_in_table1():
    # The frame's depth at a joist: the joist and the carrying channel above it.
    assert WRONG_HEIGHT_M == pytest.approx(JOIST_DEPTH_M + CARRYING_DEPTH_M)
    spacing = 0.303
    # Seed 1, case B, run 11 before the locator's fix: a band on the slab,
    # 141 mm beside the target (under half the spacing) and 607 mm above it.
    assert classify({"angle_deg": 0.033, "lateral_m": 0.141, "height_m": 0.607}, spacing) == "wrong_height"
    assert classify({"angle_deg": 0.3, "lateral_m": 0.02, "height_m": -0.060}, spacing) == "wrong_height"
    assert classify({"angle_deg": 0.3, "lateral_m": 0.02, "height_m": 0.055}, spacing) == "ok"
    assert classify({"angle_deg": 0.3, "lateral_m": 0.16, "height_m": 0.0}, spacing) == "wrong_member"
    assert classify({"angle_deg": 25.0, "lateral_m": 0.0, "height_m": 0.0}, spacing) == "wrong_member"


def test_table1_summary_counts_3d_off_runs_apart_and_averages_only_the_found():
    def row(status, h):
        return {"case": "B", "method": "paper", "status": status, "angle_deg": 1.0 if status == "ok" else 0.5,
                "lateral_mm": 2.0, "height_mm": h, "time_ms": 90.0}

    rows = [row("ok", 10.0), row("ok", -30.0), row("wrong_height", 400.0), row("not_found", "")]
    rows[-1].update(angle_deg="", lateral_mm="")
    (s,) = summarise(rows)
    assert (s["runs"], s["found"], s["off_3d"]) == (4, 2, 1)
    assert s["height_mean_abs"] == pytest.approx(20.0) and s["angle_avg"] == pytest.approx(1.0)
    md = format_markdown([s], 0, 1.0)
    assert "| found | 3D off |" in md and "| B | paper | 2/4 | 1 |" in md
    assert f"{WRONG_HEIGHT_M * 1e3:.0f} mm" in md


@pytest.mark.slow
def test_a_band_on_the_slab_above_a_measured_joist_face_is_refused():
    """Seed 1, case B, run 11: the only member-like candidate is a band on the
    slab 0.6 m above the joists (a "double joist" of 45 mm by its depth, with
    something farther on one side); the target joist's face was measured at
    its true height but paired at a wrong width (17 mm). The locator says
    not_found instead of the slab line: the band, the partner search's pair
    whose centre line passes 54 px from the image centre, is outside where
    the operator aims (``aim_centre_frac``, 48 px) and never a candidate;
    searched for as far out as the Hough edges' pairs are (96 px), it is one
    and the lowest-surface rule refuses it. Run 8 of the same case has a
    false in-range match 0.1 m BELOW the joists (it matches better farther
    away): that is no surface, and the joist is still found."""
    from screwsight.lgs.robust import RobustParams

    for k, expect in ((11, "not_found"), (8, "ok")):
        left, right, rig, T, member, spacing, *_ = capture_run("B", k, seed=1)
        res = locate_member(left, right, rig, T, method="robust", horizontal=True)
        assert res.status == expect, (k, res.reason)
        if expect == "not_found":
            assert "no member-like candidate passed the stereo checks" in res.reason, res.reason
            wide = locate_member(left, right, rig, T, method="robust", horizontal=True,
                                 params=RobustParams(aim_centre_frac=RobustParams().max_centre_frac))
            assert wide.status == "not_found", wide.reason
            assert "above a surface measured near the image centre" in wide.reason
            # The slab is 0.3-0.8 m above the joists in these scenes.
            gap = float(wide.reason.split("candidates are ")[1].split(" m")[0])
            assert 0.3 <= gap <= 0.8
        else:
            e = member_errors(res.member, member, T, horizontal=True)
            assert classify(e, spacing) == "ok" and e["lateral_m"] < 0.003 and abs(e["height_m"]) < 0.003, e


@pytest.mark.slow
def test_pairs_too_wide_to_measure_do_not_take_the_tries():
    """Seed 1, case C, run 9: the joist is the sixth pair of the partner
    search; before it two pairs 90-120 px wide (a 50 mm face would have to
    be nearer than the 0.25 m the stereo search covers) took two of the six
    tries and the run was not found. Not paired at all now, the joist is
    found, on the target."""
    from screwsight.lgs.locate import DEPTH_RANGE_M, BAND_PRIOR, _Geometry, _measurable_width_px

    left, right, rig, T, member, spacing, *_ = capture_run("C", 9, seed=1)
    w_max = _measurable_width_px(_Geometry(rig, T), (0.025, 0.05))
    # The coarse band search starts at BAND_PRIOR[0] * B * w / 0.05: past the
    # largest disparity searched (the nearest depth) beyond w_max.
    d_max = rig.f_rect_px * rig.baseline_m / DEPTH_RANGE_M[0]
    assert BAND_PRIOR[0] * rig.baseline_m * w_max / 0.05 == pytest.approx(d_max)
    assert 100.0 < w_max < 120.0
    res = locate_member(left, right, rig, T, method="robust", horizontal=True)
    assert res.ok, res.reason
    e = member_errors(res.member, member, T, horizontal=True)
    assert classify(e, spacing) == "ok" and e["lateral_m"] < 0.003 and abs(e["height_m"]) < 0.003, e


def test_a_double_joist_at_1_m_is_located_on_its_centre_line():
    """Seed 1, case C, run 8: a double joist 23 px wide whose face holds its two
    screw rows as lines 5-6 px inside its edges. Its own pair was refused by
    the "nothing between" test (two lines between), and one row's line with
    one edge measured as a joist, 27.4 mm, 11.1 mm beside the double's centre
    line. With the weaker lines between left out from 20 px (``inner_lines_px``;
    25 px before) the double is paired and returned on its centre line."""
    from screwsight.lgs.robust import RobustParams

    left, right, rig, T, member, spacing, *_ = capture_run("C", 8, seed=1)
    res = locate_member(left, right, rig, T, method="robust", horizontal=True)
    assert res.ok, res.reason
    e = member_errors(res.member, member, T, horizontal=True)
    assert classify(e, spacing) == "ok" and e["lateral_m"] < 0.003 and abs(e["height_m"]) < 0.003, e
    assert res.member.width_m > 0.04  # the double joist's face, not a joist-wide part of it
    old = locate_member(left, right, rig, T, method="robust", horizontal=True, params=RobustParams(inner_lines_px=25.0))
    e_old = member_errors(old.member, member, T, horizontal=True)
    assert e_old["lateral_m"] > 0.01 and old.member.width_m < 0.03, e_old


def test_inner_line_pairs_do_not_take_the_tries_of_the_other_pairs():
    """Seed 5, case B, run 14: two pairs 39 and 51 px wide, formed only because
    the "nothing between" test leaves out the weaker edges between in a pair
    25 px or wider, as then (a face near the camera shows its inner lines), came
    before the joist's 14 px pair and took two of the six tries; the run
    was not found. Tried after the other pairs of their ring, with tries of
    their own, they leave the joist found, on the target."""
    from screwsight.lgs.robust import RobustParams, find_edges, find_pairs

    left, right, rig, T, member, spacing, *_ = capture_run("B", 14, seed=5)
    res = locate_member(left, right, rig, T, method="robust", horizontal=True)
    assert res.ok, res.reason
    e = member_errors(res.member, member, T, horizontal=True)
    assert classify(e, spacing) == "ok" and e["lateral_m"] < 0.003 and abs(e["height_m"]) < 0.003, e
    # The view does hold such pairs, each inner_lines_px or wider.
    import cv2

    gl = rig.rectify(*(cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in (left, right)))[0]
    inner = [p for p in find_pairs(find_edges(gl), RobustParams()) if p.inner_lines]
    assert inner and all(p.width_px >= RobustParams().inner_lines_px for p in inner)


@pytest.mark.slow
def test_pairs_beyond_where_the_operator_aims_are_tried_last(monkeypatch):
    """Seed 0, case B, run 15: the four clean pairs of the Hough edges have
    their centre lines 69-93 px from the image centre (within the 96 px of
    ``max_centre_frac``, beyond the 48 px of ``aim_centre_frac``); the member
    is a pair with a bent edge 1.3 px from it. Tried where the operator aims
    first, the member is verified before any of the far pairs is measured:
    the same line, a third of the band searches."""
    import screwsight.lgs.locate as loc
    from screwsight.lgs.robust import RobustParams

    left, right, rig, T, member, spacing, *_ = capture_run("B", 15, seed=0)
    calls = []
    match_band = loc.match_band

    def counting(*a, **kw):
        calls.append(a[4])
        return match_band(*a, **kw)

    monkeypatch.setattr(loc, "match_band", counting)
    # The candidates' band searches, not the strips matched once a member is
    # verified (``_strip_heights``: a stage of its own, after the tries) nor
    # the strips inside the edges of a band that passed the relief test
    # (``_edge_behind_m``: two per such band, whichever ring it is in).
    monkeypatch.setattr(loc, "_strip_heights", lambda *a, **kw: [])
    monkeypatch.setattr(loc, "_edge_behind_m", lambda *a, **kw: None)
    res = locate_member(left, right, rig, T, method="robust", horizontal=True)
    n_near = len(calls)
    calls.clear()
    wide = RobustParams().max_centre_frac  # no aim: both rings as wide as the gate
    old = locate_member(left, right, rig, T, method="robust", horizontal=True,
                        params=RobustParams(aim_centre_frac=wide, aim_ring_frac=wide))
    assert res.ok and old.ok, (res.reason, old.reason)
    assert np.array_equal(res.member.point, old.member.point) and res.member.width_m == old.member.width_m
    e = member_errors(res.member, member, T, horizontal=True)
    assert classify(e, spacing) == "ok" and e["lateral_m"] < 0.003, e
    assert 3 * n_near <= len(calls), (n_near, len(calls))


@pytest.mark.slow
def test_pairs_beyond_the_teach_poses_aim_wait_for_the_partner_search(monkeypatch):
    """Seed 0, case B, run 4: the member is a partner pair whose centre line is
    0.6 px from the image centre; the Hough edges' pairs are stripes on the
    slab, five of them with their centre lines 29-42 px off (beyond the
    teach poses' 40 mm at 0.9 m, 20.3 px: ``aim_ring_frac``'s 24 px; within
    the 48 px of ``aim_centre_frac``). Tried ring by ring, the partner
    search comes before them, and once the member is found they lie beyond
    it plus ``ambiguity_px``: no pair beyond 24 px is measured (with one
    ring of 48 px, as before, all five were), the same line."""
    import screwsight.lgs.locate as loc
    from screwsight.lgs.robust import RobustParams

    left, right, rig, T, member, spacing, *_ = capture_run("B", 4, seed=0)
    H, W = left.shape[:2]
    centre = np.array([(W - 1) / 2.0, (H - 1) / 2.0])
    tried = []  # centre-line distance (px) of each pair measured (its two edges refined again)
    refine_edges = loc.refine_edges

    def recording(edges, *a, **kw):
        ea, eb = edges
        oa = float(ea.offset(centre[None])[0])
        ob = float(eb.offset(centre[None])[0]) * float(np.sign(ea.n @ eb.n))
        tried.append(abs(oa + ob) / 2.0)
        return refine_edges(edges, *a, **kw)

    monkeypatch.setattr(loc, "refine_edges", recording)
    res = locate_member(left, right, rig, T, method="robust", horizontal=True)
    near = list(tried)
    tried.clear()
    one_ring = RobustParams(aim_ring_frac=RobustParams().aim_centre_frac)
    old = locate_member(left, right, rig, T, method="robust", horizontal=True, params=one_ring)
    assert res.ok and old.ok, (res.reason, old.reason)
    assert np.array_equal(res.member.point, old.member.point) and res.member.width_m == old.member.width_m
    e = member_errors(res.member, member, T, horizontal=True)
    assert classify(e, spacing) == "ok" and e["lateral_m"] < 0.003, e
    ring_px = RobustParams().aim_ring_frac * H
    assert max(near) < ring_px, near
    # Five stripes' pairs there (six since a pair 20 px wide or more counts
    # only the edges between as strong as its own: ``inner_lines_px``).
    assert sum(24.0 < d <= 48.0 for d in tried) >= 5, tried


@pytest.mark.slow
def test_bands_set_aside_far_above_the_member_are_not_matched(monkeypatch):
    """Seed 3, case B, run 9: four stripes on the slab near the centre (coarse
    disparity 37-38 px) are refused by the relief test and set aside; the
    member is found at 56 px, 0.4 m lower. Whether a set-aside band is a
    surface under the member (the lowest-surface rule) needs its face
    matched only where its disparity can reach below the member less
    ``above_margin_m``: 38 + 6 (the face match's range) + 4 + 1.5 (a
    chunk's search and reach) = 49.5 px cannot, so none of the four is
    matched (before, each took a face match and an edges match that gave
    up after their coarse stage: eight calls)."""
    import screwsight.lgs.locate as loc

    left, right, rig, T, member, spacing, *_ = capture_run("B", 9, seed=3)
    match_band, above_at = loc.match_band, loc._above_at
    measured, bounds = [], []

    def recording_match(*a, **kw):
        if kw.get("give_up") is not None:
            measured.append(a[6])
        return match_band(*a, **kw)

    def recording_bound(geom, z_m, ends, d_px):
        out = above_at(geom, z_m, ends, d_px)
        bounds.append((np.asarray(d_px).tolist(), out))
        return out

    monkeypatch.setattr(loc, "match_band", recording_match)
    monkeypatch.setattr(loc, "_above_at", recording_bound)
    res = locate_member(left, right, rig, T, method="robust", horizontal=True)
    assert res.ok, res.reason
    e = member_errors(res.member, member, T, horizontal=True)
    assert classify(e, spacing) == "ok" and e["lateral_m"] < 0.003, e
    assert res.extras["disparity"] > 50.0
    assert measured == [], measured
    assert len(bounds) == 4 and all(out and d[0] < 50.0 for d, out in bounds), bounds


@pytest.mark.slow
def test_a_second_locate_reuses_the_first_ones_memory(tmp_path):
    """Seed 0, case B, run 4 (the slowest run of Table 1), in a fresh process
    that calls :func:`screwsight.runtime.keep_freed_memory` (as the
    ``screwsight`` command does): after one locate the next ones of the same
    pair find the memory of their temporary arrays already mapped: a median
    of under 100 pages fault in over five locates. With glibc's defaults the
    larger temporaries (the stereo searches' 0.1-6 MB) come from fresh mmaps
    or a heap trimmed after each free: 1600-3300 pages of 4 kB faulted in
    (zero-filled by the kernel) per locate of this pair. The heap may still
    grow in one of them (150-370 pages: glibc's free chunks are too scattered
    for an array; since the ring order of 21 Dec 2026 the second locate of
    this pair does so, the later ones fault 2-30 pages), hence the median."""
    import subprocess
    import sys

    from screwsight.runtime import keep_freed_memory

    if not keep_freed_memory():
        pytest.skip("not glibc: the allocator is left as it is")
    left, right, rig, T, *_ = capture_run("B", 4, seed=0)
    np.savez(tmp_path / "b4.npz", left=left, right=right, T=T)
    code = (
        "import resource, sys, numpy as np\n"
        "from screwsight.lgs import locate_member\n"
        "from screwsight.runtime import keep_freed_memory\n"
        "keep_freed_memory()\n"
        "from screwsight.sim.camera import bumblebee2_rig\n"
        f"f = np.load({str(tmp_path / 'b4.npz')!r})\n"
        "args = (f['left'], f['right'], bumblebee2_rig(), f['T'])\n"
        "locate_member(*args, horizontal=True)\n"
        "faults, ok = [], True\n"
        "for _ in range(5):\n"
        "    n = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
        "    ok &= locate_member(*args, horizontal=True).ok\n"
        "    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - n)\n"
        "print(ok, int(np.median(faults)), *faults)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "True" and int(out[1]) < 100, out
