"""Calibration files: ROS camera_info YAML (read and write), OpenCV FileStorage YAML (read).

The pair ``left.yaml`` / ``right.yaml`` that ROS ``camera_calibration``
writes for a stereo camera fully defines the rig: intrinsics, distortion and,
through the rectification R and projection P, the left-to-right extrinsics
(``StereoRig.from_cameras``).

Read tolerantly, write exactly:

- ROS camera_info YAML, including the field-name typos found in the wild
  (``distortion_coefficents``, ``camera_model`` for ``distortion_model``), a
  missing ``distortion_model`` (then plumb_bob with 5 coefficients or none
  with 0), and the flat ``K/D/R/P`` / ``k/d/r/p`` lists plus
  ``width/height`` of a dumped ``sensor_msgs/CameraInfo`` message;
- OpenCV FileStorage YAML (``%YAML:1.0`` or ``%YAML 1.2`` header,
  ``!!opencv-matrix`` nodes), with the keys OpenCV samples use
  (``camera_matrix``/``cameraMatrix``/``K``, ``distortion_coefficients``/
  ``dist_coeffs``/``distCoeffs``/``D``, ``image_width``/``image_height`` or
  ``image_size``/``imageSize``).

:func:`write_camera_info` writes exactly the layout of ROS
``camera_calibration`` with ``repr`` floats, so a write/read round trip is
bit-exact.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import CalibrationError
from ..fileio import atomic_write_text
from .pinhole import PinholeCamera, check_camera_fields
from .stereo import StereoRig

__all__ = ["read_camera_info", "write_camera_info", "load_stereo", "save_stereo", "format_camera_info",
           "check_plausible", "FOV_RANGE_DEG", "MAX_CORNER_STRETCH"]

_KEYS = {
    "K": ("camera_matrix", "K", "k", "cameraMatrix", "intrinsic_matrix", "intrinsics"),
    "D": ("distortion_coefficients", "distortion_coefficents", "D", "d", "dist_coeffs", "distCoeffs",
          "distortion", "dist_coeff"),
    "R": ("rectification_matrix", "R", "r"),
    "P": ("projection_matrix", "P", "p"),
    "model": ("distortion_model", "camera_model"),
    "width": ("image_width", "width"),
    "height": ("image_height", "height"),
    "size": ("image_size", "imageSize"),
    "name": ("camera_name", "name"),
}
_MATRIX_SHAPES = {"K": (3, 3), "R": (3, 3), "P": (3, 4)}
#: Fields of view a camera may have along an image axis, degrees (from fx over
#: the width, fy over the height, without distortion): under 1 deg is a
#: telescope, over 170 deg a fisheye that plumb_bob cannot model. For 640 px:
#: fx between 28 and 36 700 px.
FOV_RANGE_DEG = (1.0, 170.0)
#: Largest stretch of the image corners by the distortion (distorted over ideal
#: radius): 2 is 100 % pincushion; real lenses stay within a few per cent, so
#: more is a mistyped coefficient (k1 = 50 stretches a 640 x 480 image's
#: corners 3.6 times).
MAX_CORNER_STRETCH = 2.0
_FIELD_NAMES = {"K": "camera_matrix", "D": "distortion_coefficients", "R": "rectification_matrix",
                "P": "projection_matrix"}
# Spellings of the distortion models that are plumb_bob under another name.
_PLUMB_BOB_ALIASES = {"plumb_bob", "radtan", "radial-tangential", "pinhole"}


class _OpenCVMatrix(dict):
    """An ``!!opencv-matrix`` node: ``{rows, cols, dt, data}``."""


class _Loader(yaml.SafeLoader):
    """SafeLoader that also understands OpenCV's ``!!opencv-matrix`` tag."""


def _construct_opencv_matrix(loader: yaml.SafeLoader, node: yaml.Node) -> _OpenCVMatrix:
    return _OpenCVMatrix(loader.construct_mapping(node, deep=True))  # type: ignore[arg-type]


_Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", _construct_opencv_matrix)
_Loader.add_constructor("tag:yaml.org,2002:opencv-nd-matrix", _construct_opencv_matrix)


def _load_yaml(path: Path) -> dict[str, Any]:
    """Parse a calibration file (ROS or OpenCV YAML) into a mapping."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CalibrationError(f"{path}: calibration file not found") from None
    except IsADirectoryError:
        raise CalibrationError(f"{path}: is a folder, not a calibration file") from None
    except UnicodeDecodeError as exc:
        raise CalibrationError(f"{path}: not a text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot read ({exc.strerror})") from None
    # OpenCV writes "%YAML:1.0" (not valid YAML) or "%YAML 1.2" (PyYAML knows
    # only 1.1): blank the directive, keeping the line numbers of the rest.
    m = re.match(r"\s*%YAML[: ]\s*\d+\.\d+[^\n]*", text)
    if m:
        text = " " * len(m.group(0)) + text[m.end():]
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise CalibrationError(f"{path}:{where}: YAML parse error: {problem}") from None
    if not isinstance(data, dict):
        raise CalibrationError(f"{path}: not a YAML mapping of calibration fields")
    return data


def _get(data: dict[str, Any], key: str) -> tuple[str | None, Any]:
    for name in _KEYS[key]:
        if name in data:
            return name, data[name]
    return None, None


def _numbers(values: Any, where: str) -> list[float]:
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool):
            raise CalibrationError(f"{where} data[{i}] {v!r} is not a number")
        if isinstance(v, (int, float)):
            out.append(float(v))
            continue
        try:
            # PyYAML reads "1e-05" (no dot) as a string; float() does not mind.
            out.append(float(str(v).strip()))
        except ValueError:
            raise CalibrationError(f"{where} data[{i}] {v!r} is not a number") from None
    return out


def _matrix(value: Any, where: str, expected: tuple[int, int] | None) -> np.ndarray:
    """A matrix field as a flat float array, checked against ``rows, cols`` and the expected shape."""
    rows = cols = None
    if isinstance(value, dict):
        if "data" not in value:
            raise CalibrationError(f"{where} has no data")
        rows, cols, data = value.get("rows"), value.get("cols"), value["data"]
    else:
        data = value
    if data is None:
        data = []
    if isinstance(data, (int, float, str)) and not isinstance(data, bool):
        data = [data]
    if not isinstance(data, list):
        raise CalibrationError(f"{where} data is not a list of numbers")
    if data and all(isinstance(r, list) for r in data):  # nested rows
        data = [x for r in data for x in r]
    flat = _numbers(data, where)
    if rows is not None and cols is not None:
        try:
            r, c = int(rows), int(cols)
        except (TypeError, ValueError):
            raise CalibrationError(f"{where} rows/cols {rows!r}x{cols!r} are not integers") from None
        if r * c != len(flat):
            raise CalibrationError(f"{where} has {len(flat)} values but rows x cols = {r}x{c}")
        if expected is not None and (r, c) != expected and r * c == expected[0] * expected[1]:
            raise CalibrationError(f"{where} is {r}x{c}, expected {expected[0]}x{expected[1]}")
    if expected is not None and len(flat) != expected[0] * expected[1]:
        raise CalibrationError(f"{where} has {len(flat)} values, expected {expected[0] * expected[1]}")
    return np.array(flat, dtype=float)


def read_camera_info(path: str | os.PathLike[str]) -> PinholeCamera:
    """Read one camera's calibration.

    Parameters
    ----------
    path : path-like
        ROS camera_info YAML or OpenCV FileStorage YAML.

    Returns
    -------
    PinholeCamera
        R and P default to identity and ``[K | 0]`` where the file has none
        (OpenCV files of a single camera).

    Raises
    ------
    CalibrationError
        One line naming the file and the field (or the line of a YAML error);
        also a camera no lens can have (:func:`check_plausible`).
    """
    path = Path(path)
    data = _load_yaml(path)
    fname = str(path)

    kname, kval = _get(data, "K")
    if kname is None:
        raise CalibrationError(f"{fname}: no camera_matrix (K)")
    fields: dict[str, np.ndarray | None] = {"K": _matrix(kval, f"{fname}: {kname}", (3, 3)).reshape(3, 3)}

    dname, dval = _get(data, "D")
    D = np.zeros(0) if dname is None else _matrix(dval, f"{fname}: {dname}", None)
    mname, mval = _get(data, "model")
    model = "" if mval is None else str(mval).strip()
    if model == "":
        model = "none" if D.size == 0 else "plumb_bob"
    elif model.lower() in _PLUMB_BOB_ALIASES:
        model = "plumb_bob"
    if model not in ("plumb_bob", "none"):
        raise CalibrationError(f"{fname}: {mname or 'distortion_model'} {model!r} not supported (plumb_bob)")
    if model == "none":
        if np.any(D):
            raise CalibrationError(f"{fname}: distortion_model 'none' but {dname} are not all 0")
        D = np.zeros(5)
    elif D.size in (4, 5) or (D.size == 8 and not np.any(D[5:])):
        # OpenCV accepts 4 (k3 = 0), and writes 8 when the rational terms are 0.
        D = np.concatenate([D, np.zeros(5)])[:5]
    else:
        raise CalibrationError(f"{fname}: {dname or 'distortion_coefficients'} has {D.size} values, expected 5 (plumb_bob)")
    fields["D"] = D

    for key in ("R", "P"):
        name, val = _get(data, key)
        fields[key] = None if name is None else _matrix(val, f"{fname}: {name}", _MATRIX_SHAPES[key]).reshape(
            _MATRIX_SHAPES[key]
        )
    if fields["P"] is not None and not np.any(fields["P"]):
        fields["P"] = None  # an all-zero P in a dumped message means "not rectified"

    wname, width = _get(data, "width")
    hname, height = _get(data, "height")
    if wname is None or hname is None:
        sname, sval = _get(data, "size")
        if sname is not None:
            wh = _numbers(sval if isinstance(sval, list) else [sval], f"{fname}: {sname}")
            if len(wh) != 2:
                raise CalibrationError(f"{fname}: {sname} has {len(wh)} values, expected 2 (width, height)")
            width, height = wh
        else:
            raise CalibrationError(f"{fname}: no {'image_width' if wname is None else 'image_height'}")
    for what, v in (("image_width", width), ("image_height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or v <= 0:
            raise CalibrationError(f"{fname}: {what} {v!r} is not a positive integer")
    width, height = int(width), int(height)

    _, name = _get(data, "name")
    name = path.stem if name is None else str(name)
    checked = check_camera_fields(width, height, fields["K"], fields["D"], fields["R"], fields["P"], model, who=fname)
    camera = PinholeCamera(
        checked["width"], checked["height"], checked["K"], checked["D"], checked["R"], checked["P"],
        name=name, distortion_model=model,
    )
    check_plausible(camera, fname)
    return camera


def check_plausible(camera: PinholeCamera, who: str) -> None:
    """Refuse a camera no lens can have; the bounds are in docs/camera.md.

    - the principal point (``cx, cy`` of ``camera_matrix`` and of
      ``projection_matrix``) inside the image: an optical axis off the
      sensor is a mistyped number;
    - a field of view of :data:`FOV_RANGE_DEG` along each axis, for the raw
      (``fx``, ``fy``) and the rectified (``fx'``, ``fy'``) focal length;
    - a lens model that does not fold back inside the image: every image
      corner must have its ray before the fold (where the radial distortion
      stops growing, :meth:`PinholeCamera.undistort` gives NaN past it), and
      the distortion stretches the corners at most :data:`MAX_CORNER_STRETCH`
      times.

    Parameters
    ----------
    camera : PinholeCamera
    who : str
        The file name, the start of the message.

    Raises
    ------
    CalibrationError
        One line naming the file and the field.
    """
    import math

    w, h = camera.width, camera.height
    for field, M in (("camera_matrix", camera.K), ("projection_matrix", camera.P)):
        prime = "'" if field == "projection_matrix" else ""
        for axis, c, n in (("cx", M[0, 2], w), ("cy", M[1, 2], h)):
            # Pixel-centre convention: the image spans -0.5 .. n - 0.5.
            if not -0.5 <= c <= n - 0.5:
                raise CalibrationError(f"{who}: {field} {axis}{prime} = {float(c)!r} px is outside the {w}x{h} image "
                                       f"(expected -0.5 to {n - 0.5:g})")
        lo, hi = FOV_RANGE_DEG
        for axis, f, n in (("fx", M[0, 0], w), ("fy", M[1, 1], h)):
            fov = 2.0 * math.degrees(math.atan(n / (2.0 * f)))
            if not lo <= fov <= hi:
                raise CalibrationError(f"{who}: {field} {axis}{prime} = {float(f)!r} px gives a {fov:.3g} deg field of "
                                       f"view over {n} px, expected {lo:g}-{hi:g} deg")
    if not camera.has_distortion:
        return
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    centre = np.array([camera.cx, camera.cy])
    focal = np.array([camera.fx, camera.fy])
    ideal = (camera.undistort(corners) - centre) / focal
    dist = (corners - centre) / focal
    coeffs = ", ".join(f"{v:g}" for v in camera.D)
    for uv, xi, xd in zip(corners, ideal, dist):
        if not np.all(np.isfinite(xi)):
            raise CalibrationError(f"{who}: distortion_coefficients [{coeffs}] fold back inside the image: the corner "
                                   f"({uv[0]:g}, {uv[1]:g}) px has no ray (the lens model stops being monotonic)")
        ri, rd = float(np.hypot(*xi)), float(np.hypot(*xd))
        if ri > 0 and rd / ri > MAX_CORNER_STRETCH:
            raise CalibrationError(f"{who}: distortion_coefficients [{coeffs}] stretch the corner ({uv[0]:g}, "
                                   f"{uv[1]:g}) px {rd / ri:.3g} times, expected at most {MAX_CORNER_STRETCH:g} "
                                   "(real lenses: a few per cent)")


def _fmt(x: float) -> str:
    """Shortest exact float text that YAML 1.1 (PyYAML) also reads as a float."""
    r = repr(float(x))
    if "e" in r and "." not in r:  # "1e-05" is a string to YAML 1.1
        m, e = r.split("e")
        r = f"{m}.0e{e}"
    return r


def _yaml_name(name: str) -> str:
    # Quote only when plain YAML would not read the name back as this string.
    try:
        if yaml.safe_load(name) == name and "\n" not in name and name.strip() == name:
            return name
    except yaml.YAMLError:
        pass
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def format_camera_info(camera: PinholeCamera) -> str:
    """The ROS camera_info YAML text of ``camera`` (see :func:`write_camera_info`)."""

    def block(key: str, M: np.ndarray) -> str:
        M = np.atleast_2d(M)
        return (f"{key}:\n  rows: {M.shape[0]}\n  cols: {M.shape[1]}\n"
                f"  data: [{', '.join(_fmt(v) for v in M.ravel())}]\n")

    return (
        f"image_width: {camera.width}\n"
        f"image_height: {camera.height}\n"
        f"camera_name: {_yaml_name(camera.name)}\n"
        + block("camera_matrix", camera.K)
        + f"distortion_model: {camera.distortion_model}\n"
        + block("distortion_coefficients", camera.D.reshape(1, -1))
        + block("rectification_matrix", camera.R)
        + block("projection_matrix", camera.P)
    )


def write_camera_info(path: str | os.PathLike[str], camera: PinholeCamera) -> Path:
    """Write ``camera`` as ROS camera_info YAML, atomically.

    The layout is the one ROS ``camera_calibration`` writes (``image_width``,
    ``image_height``, ``camera_name``, ``camera_matrix``, ``distortion_model``,
    ``distortion_coefficients``, ``rectification_matrix``,
    ``projection_matrix``, each matrix as ``{rows, cols, data}``), with the
    numbers as ``repr`` floats so :func:`read_camera_info` gives back an
    identical camera.
    """
    try:
        return atomic_write_text(path, format_camera_info(camera))
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot write ({exc.strerror or exc})") from None


def load_stereo(left_path: str | os.PathLike[str], right_path: str | os.PathLike[str]) -> StereoRig:
    """Read a stereo pair's two calibration files and check that they belong together.

    Checks: each camera plausible (:func:`read_camera_info`); same image
    size; the left camera's ``P[0][3]`` and ``P[1][3]`` are 0; the right's
    ``P[0][3] = -fx' * baseline`` is not positive (positive means the files
    are swapped); then :class:`StereoRig`'s own checks: the rectified
    intrinsics agree, the right ``P[1][3]`` is 0 (the rectified cameras differ
    only along x) and the baseline is within
    :data:`screwsight.camera.stereo.BASELINE_RANGE_M` (1 mm to 2 m; zero is a
    monocular calibration).

    Returns
    -------
    StereoRig
        With ``T_right_left`` recovered from R1, R2 and P2.
    """
    lp, rp = Path(left_path), Path(right_path)
    left = read_camera_info(lp)
    right = read_camera_info(rp)
    if left.size != right.size:
        raise CalibrationError(
            f"{rp}: image size {right.width}x{right.height} differs from {lp}'s {left.width}x{left.height}"
        )
    if left.P[0, 3] != 0.0 or left.P[1, 3] != 0.0:
        raise CalibrationError(
            f"{lp}: projection_matrix P[0][3] = {float(left.P[0, 3])!r}, expected 0 for the left camera "
            "(are left and right swapped?)"
        )
    if right.P[0, 3] > 0.0:
        raise CalibrationError(
            f"{rp}: projection_matrix P[0][3] = {float(right.P[0, 3])!r} > 0: this camera is left of the other "
            "(are left and right swapped?)"
        )
    try:
        return StereoRig.from_cameras(left, right)
    except CalibrationError as exc:
        # The rig names the camera by its camera_name; the file says more.
        raise CalibrationError(f"{rp}: {str(exc).removeprefix(f'{right.name}: ')}") from None


def save_stereo(folder: str | os.PathLike[str], rig: StereoRig) -> tuple[Path, Path]:
    """Write ``folder/left.yaml`` and ``folder/right.yaml`` (atomically, each)."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CalibrationError(f"{folder}: cannot create the calibration folder ({exc.strerror or exc})") from None
    return write_camera_info(folder / "left.yaml", rig.left), write_camera_info(folder / "right.yaml", rig.right)
