"""A calibrated, rectified stereo pair.

Frames (``docs/camera.md``):

- ``left`` / ``right``: the RAW optical frames of the two cameras (z forward,
  x right, y down). The recordings' ``T_base_camera`` is the raw left frame,
  so every 3D result here is in the raw left frame.
- ``left_rect`` / ``right_rect``: the rectified frames, ``p_left_rect =
  left.R @ p_left``; the rectified images share the rows (epipolar lines are
  horizontal) and the rectified cameras differ only by the baseline along x.

``T_right_left`` maps raw-left points into the raw right frame, the ``R, T`` of
``cv2.stereoCalibrate`` / ``cv2.stereoRectify``. The ROS files carry it
implicitly: ``T_right_left = [R2^T R1 | R2^T t]`` with ``t = P2[:, :3]^-1
P2[:, 3]`` (``P2[0, 3] = -fx' * baseline``).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ..errors import CalibrationError, ImageError
from ..transforms import check_rigid, make_transform
from .pinhole import PinholeCamera

__all__ = ["StereoRig", "BASELINE_RANGE_M"]

#: Baselines a rig may have, metres. A wrist stereo camera: under 1 mm the
#: disparity at the pass's 0.3 m is under 2 px for a 500 px lens (no depth,
#: and a P[0][3] that small is a unit slip or a monocular file); over 2 m the
#: two cameras could not sit on one wrist (the PA-10 reaches 1.1 m).
BASELINE_RANGE_M = (0.001, 2.0)


class StereoRig:
    """Two calibrated cameras whose R and P hold the rectification.

    Construct with :meth:`from_extrinsics` (after a calibration) or
    :meth:`from_cameras` (from the two ROS calibration files).

    Attributes
    ----------
    left, right : PinholeCamera
        Raw intrinsics and distortion, with the rectification R and P.
    T_right_left : ndarray, shape (4, 4)
        Raw left optical frame -> raw right optical frame, metres.
    baseline_m : float
        Distance between the optical centres, metres.

    Raises
    ------
    CalibrationError
        Image sizes differ, the rectified intrinsics differ in more than cx,
        the right ``P[1][3]`` is not 0, or the baseline is outside
        :data:`BASELINE_RANGE_M` (1 mm to 2 m).
    """

    def __init__(self, left: PinholeCamera, right: PinholeCamera, T_right_left: np.ndarray) -> None:
        if left.size != right.size:
            raise CalibrationError(f"right camera: image size {right.size} differs from the left camera's {left.size}")
        self.left = left
        self.right = right
        T = check_rigid(T_right_left, "T_right_left")
        T.setflags(write=False)
        self.T_right_left = T
        self.baseline_m = float(np.linalg.norm(T[:3, 3]))
        P1, P2 = left.P, right.P
        # Disparity math below assumes the OpenCV/ROS horizontal layout: one
        # rectified intrinsic matrix (cx may differ), right camera along +x.
        A, B = P1[:, :3].copy(), P2[:, :3].copy()
        A[0, 2] = B[0, 2] = 0.0
        if not np.allclose(A, B, rtol=1e-6, atol=1e-6):
            raise CalibrationError(
                f"{right.name}: projection_matrix intrinsics {P2[:, :3].ravel().tolist()} differ from "
                f"{left.name}'s {P1[:, :3].ravel().tolist()} in more than cx (not a rectified pair)"
            )
        # Rectified cameras differ only along x (OpenCV / ROS layout): a P[1][3]
        # would shift the right rows, and the disparity search runs along them.
        # 1e-9 px m allows the rounding of a file's decimal text only.
        if abs(P2[1, 3]) > 1e-9 * max(1.0, abs(P2[0, 3])):
            raise CalibrationError(
                f"{right.name}: projection_matrix P[1][3] = {float(P2[1, 3])!r}, expected 0 (the rectified cameras "
                "differ only along x; a vertical stereo rig is not supported)"
            )
        lo, hi = BASELINE_RANGE_M
        if not lo <= self.baseline_m <= hi:
            hint = " (no baseline: a monocular calibration?)" if self.baseline_m == 0.0 else " for a wrist stereo camera"
            raise CalibrationError(
                f"{right.name}: projection_matrix P[0][3] = {float(P2[0, 3])!r}: baseline {self.baseline_m * 1e3:.6g} mm, "
                f"expected {lo * 1e3:g}-{hi * 1e3:g} mm{hint}"
            )

    def __repr__(self) -> str:
        return (
            f"StereoRig({self.left.name!r}/{self.right.name!r}, {self.size[0]}x{self.size[1]}, "
            f"f_rect={self.f_rect_px:.2f} px, baseline={self.baseline_m * 1e3:.2f} mm)"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StereoRig):
            return NotImplemented
        return self.left == other.left and self.right == other.right and np.array_equal(
            self.T_right_left, other.T_right_left
        )

    __hash__ = None  # type: ignore[assignment]

    # --- construction ---------------------------------------------------
    @classmethod
    def from_cameras(cls, left: PinholeCamera, right: PinholeCamera) -> StereoRig:
        """Rig from two cameras whose R, P carry the rectification (ROS files).

        Recovers ``T_right_left`` from R1, R2 and P2: in the rectified frame
        the right camera sits at ``-t`` with ``t = P2[:, :3]^-1 P2[:, 3]``
        (ROS: ``P2[0, 3] = -fx' B``), so ``p_right = R2^T (R1 p_left + t - t1)``.
        """
        if left.size != right.size:
            raise CalibrationError(f"right camera: image size {right.size} differs from the left camera's {left.size}")
        t1 = np.linalg.solve(left.P[:, :3], left.P[:, 3])
        t2 = np.linalg.solve(right.P[:, :3], right.P[:, 3])
        # No baseline (P[0][3] = 0) is refused by the constructor's baseline range.
        R = right.R.T @ left.R
        t = right.R.T @ (t2 - t1)
        # R is a product of two checked rotations; re-orthonormalise away the
        # 1e-16 rounding so check_rigid's 1e-6 test never trips on it.
        u, _, vt = np.linalg.svd(R)
        return cls(left, right, make_transform(u @ vt, t))

    @classmethod
    def from_extrinsics(
        cls,
        K_l: np.ndarray,
        D_l: np.ndarray,
        K_r: np.ndarray,
        D_r: np.ndarray,
        T_right_left: np.ndarray,
        size: tuple[int, int] = (640, 480),
        alpha: float = 0.0,
        names: tuple[str, str] = ("left", "right"),
    ) -> StereoRig:
        """Rig from intrinsics and extrinsics; ``cv2.stereoRectify`` fills R, P.

        Parameters
        ----------
        K_l, K_r : array_like, shape (3, 3)
        D_l, D_r : array_like, shape (5,)
            plumb_bob coefficients.
        T_right_left : array_like, shape (4, 4)
            Raw left optical frame -> raw right optical frame (the ``R, T``
            of ``cv2.stereoCalibrate``), metres.
        size : (width, height)
        alpha : float
            ``cv2.stereoRectify`` free scaling: 0 keeps only valid pixels
            (no black borders; the default, what ROS ``camera_calibration``
            writes), 1 keeps every source pixel.
        names : (str, str)
            ``camera_name`` of the left and right camera.

        Notes
        -----
        ``CALIB_ZERO_DISPARITY`` makes both rectified principal points equal,
        so disparity is ``u_left - u_right`` with no offset and points at
        infinity have zero disparity.
        """
        import cv2

        T = check_rigid(T_right_left, "T_right_left")
        K_l, K_r = np.asarray(K_l, float), np.asarray(K_r, float)
        D_l, D_r = np.asarray(D_l, float).reshape(-1), np.asarray(D_r, float).reshape(-1)
        w, h = int(size[0]), int(size[1])
        R1, R2, P1, P2, _Q, _roi1, _roi2 = cv2.stereoRectify(
            K_l, D_l, K_r, D_r, (w, h), T[:3, :3].copy(), T[:3, 3].reshape(3, 1).copy(),
            flags=cv2.CALIB_ZERO_DISPARITY, alpha=float(alpha),
        )
        if abs(P2[1, 3]) > abs(P2[0, 3]):
            raise CalibrationError(
                "T_right_left: the baseline is mostly vertical; only left-right rigs are supported"
            )
        left = PinholeCamera(w, h, K_l, D_l, R=R1, P=P1, name=names[0])
        right = PinholeCamera(w, h, K_r, D_r, R=R2, P=P2, name=names[1])
        return cls(left, right, T)

    # --- rectified geometry --------------------------------------------
    @property
    def size(self) -> tuple[int, int]:
        """Image size ``(width, height)``, px (raw and rectified)."""
        return self.left.size

    @property
    def f_rect_px(self) -> float:
        """Focal length of the rectified images, px."""
        return float(self.left.P[0, 0])

    @property
    def _tx_m(self) -> float:
        """Rectified x offset of the right camera, ``P2[0,3] / fx'`` (= -baseline), metres."""
        return float(self.right.P[0, 3] / self.right.P[0, 0] - self.left.P[0, 3] / self.left.P[0, 0])

    @property
    def Q(self) -> np.ndarray:
        """Disparity-to-depth matrix (4, 4) of ``cv2.reprojectImageTo3D``.

        Maps ``[u_rect, v_rect, d, 1]`` to homogeneous points in the
        RECTIFIED left frame (not the raw frame; use
        :meth:`points_from_disparity` for raw-left points).
        """
        P1, P2 = self.left.P, self.right.P
        cx1, cy, f = P1[0, 2], P1[1, 2], P1[0, 0]
        cx2 = P2[0, 2]
        tx = self._tx_m
        return np.array(
            [
                [1.0, 0.0, 0.0, -cx1],
                [0.0, 1.0, 0.0, -cy],
                [0.0, 0.0, 0.0, f],
                [0.0, 0.0, -1.0 / tx, (cx1 - cx2) / tx],
            ]
        )

    def _side(self, side: str) -> PinholeCamera:
        if side == "left":
            return self.left
        if side == "right":
            return self.right
        raise ValueError(f"side must be 'left' or 'right', not {side!r}")

    def rectify_points(self, uv_raw_px: np.ndarray, side: str = "left") -> np.ndarray:
        """Raw (distorted) pixels (N, 2) -> pixels of the rectified image (N, 2).

        Exact inverse of :meth:`unrectify_points` (Newton undistortion, see
        :meth:`PinholeCamera.undistort_normalized`).
        """
        cam = self._side(side)
        rays = cam.backproject(uv_raw_px, distorted=True) @ cam.R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            h = rays @ cam.P[:, :3].T
            return h[:, :2] / h[:, 2:3]

    def unrectify_points(self, uv_rect_px: np.ndarray, side: str = "left") -> np.ndarray:
        """Rectified-image pixels (N, 2) -> raw (distorted) pixels (N, 2)."""
        cam = self._side(side)
        uv = np.asarray(uv_rect_px, dtype=float).reshape(-1, 2)
        rays_rect = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(cam.P[:, :3]).T
        rays_raw = rays_rect @ cam.R  # R^T applied to row vectors
        return cam.project(rays_raw, distort=True)

    def points_from_disparity(
        self, u_rect: np.ndarray, v_rect: np.ndarray, disparity_px: np.ndarray
    ) -> np.ndarray:
        """3D points from left-rectified pixels and disparities.

        Parameters
        ----------
        u_rect, v_rect : array_like, shape (N,)
            Pixel in the rectified LEFT image.
        disparity_px : array_like, shape (N,)
            ``u_left_rect - u_right_rect``, px (divide ``StereoSGBM``'s int16
            output by 16 first).

        Returns
        -------
        p_left : ndarray, shape (N, 3)
            Points in the RAW left optical frame (the frame of
            ``T_base_camera``), metres. NaN where the disparity is <= 0 or
            not finite.
        """
        u = np.asarray(u_rect, dtype=float).reshape(-1)
        v = np.asarray(v_rect, dtype=float).reshape(-1)
        d = np.asarray(disparity_px, dtype=float).reshape(-1)
        P1, P2 = self.left.P, self.right.P
        f, fy, cx1, cy, cx2 = P1[0, 0], P1[1, 1], P1[0, 2], P1[1, 2], P2[0, 2]
        B = -self._tx_m
        dd = d - (cx1 - cx2)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = f * B / dd
        z[~(np.isfinite(d) & (d > 0) & (dd > 0))] = np.nan
        p_rect = np.column_stack([(u - cx1) * z / f, (v - cy) * z / fy, z])
        # Rectified frame -> raw left frame: p_rect = R1 p_left.
        return p_rect @ self.left.R

    def disparity_image_to_points(self, disparity: np.ndarray) -> np.ndarray:
        """Dense version of :meth:`points_from_disparity`.

        Parameters
        ----------
        disparity : ndarray, shape (H, W), float
            Disparity of the rectified left image, px.

        Returns
        -------
        points : ndarray, shape (H, W, 3)
            Raw-left-frame points, metres; NaN where the disparity is <= 0 or
            invalid (NaN, inf).
        """
        d = np.asarray(disparity, dtype=float)
        if d.ndim != 2:
            raise ValueError(f"disparity must be (H, W), got shape {d.shape}")
        h, w = d.shape
        vv, uu = np.mgrid[0:h, 0:w]
        return self.points_from_disparity(uu.ravel(), vv.ravel(), d.ravel()).reshape(h, w, 3)

    def triangulate(self, uv_left_raw: np.ndarray, uv_right_raw: np.ndarray) -> np.ndarray:
        """3D points from matched raw pixels.

        Both pixel sets are rectified exactly (:meth:`rectify_points`), then
        ``cv2.triangulatePoints`` with P1, P2 (linear DLT; exact for noiseless
        matches, least-squares otherwise), then mapped to the raw left frame.

        Parameters
        ----------
        uv_left_raw, uv_right_raw : array_like, shape (N, 2)
            Matching raw (distorted) pixels in the left and right images.

        Returns
        -------
        p_left : ndarray, shape (N, 3)
            Raw left optical frame, metres.
        """
        import cv2

        a = np.asarray(uv_left_raw, dtype=float).reshape(-1, 2)
        b = np.asarray(uv_right_raw, dtype=float).reshape(-1, 2)
        if a.shape != b.shape:
            raise ValueError(f"uv_left_raw {a.shape} and uv_right_raw {b.shape} differ in shape")
        if len(a) == 0:
            return np.zeros((0, 3))
        ra = self.rectify_points(a, "left")
        rb = self.rectify_points(b, "right")
        X = cv2.triangulatePoints(self.left.P, self.right.P, ra.T.copy(), rb.T.copy())
        with np.errstate(divide="ignore", invalid="ignore"):
            p_rect = (X[:3] / X[3]).T
        return p_rect @ self.left.R

    # --- images ---------------------------------------------------------
    @cached_property
    def _maps(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        import cv2

        out = []
        for cam in (self.left, self.right):
            m1, m2 = cv2.initUndistortRectifyMap(cam.K, cam.D, cam.R, cam.P[:, :3], cam.size, cv2.CV_32FC1)
            m1.setflags(write=False)
            m2.setflags(write=False)
            out.append((m1, m2))
        return out[0], out[1]

    def rectification_maps(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """``cv2.initUndistortRectifyMap`` maps of both cameras, computed once.

        Returns
        -------
        ((map_x_left, map_y_left), (map_x_right, map_y_right)) : float32 (H, W) arrays
            Raw-image pixel coordinates sampled by each rectified pixel.

        Notes
        -----
        float32 maps, not the fixed-point ``CV_16SC2``: the fixed-point maps
        quantise the sampling position to 1/32 px (up to 0.016 px off), an
        error of the size of the subpixel edge accuracy the LGS locator needs,
        and ``cv2.remap`` with float maps measured as fast on 640x480 mono
        pairs here (``benchmarks/bench_camera.py``).
        """
        return self._maps

    def rectify(self, left_img: np.ndarray, right_img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Undistort and rectify a raw stereo pair (bilinear, black border).

        Parameters
        ----------
        left_img, right_img : ndarray, shape (H, W) or (H, W, C)
            Raw images of the size of the calibration.

        Returns
        -------
        (left_rect, right_rect) : ndarray
            Same shape and dtype; rows of the two images are epipolar lines.
        """
        import cv2

        out = []
        for side, img, (m1, m2) in (("left", left_img, self._maps[0]), ("right", right_img, self._maps[1])):
            img = np.asarray(img)
            if img.ndim < 2 or (img.shape[1], img.shape[0]) != self.size:
                got = f"{img.shape[1]}x{img.shape[0]}" if img.ndim >= 2 else f"shape {img.shape}"
                raise ImageError(
                    f"{side} image: size {got} differs from the calibration's {self.size[0]}x{self.size[1]}"
                )
            out.append(cv2.remap(img, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0))
        return out[0], out[1]

