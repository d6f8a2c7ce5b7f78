"""The Fig. 6-8 experiment commands run end to end on a tiny simulated pass."""

from __future__ import annotations

import csv

import pytest


@pytest.mark.slow
def test_fig7_smoke(tmp_path):
    from screwsight.cli import main

    rc = main(["experiment", "fig7", "--images-per-m", "10", "--lightings", "night", "--length", "0.2",
               "--member", "gt", "--out", str(tmp_path)])
    assert rc == 0
    rows = list(csv.DictReader((tmp_path / "fig7.csv").open()))
    assert [r["method"] for r in rows] == ["paper", "ours"]
    for r in rows:
        assert int(r["images"]) == 3  # 0.2 m at 10 images per metre: 3 waypoints
        assert int(r["tp"]) >= 0 and int(r["fp"]) >= 0
        assert r["member"] == "ground truth"
    # at night the heads are the brightest spots: Eq. 1 keeps at least one candidate in the strip per image
    paper = rows[0]
    assert int(paper["tp"]) + int(paper["fp"]) >= 3
    assert (tmp_path / "fig7.png").stat().st_size > 10_000


@pytest.mark.slow
def test_pass_independent_of_worlds_and_passes_before():
    """A pass's images and 3D map do not depend on what the process simulated before.

    Regression test for the fig7 anomalies (a scene mapping 0 true screws in a
    multi-scene run): another scene's World opened, used and closed, and both
    detectors run on its pass, must leave the next scene's bytes and map unchanged.
    """
    import numpy as np

    from screwsight.evaluate._screwpass import PassSimulator, run_methods

    def one(seed):
        sim = PassSimulator(seed, "night")
        member, _ = sim.member("gt")
        frames = sim.frames(10, 0.2)
        res = run_methods(frames, sim.rig, member)
        sim.close()
        imgs = np.stack([np.stack([f.left, f.right]) for f in frames])
        return imgs, {m: [s.position for s in r.screws] for m, r in res.items()}

    alone_imgs, alone_map = one("default")
    one(3)  # another scene in between: its world opened and closed, its pass detected and fused
    after_imgs, after_map = one("default")
    assert np.array_equal(alone_imgs, after_imgs)
    for m in alone_map:
        assert np.array_equal(np.array(alone_map[m]), np.array(after_map[m]))


def test_the_arm_flight_is_the_planned_pass_as_the_pa10_flies_it():
    """``--flight arm``: the PA-10's pass along the detectors' line, 0.3 m below it, with the servo error."""
    import numpy as np

    from screwsight.evaluate._screwpass import PassSimulator
    from screwsight.member import MemberEstimate

    sim = PassSimulator("default", "morning")
    try:
        g = MemberEstimate.from_any(sim.member_gt)
        # a line 2 mm beside the truth, as a locator's: the arm follows it, not the truth
        est = MemberEstimate(g.point + np.cross([0, 0, 1.0], g.direction) * 0.002, g.direction, g.width_m)
        Ts = sim.poses(10, 1.0, flight="arm", member=est)
        again = sim.poses(10, 1.0, flight="arm", member=est)
    finally:
        sim.close()
    P = np.array([T[:3, 3] for T in Ts])
    assert 9 <= len(P) <= 11  # 10 images over 1 m, as far as the arm reaches
    rel = P - est.point
    off = rel - np.outer(rel @ est.direction, est.direction)
    # 0.3 m below the estimated line to the servo error (1e-4 rad a joint: well under a millimetre here)
    np.testing.assert_allclose(off[:, 2], -0.3, atol=1e-3)
    assert np.abs(np.linalg.norm(off[:, :2], axis=1)).max() < 1e-3
    np.testing.assert_allclose(np.diff(rel @ est.direction), 0.1, atol=1e-3)
    # not the ideal pass: the servo error moves each image, and the same draw comes again
    assert np.abs(off[:, 2] + 0.3).max() > 1e-6
    assert all(np.array_equal(a, b) for a, b in zip(Ts, again))
