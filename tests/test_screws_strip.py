"""The limited area and the metric strip warp: geometry against the camera model."""

from __future__ import annotations

import numpy as np
import pytest

from screwsight.groundtruth import Member
from screwsight.member import MemberEstimate
from screwsight.screws.strip import (
    BOARD_THICKNESS_M,
    points_in_polygon,
    strip_polygon_px,
    strip_warp,
)
from screwsight.screws.synthetic import project_base
from screwsight.sim.camera import bumblebee2_rig
from screwsight.transforms import look_at_rotation, make_transform, rotation_about

MEMBER = {"point": [0.1, -0.05, 1.6], "direction": [np.cos(0.3), np.sin(0.3), 0.0], "width": 0.025}


@pytest.fixture(scope="module")
def setup():
    rig = bumblebee2_rig()
    m = MemberEstimate.from_any(MEMBER)
    # camera 0.3 m below, looking up, slightly rolled and tilted: a general pose
    R = rotation_about([1, 0, 0], 0.05) @ look_at_rotation(np.array([0, 0, 1.0]), np.array([1.0, 0.5, 0]))
    T = make_transform(R, m.point + np.array([0.02, 0.01, -0.3]))
    return rig.left, m, T


def test_member_line_from_gt_member_and_dict():
    g = Member(3, "joist", np.array([0.0, 0, 1.5]), np.array([2.0, 0, 1.5]), 0.025, 0.019)
    m = MemberEstimate.from_any(g)
    assert np.allclose(m.point, [1.0, 0, 1.5]) and np.allclose(m.direction, [1, 0, 0]) and m.width_m == 0.025
    R = m.R_base_member()
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, 2], [0, 0, 1])  # face normal up, into the ceiling


def test_warp_map_matches_exact_projection(setup):
    cam, m, T = setup
    w = strip_warp(m, T, cam, cam.size)
    assert w is not None
    rng = np.random.default_rng(1)
    rows = rng.uniform(0, w.shape[0] - 1, 400)
    cols = rng.uniform(0, w.shape[1] - 1, 400)
    exact = w.raw_uv(rows, cols)
    import cv2

    interp = cv2.remap(w.map_uv, cols.astype(np.float32)[None], rows.astype(np.float32)[None], cv2.INTER_LINEAR)[0]
    ok = w.valid[rows.astype(int), cols.astype(int)]
    assert ok.sum() > 300
    # bilinear between exact nodes 8 px apart: error well under the 0.05 px
    # the detector's subpixel peak resolves
    assert np.abs(exact - interp)[ok].max() < 0.05


def test_warp_pixels_are_head_plane_points(setup):
    cam, m, T = setup
    w = strip_warp(m, T, cam, cam.size)
    p = w.plane_points(np.array([10.0, 30.5]), np.array([100.0, 200.25]))
    R = m.R_base_member()
    heights = (p - m.point) @ R[:, 2]
    assert np.allclose(heights, -BOARD_THICKNESS_M, atol=1e-12)
    assert np.allclose(w.raw_uv(np.array([10.0, 30.5]), np.array([100.0, 200.25])), project_base(cam, T, p), atol=1e-9)
    # one strip pixel is res metres on the plane
    a, b = w.plane_points(np.array([5.0, 5.0]), np.array([7.0, 8.0]))
    assert np.linalg.norm(b - a) == pytest.approx(w.res, rel=1e-9)


def test_strip_polygon_is_the_member_face(setup):
    cam, m, T = setup
    poly = strip_polygon_px(m, T, cam)
    R = m.R_base_member()
    s = np.linspace(-0.1, 0.1, 9)
    on = m.point + s[:, None] * R[:, 0]
    inside = points_in_polygon(project_base(cam, T, on + 0.010 * R[:, 1]), poly)
    outside = points_in_polygon(project_base(cam, T, on + 0.020 * R[:, 1]), poly)
    assert inside.all() and not outside.any()


def test_member_out_of_view_gives_no_strip(setup):
    cam, m, T = setup
    T_away = T.copy()
    T_away[:3, :3] = look_at_rotation(np.array([0, 0, -1.0]), np.array([1.0, 0, 0]))  # looking at the floor
    assert strip_warp(m, T_away, cam, cam.size) is None


def _moved(T: np.ndarray, d_base: np.ndarray) -> np.ndarray:
    T2 = T.copy()
    T2[:3, 3] = T[:3, 3] + d_base
    return T2


def test_shifted_map_is_exact_for_a_move_parallel_to_the_plane(setup):
    cam, m, T = setup
    w = strip_warp(m, T, cam, cam.size)
    R = m.R_base_member()
    # 12 cm along the member: the same view of the plane, moved
    T2 = _moved(T, 0.12 * R[:, 0])
    w2 = w.shifted(T2)
    assert w2 is not None and w2.map_uv is w.map_uv
    assert w2.deviation_px < 1e-6
    rng = np.random.default_rng(2)
    rows = rng.uniform(0, w.shape[0] - 2, 300)
    cols = rng.uniform(0, w.shape[1] - 2, 300)
    ok = w.valid[rows.astype(int), cols.astype(int)]
    # the reused map is the new pose's projection to its interpolation error (< 0.05 px, as a new map)
    err = np.abs(w2.sampled_uv(rows, cols) - w2.raw_uv(rows, cols))[ok]
    assert err.max() < 0.05


def test_shifted_refuses_another_view(setup):
    cam, m, T = setup
    w = strip_warp(m, T, cam, cam.size)
    R = m.R_base_member()
    # 1 cm higher: the plane's scale changes by 3 %, ~6 px at the strip's ends
    assert w.shifted(_moved(T, 0.01 * R[:, 2])) is None
    # 0.4 mm across: the grid keeps its rows on the member, the view moved 0.7 px
    assert w.shifted(_moved(T, 0.0004 * R[:, 1])) is None
    T_rot = T.copy()
    T_rot[:3, :3] = rotation_about([0, 1, 0], np.radians(0.5)) @ T[:3, :3]  # 0.5 deg: ~4 px
    assert w.shifted(T_rot) is None


def test_locate_puts_points_on_the_rays_of_the_sampled_pixels(setup):
    cam, m, T = setup
    w = strip_warp(m, T, cam, cam.size)
    R = m.R_base_member()
    # 0.04 mm across: within the reuse tolerance, but the map is no longer exact
    w2 = w.shifted(_moved(T, 0.00004 * R[:, 1]))
    assert w2 is not None and 0.01 < w2.deviation_px < 0.1
    rows, cols = np.array([20.0, 40.3, 60.7]), np.array([100.2, 300.5, 500.9])
    uv, p = w2.locate(rows, cols)
    assert np.allclose(uv, w2.sampled_uv(rows, cols))
    # the plane points image exactly at the sampled pixels from the new pose ...
    assert np.abs(project_base(cam, w2.T_base_camera, p) - uv).max() < 1e-3
    # ... and lie on the head plane
    assert np.allclose((p - m.point) @ R[:, 2], -BOARD_THICKNESS_M, atol=1e-12)


def test_warp_windows_are_pieces_of_the_full_warp(setup):
    cam, m, T = setup
    w = strip_warp(m, T, cam, cam.size)
    img = (np.random.default_rng(3).uniform(0, 255, (cam.height, cam.width))).astype(np.uint8)
    full = w.warp(img)
    rows, cols = np.array([3, 20, 41]), np.array([7, 150, 333])
    win = w.warp_windows(img, rows, cols, 15, 31)
    for k in range(3):
        assert np.array_equal(win[k], full[rows[k]: rows[k] + 15, cols[k]: cols[k] + 31])
