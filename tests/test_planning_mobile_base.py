"""The optional mobile base: a pass longer than the arm's reach, from several base stations."""

import json

import numpy as np
import pytest

from screwsight.cli import main
from screwsight.planning.ik import PA10Arm
from screwsight.planning.mobile_base import plan_pass_mobile
from screwsight.member import MemberEstimate as Member
from screwsight.planning.trajectory import plan_pass

_d = np.array([0.8, 0.6, 0.0])
MEMBERS = {
    "along_x": Member(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025),
    "turned": Member(np.array([0.0, 0.2, 1.5]), _d / np.linalg.norm(_d), 0.025),
}


@pytest.fixture(scope="module")
def arm():
    return PA10Arm(dof=7)


@pytest.mark.parametrize("name", sorted(MEMBERS))
def test_mobile_base_covers_a_long_stretch(arm, name):
    m = MEMBERS[name]
    single = plan_pass(m, arm)
    mp = plan_pass_mobile(m, arm, (-0.6, 2.5))
    assert single.length_m < 1.2 < 3.0 < mp.length_m  # beyond one station's reach
    assert len(mp.stations) >= 3
    # One grid over all stations: spacing exactly 1/N, the stretch covered to within one step.
    P = np.array([T[:3, 3] for T in mp.waypoints])
    np.testing.assert_allclose(np.linalg.norm(np.diff(P, axis=0), axis=1), 1 / 30, atol=1e-12)
    assert mp.lambdas[0] < -0.6 + 1 / 30 and mp.lambdas[-1] > 2.5 - 1 / 30
    # Still the pass: parallel to the member and 0.3 m below its face.
    rel = P - m.point
    np.testing.assert_allclose(np.linalg.norm(rel - np.outer(rel @ m.direction, m.direction), axis=1), 0.3, atol=1e-9)
    for j, st in enumerate(mp.stations):
        T = st.T_base_station
        # The base drives on the floor, along the member, without turning.
        np.testing.assert_array_equal(T[:3, :3], np.eye(3))
        assert T[2, 3] == 0.0
        h = m.direction[:2] / np.linalg.norm(m.direction[:2])
        assert abs(T[0, 3] * h[1] - T[1, 3] * h[0]) < 1e-12
    # The camera is where the station's arm puts it.
    for T, q, j in zip(mp.waypoints, mp.joints, mp.station_of):
        F = mp.stations[j].T_base_station @ arm.fk(q)
        assert np.linalg.norm(F[:3, 3] - T[:3, 3]) < 1e-4
        assert np.arccos(np.clip((np.trace(F[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1)) < np.radians(0.01)
    assert mp.station_of == sorted(mp.station_of)


def test_mobile_base_drives_back_for_a_stretch_behind_its_reach(arm):
    """A stretch centred on the base reaches behind station 0's workspace: the base drives back first."""
    m = MEMBERS["along_x"]
    reach_start = plan_pass(m, arm).lambda_range[0]
    assert reach_start > -1.55  # the stretch starts behind what the arm reaches from here
    mp = plan_pass_mobile(m, arm, (-1.55, 1.55))
    assert not [c for c in mp.cut if c["side"] == "start"]
    assert mp.lambdas[0] < -1.55 + 1 / 30 and mp.lambdas[-1] > 1.55 - 1 / 30
    s0 = mp.stations[0].T_base_station[:3, 3]
    assert s0[0] < 0 and abs(s0[1]) < 1e-12 and abs(s0[2]) < 1e-12  # back along the member, on the floor
    P = np.array([T[:3, 3] for T in mp.waypoints])
    np.testing.assert_allclose(np.linalg.norm(np.diff(P, axis=0), axis=1), 1 / 30, atol=1e-12)


def test_mobile_base_runs_out_of_stations(arm):
    mp = plan_pass_mobile(MEMBERS["along_x"], arm, (-0.6, 5.0), max_stations=2)
    assert len(mp.stations) == 2
    assert mp.cut and mp.cut[-1]["side"] == "end" and "2 base stations" in mp.cut[-1]["reason"]
    assert mp.lambdas[-1] < 5.0


def test_cli_mobile_base(tmp_path, capsys):
    mj = tmp_path / "m.json"
    mj.write_text(json.dumps({"status": "ok", "member": MEMBERS["along_x"].to_json()}))
    out = tmp_path / "mob.json"
    assert main(["plan", "--member", str(mj), "--mobile-base", "--lambda-range", "-0.5", "2",
                 "--images-per-m", "10", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["status"] == "ok" and len(doc["stations"]) >= 2
    assert len((tmp_path / "mob.csv").read_text().splitlines()) == len(doc["waypoints"]) + 1
    assert main(["plan", "--member", str(mj), "--mobile-base", "--out", str(out)]) == 2
    assert "--lambda-range" in capsys.readouterr().err
