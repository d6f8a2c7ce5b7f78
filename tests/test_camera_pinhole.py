"""PinholeCamera: projection, back-projection and plumb_bob distortion."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigs import bumblebee2_like

from screwsight.camera import PinholeCamera
from screwsight.errors import CalibrationError


@pytest.fixture(scope="module")
def cam() -> PinholeCamera:
    return bumblebee2_like()


def _pixel_grid(cam: PinholeCamera, step: int = 1) -> np.ndarray:
    v, u = np.mgrid[0 : cam.height : step, 0 : cam.width : step]
    return np.column_stack([u.ravel(), v.ravel()]).astype(float)


def _points_in_view(cam: PinholeCamera, n: int, rng: np.random.Generator) -> np.ndarray:
    uv = rng.uniform([-0.5, -0.5], [cam.width - 0.5, cam.height - 0.5], size=(n, 2))
    z = rng.uniform(0.1, 5.0, size=(n, 1))
    return cam.backproject(uv, distorted=True) * z


def test_bumblebee2_like_field_of_view(cam: PinholeCamera) -> None:
    # f = 490 px at 640 px wide is the paper's 66 deg horizontal pinhole field.
    hfov = 2 * np.degrees(np.arctan2(cam.width / 2, cam.fx))
    assert hfov == pytest.approx(66.3, abs=0.1)
    assert cam.size == (640, 480)


@pytest.mark.parametrize("distort", [True, False])
def test_project_backproject_round_trip_points(cam: PinholeCamera, distort: bool) -> None:
    rng = np.random.default_rng(1)
    p = _points_in_view(cam, 5000, rng)
    rays = cam.backproject(cam.project(p, distort=distort), distorted=distort)
    assert np.all(rays[:, 2] == 1.0)
    np.testing.assert_allclose(rays * p[:, 2:3], p, rtol=0, atol=1e-9)


@pytest.mark.parametrize("distorted", [True, False])
def test_backproject_project_round_trip_every_pixel(cam: PinholeCamera, distorted: bool) -> None:
    uv = _pixel_grid(cam)
    back = cam.project(cam.backproject(uv, distorted=distorted) * 2.0, distort=distorted)
    assert np.max(np.abs(back - uv)) < 1e-9


def test_distort_then_undistort_whole_image(cam: PinholeCamera) -> None:
    uv = _pixel_grid(cam)  # every pixel of the 640x480 image
    err_ideal = np.abs(cam.undistort(cam.distort(uv)) - uv).max()
    err_raw = np.abs(cam.distort(cam.undistort(uv)) - uv).max()
    assert err_ideal < 1e-3
    assert err_raw < 1e-3


def test_distortion_is_the_one_opencv_uses(cam: PinholeCamera) -> None:
    rng = np.random.default_rng(2)
    p = _points_in_view(cam, 2000, rng)
    uv_cv, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, cam.D)
    np.testing.assert_allclose(cam.project(p), uv_cv.reshape(-1, 2), rtol=0, atol=1e-9)
    # and the inverse agrees with OpenCV's iterative undistortion run to convergence
    uv_raw = _pixel_grid(cam, step=16)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ideal_cv = cv2.undistortPoints(uv_raw.reshape(-1, 1, 2), cam.K, cam.D, None, None, cam.K, crit).reshape(-1, 2)
    np.testing.assert_allclose(cam.undistort(uv_raw), ideal_cv, rtol=0, atol=1e-6)


def test_barrel_distortion_pulls_the_corners_in(cam: PinholeCamera) -> None:
    corner_ideal = np.array([[-0.5, -0.5]])
    raw = cam.distort(corner_ideal)[0]
    centre = np.array([cam.cx, cam.cy])
    assert np.linalg.norm(raw - centre) < np.linalg.norm(corner_ideal[0] - centre)


def test_points_behind_the_camera_are_nan(cam: PinholeCamera) -> None:
    uv = cam.project(np.array([[0.1, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    assert np.all(np.isnan(uv[:2])) and np.allclose(uv[2], [cam.cx, cam.cy])


def test_pixels_beyond_the_fold_have_no_ray() -> None:
    # r_d = r (1 - 0.6 r^2) peaks at r = 0.745 (r_d = 0.497): raw pixels
    # farther out than that are not the image of any ray.
    strong = PinholeCamera(640, 480, np.array([[300.0, 0, 319.5], [0, 300.0, 239.5], [0, 0, 1]]),
                           np.array([-0.6, 0, 0, 0, 0]))
    rays = strong.backproject(np.array([[319.5 + 0.45 * 300, 239.5], [319.5 + 0.55 * 300, 239.5]]))
    assert np.all(np.isfinite(rays[0])) and np.all(np.isnan(rays[1]))
    # and a ray past the fold (r = 1.2: r_d = 0.163, inside the image) is not
    # projected back into the image
    # (both ways project distorts: OpenCV for a few points, numpy for many)
    for n in (1, 200):
        uv = strong.project(np.repeat(np.array([[0.7, 0.0, 1.0], [1.2, 0.0, 1.0]]), n, axis=0))
        assert np.all(np.isfinite(uv[:n])) and np.all(np.isnan(uv[n:]))


def test_projection_is_the_model_with_skew_and_tangential_terms() -> None:
    # project() distorts through OpenCV (a few points) or numpy (many); it must be
    # this module's plumb_bob and K, skew included (which cv2.projectPoints would ignore).
    cam = PinholeCamera(640, 480, np.array([[480.0, 2.5, 321.0], [0, 478.0, 242.0], [0, 0, 1]]),
                        np.array([-0.3, 0.11, 0.002, -0.001, -0.01]))
    p = _points_in_view(cam, 500, np.random.default_rng(5))
    xy = p[:, :2] / p[:, 2:]
    d = cam.distort_normalized(xy)
    expect = np.column_stack([480.0 * d[:, 0] + 2.5 * d[:, 1] + 321.0, 478.0 * d[:, 1] + 242.0])
    np.testing.assert_allclose(cam.project(p), expect, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.vstack([cam.project(q) for q in np.array_split(p, 25)]), expect, rtol=0, atol=1e-9)


def test_undistortion_near_the_fold_falls_back_to_newton() -> None:
    # r_d = r (1 - 0.6 r^2): near its peak (r_d = 0.497) the fixed-point steps of
    # cv2.undistortPoints converge too slowly for their 20 steps; the result must
    # still be the ray (Newton's), distorting back to the raw point.
    strong = PinholeCamera(640, 480, np.array([[300.0, 0, 319.5], [0, 300.0, 239.5], [0, 0, 1]]),
                           np.array([-0.6, 0, 0, 0, 0]))
    xy_d = np.array([[0.3, 0.0], [0.49, 0.0], [0.0, -0.495], [0.35, 0.35]])
    xy = strong.undistort_normalized(xy_d)
    np.testing.assert_allclose(strong.distort_normalized(xy), xy_d, rtol=0, atol=1e-12)
    assert np.all(np.hypot(xy[:, 0], xy[:, 1]) < 1 / np.sqrt(1.8))  # before the fold


def test_scaled_camera_matches_resized_pixels(cam: PinholeCamera) -> None:
    half = cam.scaled(0.5)
    p = _points_in_view(cam, 100, np.random.default_rng(3))
    np.testing.assert_allclose(half.project(p), 0.5 * (cam.project(p) + 0.5) - 0.5, atol=1e-9)
    assert half.size == (320, 240)


def test_equality_and_immutability(cam: PinholeCamera) -> None:
    same = PinholeCamera(640, 480, cam.K.copy(), cam.D.copy())
    assert same == cam
    assert cam != cam.with_(D=cam.D + [1e-12, 0, 0, 0, 0])
    assert cam != cam.with_(name="other")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cam.width = 10  # type: ignore[misc]
    with pytest.raises(ValueError):
        cam.K[0, 0] = 1.0
    np.testing.assert_array_equal(cam.P, np.hstack([cam.K, np.zeros((3, 1))]))
    np.testing.assert_array_equal(cam.R, np.eye(3))


@pytest.mark.parametrize(
    ("kwargs", "culprit"),
    [
        ({"K": np.eye(3)[:2]}, "camera_matrix has 6 values, expected 9"),
        ({"K": np.diag([-1.0, 1.0, 1.0])}, "camera_matrix"),
        ({"D": np.zeros(4)}, "distortion_coefficients has 4 values, expected 5"),
        ({"distortion_model": "fisheye"}, "distortion_model 'fisheye' not supported"),
        ({"R": 2 * np.eye(3)}, "rectification_matrix is not a rotation"),
        ({"width": 0}, "image size"),
        ({"D": [np.nan, 0, 0, 0, 0]}, "distortion_coefficients contains non-finite"),
    ],
)
def test_bad_fields_name_the_field(cam: PinholeCamera, kwargs: dict, culprit: str) -> None:
    fields = {"width": 640, "height": 480, "K": cam.K, "D": cam.D, "name": "left", **kwargs}
    with pytest.raises(CalibrationError, match=f"^left: .*{culprit.split(' ')[0]}") as info:
        PinholeCamera(**fields)
    assert culprit in str(info.value) and "\n" not in str(info.value)


@settings(max_examples=60, deadline=None)
@given(
    f=st.floats(200.0, 2000.0),
    aspect=st.floats(0.95, 1.05),
    c=st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
    k=st.tuples(st.floats(-0.3, 0.1), st.floats(-0.05, 0.1), st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3)),
    xyz=st.tuples(st.floats(-0.4, 0.4), st.floats(-0.3, 0.3), st.floats(0.05, 20.0)),
)
def test_round_trip_property(f: float, aspect: float, c: tuple, k: tuple, xyz: tuple) -> None:
    K = np.array([[f, 0, 319.5 + c[0]], [0, f * aspect, 239.5 + c[1]], [0, 0, 1]])
    cam = PinholeCamera(640, 480, K, np.array([k[0], k[1], k[2], k[3], 0.0]))
    x, y, z = xyz
    p = np.array([[x * z, y * z, z]])  # normalised radius <= 0.5: before any fold of these models
    ray = cam.backproject(cam.project(p))
    np.testing.assert_allclose(ray * z, p, rtol=0, atol=1e-9 * max(1.0, z))


def test_has_distortion_follows_the_coefficients_of_each_copy():
    from screwsight.sim.camera import bumblebee2_rig

    cam = bumblebee2_rig().left
    assert cam.has_distortion
    ideal = cam.with_(D=np.zeros(5))
    assert not ideal.has_distortion and cam.has_distortion
    # the coefficients cannot change under a camera: it reads them once
    with pytest.raises(ValueError):
        cam.D[0] = 0.0
    uv = ideal.project(np.array([[0.1, -0.05, 1.0]]))
    assert np.allclose(uv, [[cam.fx * 0.1 + cam.cx, cam.fy * -0.05 + cam.cy]], atol=1e-12)
