"""Calibration files: ROS camera_info YAML and OpenCV FileStorage YAML."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from rigs import bumblebee2_rig

from screwsight.camera import (
    PinholeCamera,
    StereoRig,
    format_camera_info,
    load_stereo,
    read_camera_info,
    save_stereo,
    write_camera_info,
)
from screwsight.camera.calibfile import check_plausible
from screwsight.errors import CalibrationError
from screwsight.transforms import make_transform, rotation_about

# What ROS camera_calibration (image_pipeline, cameracalibrator.py) writes for
# the left head of a stereo pair: "%8f" numbers, data lists broken over rows.
ROS_LEFT = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo/left
camera_matrix:
  rows: 3
  cols: 3
  data: [ 489.773140,    0.000000,  321.036521,
            0.000000,  490.224471,  238.601839,
            0.000000,    0.000000,    1.000000]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.331092, 0.121744, 0.000213, -0.000284, 0.000000]
rectification_matrix:
  rows: 3
  cols: 3
  data: [ 0.999990, -0.000521,  0.004380,
          0.000531,  0.999998, -0.002155,
         -0.004379,  0.002157,  0.999988]
projection_matrix:
  rows: 3
  cols: 4
  data: [ 452.170531,    0.000000,  316.274761,    0.000000,
            0.000000,  452.170531,  239.530296,    0.000000,
            0.000000,    0.000000,    1.000000,    0.000000]
"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def rig() -> StereoRig:
    base = bumblebee2_rig()
    T = make_transform(rotation_about(np.array([0.2, 1.0, 0.1]), 0.015), [-0.1198, 0.0012, -0.0007])
    return StereoRig.from_extrinsics(base.left.K, base.left.D, base.right.K, base.right.D, T)


def test_reads_what_ros_camera_calibration_writes(tmp_path: Path) -> None:
    cam = read_camera_info(_write(tmp_path, "left.yaml", ROS_LEFT))
    assert cam.size == (640, 480)
    assert cam.name == "narrow_stereo/left"
    assert cam.distortion_model == "plumb_bob"
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (489.77314, 490.224471, 321.036521, 238.601839)
    np.testing.assert_array_equal(cam.D, [-0.331092, 0.121744, 0.000213, -0.000284, 0.0])
    assert cam.R[0, 2] == 0.00438 and cam.P[1, 2] == 239.530296


def test_tolerates_the_typos_found_in_the_wild(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("distortion_coefficients", "distortion_coefficents").replace(
        "distortion_model", "camera_model"
    )
    assert read_camera_info(_write(tmp_path, "typo.yaml", text)) == read_camera_info(
        _write(tmp_path, "left.yaml", ROS_LEFT)
    ).with_()
    # no distortion_model at all (older camera_calibration_parsers): plumb_bob from the 5 values
    no_model = "\n".join(line for line in ROS_LEFT.splitlines() if not line.startswith("distortion_model"))
    assert read_camera_info(_write(tmp_path, "old.yaml", no_model)).distortion_model == "plumb_bob"


def test_write_has_the_ros_layout(tmp_path: Path, rig: StereoRig) -> None:
    path = write_camera_info(tmp_path / "left.yaml", rig.left)
    text = path.read_text()
    data = yaml.safe_load(text)
    assert list(data) == [
        "image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
        "distortion_coefficients", "rectification_matrix", "projection_matrix",
    ]
    for key, (rows, cols) in {"camera_matrix": (3, 3), "distortion_coefficients": (1, 5),
                              "rectification_matrix": (3, 3), "projection_matrix": (3, 4)}.items():
        assert (data[key]["rows"], data[key]["cols"]) == (rows, cols)
        assert len(data[key]["data"]) == rows * cols
        assert all(isinstance(v, float) for v in data[key]["data"])  # YAML 1.1 floats, no strings
    assert data["distortion_model"] == "plumb_bob" and data["image_width"] == 640
    assert not list(tmp_path.glob(".*tmp"))  # atomic write left no temp file


def test_stereo_round_trip_is_exact(tmp_path: Path, rig: StereoRig) -> None:
    left_path, right_path = save_stereo(tmp_path / "calib", rig)
    assert (left_path.name, right_path.name) == ("left.yaml", "right.yaml")
    again = load_stereo(left_path, right_path)
    assert again.left == rig.left and again.right == rig.right
    np.testing.assert_allclose(again.T_right_left, rig.T_right_left, rtol=0, atol=1e-12)
    assert again.baseline_m == pytest.approx(rig.baseline_m, abs=1e-12)


def test_reads_opencv_filestorage(tmp_path: Path, rig: StereoRig) -> None:
    cam = rig.left
    path = tmp_path / "cv.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", cam.width)
    fs.write("image_height", cam.height)
    fs.write("camera_matrix", cam.K)
    fs.write("distortion_coefficients", cam.D.reshape(1, 5))
    fs.release()
    text = path.read_text()
    assert "!!opencv-matrix" in text
    got = read_camera_info(path)
    np.testing.assert_array_equal(got.K, cam.K)  # OpenCV writes 17 digits: exact
    np.testing.assert_array_equal(got.D, cam.D)
    np.testing.assert_array_equal(got.R, np.eye(3))
    assert got.size == cam.size and got.name == "cv"
    # the old header "%YAML:1.0" that OpenCV 2-4 wrote, and sample-style key names
    old = "%YAML:1.0\n" + text.split("\n", 1)[1].replace("camera_matrix", "cameraMatrix").replace(
        "distortion_coefficients", "distCoeffs"
    )
    again = read_camera_info(_write(tmp_path, "old.yaml", old))
    np.testing.assert_array_equal(again.K, cam.K)
    np.testing.assert_array_equal(again.D, cam.D)


def test_reads_a_dumped_camera_info_message(tmp_path: Path, rig: StereoRig) -> None:
    cam = rig.right
    msg = {
        "header": {"frame_id": "right_optical"}, "height": cam.height, "width": cam.width,
        "distortion_model": "plumb_bob", "d": cam.D.tolist(), "k": cam.K.ravel().tolist(),
        "r": cam.R.ravel().tolist(), "p": cam.P.ravel().tolist(), "binning_x": 0,
    }
    got = read_camera_info(_write(tmp_path, "right.yaml", yaml.safe_dump(msg)))
    assert got == cam.with_(name="right")


_names = st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=20)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    w=st.integers(1, 5000), h=st.integers(1, 5000),
    f=st.floats(1.0, 1e4), skew=st.floats(-1.0, 1.0), c=st.tuples(st.floats(-1e3, 6e3), st.floats(-1e3, 6e3)),
    D=st.lists(st.floats(-10.0, 10.0), min_size=5, max_size=5),
    rvec=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    Ptail=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
    name=_names,
)
def test_yaml_round_trip_property(tmp_path: Path, w, h, f, skew, c, D, rvec, Ptail, name) -> None:
    K = np.array([[f, skew, c[0]], [0.0, f * 1.01, c[1]], [0.0, 0.0, 1.0]])
    R, _ = cv2.Rodrigues(np.array(rvec))
    P = np.hstack([K, np.array(Ptail).reshape(3, 1)])
    P[2, 3] = 0.0
    cam = PinholeCamera(w, h, K, np.array(D), R=R, P=P, name=name)
    path = write_camera_info(tmp_path / "cam.yaml", cam)
    assert path.read_text() == format_camera_info(cam)
    try:
        check_plausible(cam, str(path))
    except CalibrationError as exc:
        # A camera no lens can have is refused on reading, with the same one line.
        with pytest.raises(CalibrationError) as info:
            read_camera_info(path)
        assert str(info.value) == str(exc) and "\n" not in str(exc)
        return
    assert read_camera_info(path) == cam


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    # fov over the width from 3 deg: the height's (>= 0.5 of the width, fy up to 1.1 fx) stays over the 1 deg bound
    w=st.integers(16, 5000), ratio=st.floats(0.5, 1.0), fov=st.floats(3.0, 70.0), aspect=st.floats(0.9, 1.1),
    skew=st.floats(-1.0, 1.0), c=st.tuples(st.floats(0.3, 0.7), st.floats(0.3, 0.7)),
    D=st.lists(st.floats(-0.02, 0.02), min_size=5, max_size=5), rvec=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    name=_names,
)
@example(w=16, ratio=1.0, fov=67.0, aspect=0.9375, skew=1.0, c=(0.625, 0.375), D=[0.0, 0.0, 0.0, 0.0, -0.015625],
         rvec=(0.0, 0.0, 0.0), name="")  # a draw past the fold (found by Hypothesis): skipped, not a failure
def test_yaml_round_trip_property_of_plausible_cameras(tmp_path: Path, w, ratio, fov, aspect, skew, c, D, rvec,
                                                        name) -> None:
    h = max(8, int(w * ratio))
    f = w / 2 / np.tan(np.radians(fov) / 2)
    K = np.array([[f, skew, c[0] * (w - 1)], [0.0, f * aspect, c[1] * (h - 1)], [0.0, 0.0, 1.0]])
    R, _ = cv2.Rodrigues(np.array(rvec))
    cam = PinholeCamera(w, h, K, np.array(D), R=R, P=np.hstack([K, np.zeros((3, 1))]), name=name)
    # Not every draw is a lens: where the model folds back before a corner
    # (a negative k3 on a wide, off-centre view: w=16, fov 67 deg, aspect
    # 0.94, c=(0.63, 0.38), k3=-0.0156 puts a corner at r_d 1.245, past the
    # fold's 1.239) the file is refused on reading (the fold test below).
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    assume(np.all(np.isfinite(cam.undistort(corners))))
    path = write_camera_info(tmp_path / "cam.yaml", cam)
    assert read_camera_info(path) == cam


# --- bad input: one test each, the message names the file and the field ---


def _bad(tmp_path: Path, text: str, name: str = "left.yaml") -> str:
    with pytest.raises(CalibrationError) as info:
        read_camera_info(_write(tmp_path, name, text))
    msg = str(info.value)
    prefix = f"{tmp_path / name}: "
    assert "\n" not in msg and msg.startswith(prefix)
    return name + ": " + msg[len(prefix):]


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match=r"^/.*/nothere\.yaml: calibration file not found$"):
        read_camera_info(tmp_path / "nothere.yaml")


def test_yaml_syntax_error_names_the_line(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("  cols: 5\n", "  cols: [5\n")
    line = text.splitlines().index("  cols: [5") + 1
    msg = _bad(tmp_path, text)
    # PyYAML notices the unclosed "[" at the next key, the line after
    assert msg.startswith(f"left.yaml: line {line + 1}: YAML parse error:")


def test_no_camera_matrix(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("camera_matrix:", "camera_matrx:")
    assert _bad(tmp_path, text, "right.yaml") == "right.yaml: no camera_matrix (K)"


def test_camera_matrix_wrong_size(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("  rows: 3\n  cols: 3\n  data: [ 489.773140,    0.000000,", "  rows: 2\n  cols: 4\n  data: [ 489.773140,")
    assert _bad(tmp_path, text) == "left.yaml: camera_matrix has 8 values, expected 9"


def test_rows_cols_disagree_with_data(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("  rows: 1\n  cols: 5", "  rows: 1\n  cols: 4")
    assert _bad(tmp_path, text) == "left.yaml: distortion_coefficients has 5 values but rows x cols = 1x4"


def test_projection_matrix_wrong_size(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("  rows: 3\n  cols: 4\n", "  rows: 3\n  cols: 3\n").replace(
        "316.274761,    0.000000,", "316.274761,").replace("239.530296,    0.000000,", "239.530296,").replace(
        "1.000000,    0.000000]", "1.000000]")
    assert _bad(tmp_path, text) == "left.yaml: projection_matrix has 9 values, expected 12"


def test_non_numeric_value(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("-0.331092", "minus_a_third")
    assert _bad(tmp_path, text) == "left.yaml: distortion_coefficients data[0] 'minus_a_third' is not a number"


def test_unknown_distortion_model(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("plumb_bob", "fisheye")
    assert _bad(tmp_path, text) == "left.yaml: distortion_model 'fisheye' not supported (plumb_bob)"
    text = ROS_LEFT.replace("distortion_model: plumb_bob", "camera_model: rational_polynomial")
    assert _bad(tmp_path, text) == "left.yaml: camera_model 'rational_polynomial' not supported (plumb_bob)"


def test_wrong_number_of_distortion_coefficients(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("  cols: 5\n  data: [-0.331092, 0.121744, ", "  cols: 3\n  data: [")
    assert _bad(tmp_path, text) == "left.yaml: distortion_coefficients has 3 values, expected 5 (plumb_bob)"


def test_missing_image_size(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("image_height: 480\n", "")
    assert _bad(tmp_path, text) == "left.yaml: no image_height"
    text = ROS_LEFT.replace("image_width: 640", "image_width: -640")
    assert _bad(tmp_path, text) == "left.yaml: image_width -640 is not a positive integer"


def test_rectification_not_a_rotation(tmp_path: Path) -> None:
    text = ROS_LEFT.replace("0.999990, -0.000521", "1.999990, -0.000521")
    assert _bad(tmp_path, text).startswith("left.yaml: rectification_matrix is not a rotation")


def test_not_a_mapping(tmp_path: Path) -> None:
    assert _bad(tmp_path, "- 1\n- 2\n") == "left.yaml: not a YAML mapping of calibration fields"


def test_stereo_files_swapped(tmp_path: Path, rig: StereoRig) -> None:
    left_path, right_path = save_stereo(tmp_path, rig)
    with pytest.raises(CalibrationError, match=r"right\.yaml: projection_matrix P\[0\]\[3\] = .* expected 0 .*swapped"):
        load_stereo(right_path, left_path)


def test_stereo_right_of_left_sign(tmp_path: Path, rig: StereoRig) -> None:
    P = rig.right.P.copy()
    P[0, 3] = -P[0, 3]
    write_camera_info(tmp_path / "left.yaml", rig.left)
    write_camera_info(tmp_path / "right.yaml", rig.right.with_(P=P))
    with pytest.raises(CalibrationError, match=r"right\.yaml: projection_matrix P\[0\]\[3\] = [0-9.]+ > 0"):
        load_stereo(tmp_path / "left.yaml", tmp_path / "right.yaml")


def test_stereo_without_baseline(tmp_path: Path, rig: StereoRig) -> None:
    write_camera_info(tmp_path / "left.yaml", rig.left)
    write_camera_info(tmp_path / "right.yaml", rig.right.with_(P=rig.left.P))
    with pytest.raises(CalibrationError, match=r"right\.yaml: projection_matrix P\[0\]\[3\] = 0\.0: baseline 0 mm, "
                                               r"expected 1-2000 mm \(no baseline: a monocular calibration\?\)$"):
        load_stereo(tmp_path / "left.yaml", tmp_path / "right.yaml")


def test_stereo_size_mismatch(tmp_path: Path, rig: StereoRig) -> None:
    write_camera_info(tmp_path / "left.yaml", rig.left)
    write_camera_info(tmp_path / "right.yaml", rig.right.with_(width=1280, height=960))
    with pytest.raises(CalibrationError, match=r"right\.yaml: image size 1280x960 differs from .*left\.yaml's 640x480"):
        load_stereo(tmp_path / "left.yaml", tmp_path / "right.yaml")


# --- physically impossible values (docs/camera.md, "Plausibility") ---


def _edit(tmp_path: Path, rig: StereoRig, side: str, **changes) -> tuple[Path, Path]:
    """The rig's two files with ``side``'s camera changed (K, D or P as arrays)."""
    cams = {"left": rig.left, "right": rig.right}
    cams[side] = cams[side].with_(**changes)
    return (write_camera_info(tmp_path / "left.yaml", cams["left"]),
            write_camera_info(tmp_path / "right.yaml", cams["right"]))


def _P(cam, row: int, col: int, value: float) -> np.ndarray:
    P = cam.P.copy()
    P[row, col] = value
    return P


def _K(cam, row: int, col: int, value: float) -> np.ndarray:
    K = cam.K.copy()
    K[row, col] = value
    return K


@pytest.mark.parametrize("side, change, message", [
    ("right", lambda c: {"P": _P(c, 0, 3, -5469.2)}, r"right\.yaml: projection_matrix P\[0\]\[3\] = -5469\.2: "
                                                     r"baseline 120\d\d\.?\d* mm, expected 1-2000 mm"),
    ("right", lambda c: {"P": _P(c, 0, 3, -0.0005)}, r"right\.yaml: projection_matrix P\[0\]\[3\] = -0\.0005: "
                                                     r"baseline 0\.001\d* mm"),
    ("right", lambda c: {"P": _P(c, 1, 3, 5.0)}, r"right\.yaml: projection_matrix P\[1\]\[3\] = 5\.0, expected 0"),
    ("left", lambda c: {"K": _K(c, 0, 2, 5000.1)}, r"left\.yaml: camera_matrix cx = 5000\.1 px is outside the "
                                                   r"640x480 image"),
    ("left", lambda c: {"K": _K(c, 1, 2, -3.0)}, r"left\.yaml: camera_matrix cy = -3\.0 px is outside"),
    ("left", lambda c: {"P": _P(c, 0, 2, 700.0)}, r"left\.yaml: projection_matrix cx' = 700\.0 px is outside"),
    ("left", lambda c: {"K": _K(c, 0, 0, 5.0)}, r"left\.yaml: camera_matrix fx = 5\.0 px gives a 178 deg field of "
                                                r"view over 640 px, expected 1-170 deg"),
    ("left", lambda c: {"K": _K(c, 1, 1, 1e5)}, r"left\.yaml: camera_matrix fy = 100000\.0 px gives a 0\.275 deg"),
    ("left", lambda c: {"D": np.array([50.0, 0.0, 0.0, 0.0, 0.0])},
     r"left\.yaml: distortion_coefficients \[50, 0, 0, 0, 0\] stretch the corner \(-0\.5, -0\.5\) px [\d.]+ times"),
    ("left", lambda c: {"D": np.array([-2.0, 0.0, 0.0, 0.0, 0.0])},
     r"left\.yaml: distortion_coefficients \[-2, 0, 0, 0, 0\] fold back inside the image"),
])
def test_impossible_calibration_is_refused_naming_file_and_field(tmp_path: Path, rig: StereoRig, side, change,
                                                                 message) -> None:
    cam = getattr(rig, side)
    lp, rp = _edit(tmp_path, rig, side, **change(cam))
    with pytest.raises(CalibrationError, match=message) as info:
        load_stereo(lp, rp)
    assert "\n" not in str(info.value)


def test_plausible_calibrations_pass(rig: StereoRig) -> None:
    # The fixture's BumbleBee2-like pair (66 deg, barrel k1 -0.33), and baselines near 1 mm and 2 m.
    check_plausible(rig.left, "left.yaml")
    check_plausible(rig.right, "right.yaml")
    for b in (0.0011, 1.99):
        P = _P(rig.right, 0, 3, -rig.right.P[0, 0] * b)
        assert StereoRig.from_cameras(rig.left, rig.right.with_(P=P)).baseline_m == pytest.approx(b, rel=1e-2)
