"""The member line shared by the locator, the planner and the screw detector; its file format."""

import numpy as np
import pytest

from screwsight.groundtruth import Member
from screwsight.member import MemberEstimate, MemberFileError, NoMemberError, load_member_json


def test_member_json_errors(tmp_path):
    p = tmp_path / "m.json"
    p.write_text('{"status": "ok", "member": {"point": [0, 0], "direction": [1, 0, 0], "width": 0.025}}')
    with pytest.raises(MemberFileError, match=r"m\.json: member\.point"):
        load_member_json(p)
    p.write_text('{"member": {"point": [0, 0, 1.5], "width": 0.025}}')
    with pytest.raises(MemberFileError, match="'direction'"):
        load_member_json(p)
    p.write_text("{not json")
    with pytest.raises(MemberFileError, match="not JSON"):
        load_member_json(p)
    p.write_text('{"status": "not_found", "member": null, "reason": "no member in view"}')
    with pytest.raises(NoMemberError):
        load_member_json(p)
    p.write_text('{"point": [0, 0, 1.5], "direction": [2, 0, 0], "width": 0.025}')
    m = load_member_json(p)
    np.testing.assert_allclose(m.direction, [1, 0, 0])
    # a member has a face: width 0 is no strip to detect screws on
    p.write_text('{"point": [0, 0, 1.5], "direction": [1, 0, 0], "width": 0}')
    with pytest.raises(MemberFileError, match=r"m\.json.*width: must be > 0"):
        load_member_json(p)



def test_from_any_normalises_estimates_dicts_and_ground_truth():
    est = MemberEstimate.from_any({"point": [0, 0, 1.5], "direction": [0, 3, 0], "width_m": 0.025})
    np.testing.assert_allclose(est.direction, [0, 1, 0])
    assert est.width_m == 0.025
    gt = Member(4, "joist", np.array([-1.0, 0.2, 1.5]), np.array([1.0, 0.2, 1.5]), 0.025, 0.019)
    m = MemberEstimate.from_any(gt)
    np.testing.assert_allclose(m.point, [0, 0.2, 1.5])
    np.testing.assert_allclose(m.direction, [1, 0, 0])
    back = MemberEstimate.from_json(m.to_json())
    np.testing.assert_array_equal(back.point, m.point)
    with pytest.raises(MemberFileError, match="direction: zero vector"):
        MemberEstimate.from_any({"point": [0, 0, 1.5], "direction": [0, 0, 0], "width": 0.025})


@pytest.mark.parametrize("direction", [(1, 0, 0), (0.6, 0.8, 0), (1, 1, 0.3), (0.2, -1, -0.5)])
def test_member_axes_are_a_right_handed_frame_with_the_face_normal_up(direction):
    m = MemberEstimate(np.zeros(3), np.asarray(direction, float) / np.linalg.norm(direction), 0.025)
    R = m.R_base_member()
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R[:, 0], m.direction, atol=1e-12)
    # z is the normal nearest base +z: no other unit normal of the member has a larger z component.
    best = np.sqrt(1.0 - m.direction[2] ** 2)
    assert R[2, 2] == pytest.approx(best, abs=1e-12)


def test_steep_member_has_no_face():
    from screwsight.member import MAX_MEMBER_TILT_DEG, SteepMemberError

    e = np.radians(MAX_MEMBER_TILT_DEG + 1.0)
    m = MemberEstimate(np.zeros(3), np.array([np.cos(e), 0.0, np.sin(e)]), 0.025)
    with pytest.raises(SteepMemberError, match="vertical"):
        m.R_base_member()
    e = np.radians(MAX_MEMBER_TILT_DEG - 1.0)
    MemberEstimate(np.zeros(3), np.array([np.cos(e), 0.0, np.sin(e)]), 0.025).R_base_member()
