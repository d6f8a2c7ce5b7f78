"""StereoRig: rectification, disparity to 3D, triangulation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rigs import bumblebee2_like, bumblebee2_rig

from screwsight.camera import PinholeCamera, StereoRig
from screwsight.errors import CalibrationError, ImageError
from screwsight.transforms import invert_transform, make_transform, rotation_about, transform_points


@pytest.fixture(scope="module")
def rig() -> StereoRig:
    # Not an ideal rig: toe-in, a small roll and a vertical offset, so the
    # rectification has real work to do.
    base = bumblebee2_rig()
    R = rotation_about(np.array([0.0, 1.0, 0.0]), 0.02) @ rotation_about(np.array([0.0, 0.0, 1.0]), 0.004)
    T = make_transform(R, [-0.12, 0.003, 0.002])
    return StereoRig.from_extrinsics(base.left.K, base.left.D, base.right.K, base.right.D, T, size=(640, 480))


def _scene_points(n: int, seed: int = 0) -> np.ndarray:
    """Points in the raw left frame, 0.3-3 m away, inside both fields of view."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.3, 3.0, n)
    x = rng.uniform(-0.35, 0.25, n) * z
    y = rng.uniform(-0.3, 0.3, n) * z
    return np.column_stack([x, y, z])


def _project_both(rig: StereoRig, p_left: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return rig.left.project(p_left), rig.right.project(transform_points(rig.T_right_left, p_left))


def test_basic_geometry(rig: StereoRig) -> None:
    assert rig.baseline_m == pytest.approx(np.sqrt(0.12**2 + 0.003**2 + 0.002**2), abs=1e-15)
    assert rig.size == (640, 480)
    # CALIB_ZERO_DISPARITY: one rectified camera matrix, right camera P2[0,3] = -f' B
    np.testing.assert_array_equal(rig.left.P[:, :3], rig.right.P[:, :3])
    assert rig.right.P[0, 3] == pytest.approx(-rig.f_rect_px * rig.baseline_m, rel=1e-12)
    assert rig.left.P[0, 3] == 0.0


def test_from_cameras_recovers_the_extrinsics(rig: StereoRig) -> None:
    again = StereoRig.from_cameras(rig.left, rig.right)
    np.testing.assert_allclose(again.T_right_left, rig.T_right_left, rtol=0, atol=1e-12)
    assert again.baseline_m == pytest.approx(rig.baseline_m, abs=1e-12)


def test_rectified_points_share_rows(rig: StereoRig) -> None:
    p = _scene_points(2000)
    uv_l, uv_r = _project_both(rig, p)
    assert rig.left.in_image(uv_l).all() and rig.right.in_image(uv_r).all()
    rl, rr = rig.rectify_points(uv_l, "left"), rig.rectify_points(uv_r, "right")
    assert np.max(np.abs(rl[:, 1] - rr[:, 1])) < 1e-9
    # and the disparity is f' B / z in the rectified frame
    z_rect = (p @ rig.left.R.T)[:, 2]
    np.testing.assert_allclose(rl[:, 0] - rr[:, 0], rig.f_rect_px * rig.baseline_m / z_rect, rtol=1e-9)


def test_unrectify_inverts_rectify(rig: StereoRig) -> None:
    uv = np.random.default_rng(4).uniform([0, 0], [639, 479], size=(3000, 2))
    for side in ("left", "right"):
        back = rig.unrectify_points(rig.rectify_points(uv, side), side)
        assert np.max(np.abs(back - uv)) < 1e-9


def test_maps_agree_with_point_rectification(rig: StereoRig) -> None:
    (mxl, myl), (mxr, myr) = rig.rectification_maps()
    assert mxl.dtype == np.float32 and mxl.shape == (480, 640)
    assert rig.rectification_maps()[0][0] is mxl  # cached
    v, u = np.mgrid[0:480:7, 0:640:7]
    uv_rect = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    for side, (mx, my) in (("left", (mxl, myl)), ("right", (mxr, myr))):
        raw = rig.unrectify_points(uv_rect, side)
        got = np.column_stack([mx[v.ravel(), u.ravel()], my[v.ravel(), u.ravel()]])
        assert np.max(np.abs(got - raw)) < 2e-3  # float32 map entries, OpenCV's float math


def _render_dots(rig: StereoRig, side: str, uv_rect_dots: np.ndarray, sigma: float = 2.2) -> np.ndarray:
    """Raw image whose rectified view shows Gaussian dots at ``uv_rect_dots``."""
    v, u = np.mgrid[0:480, 0:640]
    rect = rig.rectify_points(np.column_stack([u.ravel(), v.ravel()]).astype(float), side)
    img = np.zeros(len(rect))
    for cu, cv_ in uv_rect_dots:
        near = (np.abs(rect[:, 0] - cu) < 6 * sigma) & (np.abs(rect[:, 1] - cv_) < 6 * sigma)
        d2 = (rect[near, 0] - cu) ** 2 + (rect[near, 1] - cv_) ** 2
        img[near] += 200.0 * np.exp(-0.5 * d2 / sigma**2)
    return img.reshape(480, 640).astype(np.float32)


def _centroid(img: np.ndarray, uv: np.ndarray, half: int = 8) -> np.ndarray:
    u0, v0 = int(round(uv[0])), int(round(uv[1]))
    win = img[v0 - half : v0 + half + 1, u0 - half : u0 + half + 1].astype(float)
    vv, uu = np.mgrid[v0 - half : v0 + half + 1, u0 - half : u0 + half + 1]
    return np.array([(win * uu).sum() / win.sum(), (win * vv).sum() / win.sum()])


def test_rectified_images_put_matches_on_one_row(rig: StereoRig) -> None:
    # Dots rendered through the distorted raw cameras come out of
    # rig.rectify (the cv2 maps) on the same row in both images.
    p = _scene_points(400, seed=5)
    rl = rig.rectify_points(rig.left.project(p), "left")
    rr = rig.rectify_points(rig.right.project(transform_points(rig.T_right_left, p)), "right")
    ok = (
        (rl[:, 0] > 20) & (rl[:, 0] < 620) & (rl[:, 1] > 20) & (rl[:, 1] < 460)
        & (rr[:, 0] > 20) & (rr[:, 0] < 620) & (rr[:, 1] > 20) & (rr[:, 1] < 460)
    )
    # keep dots apart so the centroid windows do not overlap
    keep: list[int] = []
    for i in np.flatnonzero(ok):
        if all(np.max(np.abs(rl[i] - rl[j])) > 20 and np.max(np.abs(rr[i] - rr[j])) > 20 for j in keep):
            keep.append(i)
    keep = keep[:40]
    assert len(keep) >= 25
    left_raw = _render_dots(rig, "left", rl[keep])
    right_raw = _render_dots(rig, "right", rr[keep])
    left_rect, right_rect = rig.rectify(left_raw, right_raw)
    cl = np.array([_centroid(left_rect, rl[i]) for i in keep])
    cr = np.array([_centroid(right_rect, rr[i]) for i in keep])
    assert np.max(np.abs(cl[:, 1] - cr[:, 1])) < 0.05
    assert np.max(np.abs(cl - rl[keep])) < 0.05  # and where rectify_points says


def test_triangulate_recovers_points(rig: StereoRig) -> None:
    p = _scene_points(3000, seed=6)
    uv_l, uv_r = _project_both(rig, p)
    np.testing.assert_allclose(rig.triangulate(uv_l, uv_r), p, rtol=0, atol=1e-6)
    assert rig.triangulate(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0, 3)


def test_points_from_disparity_are_in_the_raw_left_frame(rig: StereoRig) -> None:
    p = _scene_points(3000, seed=7)
    uv_l, uv_r = _project_both(rig, p)
    rl, rr = rig.rectify_points(uv_l, "left"), rig.rectify_points(uv_r, "right")
    got = rig.points_from_disparity(rl[:, 0], rl[:, 1], rl[:, 0] - rr[:, 0])
    np.testing.assert_allclose(got, p, rtol=0, atol=1e-6)


def test_disparity_image_to_points(rig: StereoRig) -> None:
    d = np.full((480, 640), 40.0)
    d[0, 0], d[0, 1], d[0, 2], d[0, 3] = 0.0, -3.0, np.nan, np.inf
    pts = rig.disparity_image_to_points(d)
    assert pts.shape == (480, 640, 3)
    assert np.isnan(pts[0, :4]).all() and np.isfinite(pts[1:]).all()
    # depth along the rectified optical axis is f' B / d everywhere
    z_rect = (pts[5:] @ rig.left.R.T)[..., 2]
    np.testing.assert_allclose(z_rect, rig.f_rect_px * rig.baseline_m / 40.0, rtol=1e-12)
    # the same as OpenCV's reprojectImageTo3D with Q, rotated from the rectified frame
    ref = cv2.reprojectImageTo3D(d.astype(np.float32), rig.Q.astype(np.float32))[5:] @ rig.left.R
    np.testing.assert_allclose(pts[5:], ref, rtol=0, atol=1e-5)  # float32 inside OpenCV


def test_rectify_rejects_wrong_image_size(rig: StereoRig) -> None:
    ok = np.zeros((480, 640), np.uint8)
    with pytest.raises(ImageError, match=r"^right image: size 320x240 differs from the calibration's 640x480$"):
        rig.rectify(ok, np.zeros((240, 320), np.uint8))
    left_rect, right_rect = rig.rectify(ok, np.zeros((480, 640, 3), np.uint8))
    assert left_rect.shape == (480, 640) and right_rect.shape == (480, 640, 3)


def test_from_cameras_rejects_a_monocular_pair() -> None:
    cam = bumblebee2_like()
    with pytest.raises(CalibrationError, match=r"^right: projection_matrix P\[0\]\[3\] = 0\.0: baseline 0 mm, .*no baseline"):
        StereoRig.from_cameras(cam.with_(name="left"), cam.with_(name="right"))


def test_vertical_rig_is_refused() -> None:
    cam = bumblebee2_like()
    T = make_transform(np.eye(3), [0.0, -0.12, 0.0])
    with pytest.raises(CalibrationError, match="vertical"):
        StereoRig.from_extrinsics(cam.K, cam.D, cam.K, cam.D, T)


def test_size_mismatch_is_refused() -> None:
    rig = bumblebee2_rig()
    small = PinholeCamera(320, 240, rig.right.K, rig.right.D, rig.right.R, rig.right.P, name="right")
    with pytest.raises(CalibrationError, match="right camera: image size"):
        StereoRig.from_cameras(rig.left, small)


def test_pose_chain_with_t_base_camera(rig: StereoRig) -> None:
    # Points from disparity are in the raw left frame, which T_base_camera maps to base.
    # camera looking straight up (optical z = base z), turned 0.3 rad about it
    T_base_camera = make_transform(rotation_about(np.array([0.0, 0.0, 1.0]), 0.3), [0.2, 0.1, 0.9])
    p_base = np.array([[0.25, 0.05, 1.9], [0.1, 0.2, 1.7], [0.5, -0.1, 2.4]])
    p_cam = transform_points(invert_transform(T_base_camera), p_base)
    uv_l, uv_r = _project_both(rig, p_cam)
    np.testing.assert_allclose(transform_points(T_base_camera, rig.triangulate(uv_l, uv_r)), p_base, atol=1e-9)
