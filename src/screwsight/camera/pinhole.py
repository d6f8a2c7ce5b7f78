"""A pinhole camera with plumb_bob (Brown-Conrady) lens distortion.

Conventions (``docs/camera.md``, REP 103): points are given in the camera's
RAW optical frame (z forward along the viewing direction, x right, y down in
the image), metres. Pixel coordinates ``uv_px`` have u to the right and v
down with the origin at the centre of the top-left pixel (OpenCV, ROS).

"Raw" pixels are those of the image the camera delivers (distorted);
"ideal" pixels are those of a distortion-free pinhole camera with the same K.
The rectification rotation ``R`` and projection matrix ``P`` are carried for
the stereo rig (:class:`screwsight.camera.StereoRig`); :meth:`project`,
:meth:`backproject`, :meth:`distort` and :meth:`undistort` use K and D only.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import CalibrationError

__all__ = ["PinholeCamera", "SUPPORTED_DISTORTION_MODELS", "check_camera_fields"]

#: Distortion models this camera model implements. ``none`` means D = 0.
SUPPORTED_DISTORTION_MODELS = ("plumb_bob", "none")

# Newton iterations of the undistortion: quadratic convergence reaches 1e-15
# in the normalised plane in 4-6 steps inside the image; 20 is a safe cap.
_NEWTON_ITERS = 20
_NEWTON_TOL = 1e-15


_ZERO3 = np.zeros(3)
_FOLD_S_MAX = 1e4  # squared ideal radius beyond which a fold is not looked for (see _fold_r2)
_EYE3 = np.eye(3)
# cv2.undistortPoints' fixed-point steps (see PinholeCamera.undistort_normalized).
_UNDISTORT_CRITERIA = (1, 20, 0.0)  # cv2.TERM_CRITERIA_COUNT: 20 steps
# Up to this many points `project` distorts through cv2.projectPoints, beyond
# it with numpy: OpenCV's Python binding always computes the Jacobians too
# (2N x 15), so its time grows ~6x faster with N (measured, one core: 8
# points 4.9 against 23 us, 100 points 19 against 18, 1000 points 235 against
# 39, 5000 points 1400 against 77; the same values to 1e-16).
_CV2_PROJECT_MAX_POINTS = 100


def _fold_r2(D: np.ndarray) -> float:
    """Squared ideal radius of the plumb_bob model's fold, ``inf`` if it has none.

    The radial distortion ``r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` grows with the
    ideal radius ``r`` until its derivative ``1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3``
    (``s = r^2``) first reaches 0; past that the polynomial turns back and
    would image rays from outside the field of view inside the image.
    """
    k1, k2, _, _, k3 = (float(x) for x in D)
    # Only s <= _FOLD_S_MAX matters (r = 100: 89.4 deg off the axis); a term that
    # stays below 1e-9 there is dropped (a denormal k2 would overflow np.roots).
    coef = [7.0 * k3, 5.0 * k2, 3.0 * k1]
    while coef and abs(coef[0]) * _FOLD_S_MAX ** len(coef) < 1e-9:
        coef.pop(0)
    if not coef:
        return float("inf")
    roots = np.roots(coef + [1.0])
    s = [r.real for r in roots if abs(r.imag) <= 1e-9 * max(1.0, abs(r)) and 0 < r.real <= _FOLD_S_MAX]
    return float(min(s)) if s else float("inf")


def _as_float_array(value: object, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationError(f"{what} is not numeric") from None
    if a.size != int(np.prod(shape)):
        raise CalibrationError(f"{what} has {a.size} values, expected {int(np.prod(shape))}")
    a = a.reshape(shape)
    if not np.all(np.isfinite(a)):
        raise CalibrationError(f"{what} contains non-finite values")
    a.setflags(write=False)
    return a


def check_camera_fields(
    width: object,
    height: object,
    K: object,
    D: object,
    R: object | None,
    P: object | None,
    distortion_model: str,
    who: str,
) -> dict[str, object]:
    """Validate and convert the fields of a :class:`PinholeCamera`.

    ``who`` (a file name or camera name) starts every error message, so the
    calibration reader reports "left.yaml: camera_matrix has 8 values, expected 9".

    Returns
    -------
    dict
        ``width, height`` (int), ``K, D, R, P`` (read-only float arrays),
        ``distortion_model`` (str).
    """
    try:
        w, h = int(width), int(height)  # type: ignore[call-overload]
    except (TypeError, ValueError):
        raise CalibrationError(f"{who}: image size {width!r}x{height!r} is not integer") from None
    if w != width or h != height or w <= 0 or h <= 0:
        raise CalibrationError(f"{who}: image size {width!r}x{height!r} is not a positive integer")
    Ka = _as_float_array(K, (3, 3), f"{who}: camera_matrix")
    if Ka[0, 0] <= 0 or Ka[1, 1] <= 0 or Ka[1, 0] != 0 or not np.array_equal(Ka[2], [0.0, 0.0, 1.0]):
        raise CalibrationError(
            f"{who}: camera_matrix {Ka.ravel().tolist()} is not an intrinsic matrix (fx, fy > 0, last row 0 0 1)"
        )
    model = str(distortion_model)
    if model not in SUPPORTED_DISTORTION_MODELS:
        raise CalibrationError(f"{who}: distortion_model {model!r} not supported (plumb_bob)")
    Da = _as_float_array(D, (5,), f"{who}: distortion_coefficients")
    if model == "none" and np.any(Da != 0):
        raise CalibrationError(f"{who}: distortion_model 'none' with non-zero distortion_coefficients")
    Ra = _as_float_array(np.eye(3) if R is None else R, (3, 3), f"{who}: rectification_matrix")
    ortho = float(np.max(np.abs(Ra.T @ Ra - np.eye(3))))
    if ortho > 1e-6 or np.linalg.det(Ra) < 0:
        raise CalibrationError(f"{who}: rectification_matrix is not a rotation (max |R^T R - I| = {ortho:.3g})")
    Pa = _as_float_array(np.hstack([Ka, np.zeros((3, 1))]) if P is None else P, (3, 4), f"{who}: projection_matrix")
    if Pa[0, 0] <= 0 or Pa[1, 1] <= 0 or np.linalg.matrix_rank(Pa[:, :3]) < 3:
        raise CalibrationError(f"{who}: projection_matrix {Pa.ravel().tolist()} has fx' or fy' <= 0")
    return {"width": w, "height": h, "K": Ka, "D": Da, "R": Ra, "P": Pa, "distortion_model": model}


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """One camera: image size, intrinsics K, plumb_bob distortion D, and the
    rectification R, P of a stereo pair (ROS ``sensor_msgs/CameraInfo``).

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    K : array_like, shape (3, 3)
        Intrinsic matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` of the raw image.
    D : array_like, shape (5,)
        plumb_bob coefficients ``k1, k2, p1, p2, k3`` (OpenCV order).
    R : array_like, shape (3, 3), optional
        Rectification rotation (ROS ``rectification_matrix``): maps raw optical
        frame directions into the rectified frame. Identity by default.
    P : array_like, shape (3, 4), optional
        Projection matrix of the rectified image (ROS ``projection_matrix``);
        ``[K | 0]`` by default.
    name : str
        Camera name (``camera_name`` in the YAML).
    distortion_model : str
        ``plumb_bob`` or ``none`` (then D must be zero).

    Notes
    -----
    Arrays are stored read-only; equality compares every field exactly
    (``np.array_equal``), which is what the YAML round trip promises.
    """

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R: np.ndarray | None = None
    P: np.ndarray | None = None
    name: str = "camera"
    distortion_model: str = "plumb_bob"

    def __post_init__(self) -> None:
        fields = check_camera_fields(
            self.width, self.height, self.K, self.D, self.R, self.P, self.distortion_model,
            who=str(self.name) or "camera",
        )
        for k, v in fields.items():
            object.__setattr__(self, k, v)
        object.__setattr__(self, "name", str(self.name))
        # Asked at every projection; the fields are frozen and their arrays read-only.
        object.__setattr__(self, "_has_distortion", bool(np.any(self.D != 0)))
        object.__setattr__(self, "_fold_r2", _fold_r2(self.D))

    # --- equality -------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PinholeCamera):
            return NotImplemented
        return (
            self.width == other.width
            and self.height == other.height
            and self.name == other.name
            and self.distortion_model == other.distortion_model
            and all(np.array_equal(getattr(self, k), getattr(other, k)) for k in "KDRP")
        )

    __hash__ = None  # type: ignore[assignment]  # arrays inside: not hashable

    # --- properties -----------------------------------------------------
    @property
    def fx(self) -> float:
        """Focal length along u, px."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along v, px."""
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        """Principal point u, px."""
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        """Principal point v, px."""
        return float(self.K[1, 2])

    @property
    def size(self) -> tuple[int, int]:
        """Image size ``(width, height)`` in pixels (OpenCV order)."""
        return (self.width, self.height)

    @property
    def has_distortion(self) -> bool:
        """Any distortion coefficient non-zero."""
        return self._has_distortion

    def with_(self, **changes: object) -> PinholeCamera:
        """A copy with some fields replaced (``dataclasses.replace``).

        R and P are kept as they are: replacing K of an unrectified camera
        leaves P at the old ``[K | 0]`` unless P is replaced too.
        """
        return replace(self, **changes)

    def scaled(self, factor: float) -> PinholeCamera:
        """The same camera for an image resized by ``factor`` (e.g. 0.5 for half size).

        K and P scale about the pixel-centre origin convention:
        ``u' = factor * (u + 0.5) - 0.5``. D and R are unchanged.
        """
        w, h = round(self.width * factor), round(self.height * factor)
        S = np.array([[factor, 0, 0.5 * factor - 0.5], [0, factor, 0.5 * factor - 0.5], [0, 0, 1]])
        return replace(self, width=w, height=h, K=S @ self.K, P=S @ self.P)

    # --- normalised plane <-> pixels -----------------------------------
    def _to_px(self, xy: np.ndarray) -> np.ndarray:
        K = self.K
        out = np.empty((len(xy), 2))
        out[:, 0] = K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2]
        out[:, 1] = K[1, 1] * xy[:, 1] + K[1, 2]
        return out

    def _from_px(self, uv: np.ndarray) -> np.ndarray:
        K = self.K
        y = (uv[:, 1] - K[1, 2]) / K[1, 1]
        x = (uv[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        return np.column_stack([x, y])

    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """plumb_bob on normalised coordinates: ideal ``(x, y)`` (N, 2) -> distorted (N, 2)."""
        k1, k2, p1, p2, k3 = self.D
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        out = np.empty((len(xy), 2))
        out[:, 0] = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        out[:, 1] = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return out

    def undistort_normalized(self, xy_d: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`distort_normalized`, (N, 2) -> (N, 2), to machine precision.

        OpenCV's ``undistortPoints`` (fixed-point steps, C++) first, with 20
        steps instead of its default 5 (which leave 0.1 px and more near the
        corners of a wide lens): inside the image they reach ~1e-14 in the
        normalised plane (``backproject`` of a detection's 8 pixels 193 -> 45
        us, of the whole 640 x 480 image 189 -> 116 ms, against Newton alone).
        Every result is checked (distorted back to
        within 1e-9, and before the fold); the points that fail go through
        Newton's method with the analytic Jacobian (:meth:`_undistort_newton`),
        which converges where the fixed-point steps do not. Points with no
        solution (beyond the fold of a strong barrel model) come back as NaN.
        """
        xy_d = np.asarray(xy_d, dtype=float).reshape(-1, 2)
        if not self.has_distortion:
            return xy_d.copy()
        import cv2

        xy = cv2.undistortPoints(np.ascontiguousarray(xy_d).reshape(-1, 1, 2), _EYE3, self.D,
                                 criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
        bad = ~self._inverts(xy, xy_d)
        if bad.any():
            xy[bad] = self._undistort_newton(xy_d[bad])
        return xy

    def _inverts(self, xy: np.ndarray, xy_d: np.ndarray) -> np.ndarray:
        """True where ideal ``xy`` (N, 2) distorts to ``xy_d`` (to 1e-9) before the fold: the physical ray."""
        back = self.distort_normalized(xy)
        return np.all(np.abs(back - xy_d) < 1e-9 * (1.0 + np.abs(xy_d)), axis=1) & self._before_fold(xy)

    def _undistort_newton(self, xy_d: np.ndarray) -> np.ndarray:
        """:meth:`undistort_normalized` by Newton's method alone; NaN where it finds no physical ray."""
        k1, k2, p1, p2, k3 = self.D
        xd, yd = xy_d[:, 0], xy_d[:, 1]
        # Start from one fixed-point step (the radial term inverted at r_d):
        # within the image Newton then needs 3-5 steps.
        r2 = xd * xd + yd * yd
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = xd / radial, yd / radial
        for _ in range(_NEWTON_ITERS):
            # Whole-array steps (no per-point bookkeeping): a converged point's
            # step is ~0, and masking would cost more than it saves.
            xx, yy, xy2 = x * x, y * y, x * y
            r2 = xx + yy
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
            fx_ = x * radial + 2.0 * p1 * xy2 + p2 * (r2 + 2.0 * xx) - xd
            fy_ = y * radial + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy2 - yd
            b = 2.0 * xy2 * dradial + 2.0 * p1 * x + 2.0 * p2 * y  # d fx / d y = d fy / d x
            a = radial + 2.0 * xx * dradial + 2.0 * p1 * y + 6.0 * p2 * x
            d = radial + 2.0 * yy * dradial + 6.0 * p1 * y + 2.0 * p2 * x
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                det = a * d - b * b
                dx = (d * fx_ - b * fy_) / det
                dy = (a * fy_ - b * fx_) / det
            x = x - dx
            y = y - dy
            step = np.maximum(np.abs(dx), np.abs(dy))
            if not np.any(step > _NEWTON_TOL):  # NaN steps compare False: they stop too
                break
        xy = np.column_stack([x, y])
        # Reject non-converged points and solutions past the fold (where the
        # model is no longer monotonic the "inverse" is not the physical ray).
        xy[~self._inverts(xy, xy_d)] = np.nan
        return xy

    def _before_fold(self, xy: np.ndarray) -> np.ndarray:
        """True where the radial distortion is still increasing with the ideal radius (``r^2 <`` :func:`_fold_r2`)."""
        return xy[:, 0] ** 2 + xy[:, 1] ** 2 < self._fold_r2

    # --- public API -----------------------------------------------------
    def project(self, p_cam: np.ndarray, distort: bool = True) -> np.ndarray:
        """Project 3D points to pixels.

        Parameters
        ----------
        p_cam : array_like, shape (N, 3) or (3,)
            Points in the raw optical frame, metres; z > 0 in front.
        distort : bool
            True: raw (distorted) pixels as the camera images them;
            False: ideal pinhole pixels with the same K.

        Returns
        -------
        uv_px : ndarray, shape (N, 2)
            NaN for points with z <= 0 (behind the camera) and, with
            ``distort``, for rays past the fold of the distortion model
            (where the polynomial turns back; none for the usual lenses).
        """
        p = np.asarray(p_cam, dtype=float).reshape(-1, 3)
        if distort and self.has_distortion and 0 < len(p) <= _CV2_PROJECT_MAX_POINTS:
            import cv2

            # OpenCV's plumb_bob is this model's (distort_normalized, to 1e-13 px),
            # ~5x faster on the few points of a frame; with an identity camera
            # matrix it returns the distorted normalised coordinates, and _to_px
            # applies K with its skew (which OpenCV ignores).
            xy = cv2.projectPoints(np.ascontiguousarray(p), _ZERO3, _ZERO3, _EYE3, self.D)[0].reshape(-1, 2)
            z = p[:, 2]
            bad = ~(z > 0)
            if np.isfinite(self._fold_r2):
                bad |= p[:, 0] ** 2 + p[:, 1] ** 2 >= self._fold_r2 * (z * z)
            if bad.any():
                xy[bad] = np.nan
            return self._to_px(xy)
        z = p[:, 2:]
        # (divide only in front: no warnings, and NaN behind the camera)
        xy = np.divide(p[:, :2], z, out=np.full((len(p), 2), np.nan), where=z > 0)
        if distort and self.has_distortion:
            xy = self._distort_checked(xy)
        return self._to_px(xy)

    def _distort_checked(self, xy: np.ndarray) -> np.ndarray:
        # Past the fold of a strong barrel model the polynomial turns back and
        # would put rays from outside the field of view inside the image.
        xy_d = self.distort_normalized(xy)
        xy_d[~self._before_fold(xy)] = np.nan
        return xy_d

    def backproject(self, uv_px: np.ndarray, distorted: bool = True) -> np.ndarray:
        """Viewing rays of pixels.

        Parameters
        ----------
        uv_px : array_like, shape (N, 2) or (2,)
            Pixel coordinates.
        distorted : bool
            True: ``uv_px`` are raw image pixels (undistorted here);
            False: ideal pinhole pixels.

        Returns
        -------
        rays : ndarray, shape (N, 3)
            Rays ``(x, y, 1)`` in the raw optical frame (z = 1, not unit
            length): the 3D point at depth z is ``z * ray``. NaN where a raw
            pixel has no ray (beyond the distortion model's fold).
        """
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        xy = self._from_px(uv)
        if distorted and self.has_distortion:
            xy = self.undistort_normalized(xy)
        rays = np.column_stack([xy, np.ones(len(xy))])
        rays[np.isnan(xy).any(axis=1)] = np.nan
        return rays

    def distort(self, uv_ideal_px: np.ndarray) -> np.ndarray:
        """Ideal pinhole pixels (N, 2) -> raw pixels (N, 2), both with K (no R)."""
        uv = np.asarray(uv_ideal_px, dtype=float).reshape(-1, 2)
        return self._to_px(self._distort_checked(self._from_px(uv)))

    def undistort(self, uv_raw_px: np.ndarray) -> np.ndarray:
        """Raw pixels (N, 2) -> ideal pinhole pixels (N, 2), both with K (no R)."""
        uv = np.asarray(uv_raw_px, dtype=float).reshape(-1, 2)
        return self._to_px(self.undistort_normalized(self._from_px(uv)))

    def in_image(self, uv_px: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """(N,) bool: pixel inside the image (pixel-centre convention), ``margin_px`` inside the border."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        lo = -0.5 + margin_px
        return (
            (uv[:, 0] >= lo) & (uv[:, 0] <= self.width - 0.5 - margin_px)
            & (uv[:, 1] >= lo) & (uv[:, 1] <= self.height - 0.5 - margin_px)
        )

