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
    res = locate_member(left, right, rig, T, method="robust", horizontal=True)
    n_near = len(calls)
    calls.clear()
    old = locate_member(left, right, rig, T, method="robust", horizontal=True,
                        params=RobustParams(aim_centre_frac=RobustParams().max_centre_frac))
    assert res.ok and old.ok, (res.reason, old.reason)
    assert np.array_equal(res.member.point, old.member.point) and res.member.width_m == old.member.width_m
    e = member_errors(res.member, member, T, horizontal=True)
    assert classify(e, spacing) == "ok" and e["lateral_m"] < 0.003, e
    assert 3 * n_near <= len(calls), (n_near, len(calls))


@pytest.mark.slow
def test_a_second_locate_reuses_the_first_ones_memory(tmp_path):
    """Seed 0, case B, run 4 (the slowest run of Table 1: 15 bands matched),
    in a fresh process that calls :func:`screwsight.runtime.keep_freed_memory`
    (as the ``screwsight`` command does): after two locates the next one of
    the same pair finds the memory of its temporary arrays already mapped:
    under 100 pages fault in (4-8 measured). With glibc's defaults the larger
    temporaries (the stereo searches' 0.1-6 MB) come from fresh mmaps or a
    heap trimmed after each free: about 1100 pages of 4 kB faulted in
    (zero-filled by the kernel) per locate of this pair (4300 measured on 21
    Dec 2026). (The second locate alone faulted 9-107 pages in, by where the
    first one's blocks fell: the length of the temporary folder's path in
    the script moved it.)"""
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
        "locate_member(*args, horizontal=True)\n"
        "n = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
        "ok = locate_member(*args, horizontal=True).ok\n"
        "print(ok, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - n)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "True" and int(out[1]) < 100, out
