"""The limited area: where the LGS member (and so its screws) appears in an image.

Two views of the same geometry, both from the member's 3D line (the locator's
estimate), the camera pose and the member width:

* :func:`strip_polygon_px` -- the paper's "limited area" (section 2.2.2): the
  outline, in the RAW left image, of the member's underside face. Candidates
  outside it are dropped.
* :func:`strip_warp` -- our detector's working image: the plane of the screw
  heads (the member face moved ``board_thickness_m`` toward the camera, where
  the heads' visible faces sit once the boards are gone) resampled onto a
  metric grid aligned with the member, rows across it and columns along it.
  In that image every head has the same size in pixels at any distance, the
  lens distortion is undone by the same remap, the strip is an axis-aligned
  band of a few thousand pixels, and a pixel converts to a 3D point in
  ``base`` and back to a raw image pixel exactly.

Frames: the *member frame* has x along the member (its direction), z up
(the face normal pointing away from the camera, into the ceiling), y = z x x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..member import MemberEstimate
from ..transforms import invert_transform, transform_points

__all__ = [
    "BOARD_THICKNESS_M",
    "StripWarp",
    "strip_warp",
    "make_strip_warp",
    "strip_polygon_px",
    "points_in_polygon",
]

#: Thickness of the gypsum board the screws held: the heads' visible faces sit
#: this far below the member face (paper: the screws that held the boards).
BOARD_THICKNESS_M = 0.0095

# Step, in strip pixels, of the grid on which the exact projection is
# evaluated; the map between is bilinear. Perspective and plumb_bob are smooth
# on this scale: the interpolation error is below 0.02 px (tests/test_screws_strip.py).
_MAP_STEP = 8


@dataclass
class StripWarp:
    """The screw-head plane of one frame, resampled on a metric grid.

    Pixel ``(row, col)`` of the strip image is the plane point
    ``origin + (s0 + col * res) * x + (t0 + row * res) * y`` in ``base``.

    Attributes
    ----------
    origin : ndarray, shape (3,)
        Head-plane point below ``member.point``, ``base``.
    R_base_member : ndarray, shape (3, 3)
        Member axes (``MemberEstimate.R_base_member``).
    s0, t0 : float
        Along- and across-member coordinates of pixel (0, 0), metres.
    res : float
        Metres per strip pixel.
    map_uv : ndarray, shape (rows, cols, 2), float32
        Raw-image pixel ``(u, v)`` imaged at each strip pixel.
    valid : ndarray, shape (rows, cols), bool
        True where ``map_uv`` falls inside the image.
    T_base_camera : ndarray, shape (4, 4)
        Pose of the camera this warp is used for.
    camera : object
        That camera (``project``/``backproject``).
    image_size : (int, int)
        ``(width, height)`` of its images, px.
    nodes : ndarray, shape (M, 2)
        Strip ``(row, col)`` of the nodes where ``map_uv`` is the exact
        projection (for :meth:`shifted`), ``nodes_uv`` (M, 2) their raw pixels
        and ``nodes_base`` (M, 3) their plane points.
    deviation_px : float
        Largest distance, raw px, between ``map_uv`` and the exact projection
        of the grid from ``T_base_camera`` at the nodes: 0 for a map made for
        this pose, at most the tolerance of :meth:`shifted` for a reused one.
    map_fixed : (ndarray, ndarray)
        ``map_uv`` in OpenCV's fixed-point form (``cv2.convertMaps``,
        ``CV_16SC2``: pixel and 1/32 px fraction), made with the map: the
        frames' remap reads it (0.8x the time of the float map).
    """

    origin: np.ndarray
    R_base_member: np.ndarray
    s0: float
    t0: float
    res: float
    map_uv: np.ndarray
    valid: np.ndarray
    T_base_camera: np.ndarray
    camera: object
    image_size: tuple[int, int]
    nodes: np.ndarray
    nodes_uv: np.ndarray
    nodes_base: np.ndarray
    map_fixed: tuple[np.ndarray, np.ndarray]
    deviation_px: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape

    def plane_points(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Base-frame grid points (N, 3) of (sub)pixel strip coordinates."""
        rows = np.asarray(rows, dtype=float).reshape(-1)
        cols = np.asarray(cols, dtype=float).reshape(-1)
        s = self.s0 + cols * self.res
        t = self.t0 + rows * self.res
        R = self.R_base_member
        return self.origin + s[:, None] * R[:, 0] + t[:, None] * R[:, 1]

    def raw_uv(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Raw (distorted) image pixels (N, 2) of the grid points, exact projection from ``T_base_camera``."""
        return _project_base(self.camera, self.T_base_camera, self.plane_points(rows, cols))

    def sampled_uv(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Raw pixels (N, 2) the strip image sampled at (sub)pixel strip coordinates.

        Bilinear in ``map_uv``, in double precision: where :meth:`warp`
        samples the image between the map's pixels (it rounds these
        positions to 1/32 px, its fixed-point map).
        """
        return self._bilinear(rows, cols)[0]

    def _bilinear(self, rows: np.ndarray, cols: np.ndarray, jacobian: bool = False
                  ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``map_uv`` bilinear at (sub)pixel strip coordinates: (N, 2), and its derivatives along cols and rows.

        The four map pixels around each point come in one gather (N, 4, 2): few
        points per call, so numpy's per-call cost is what counts. The
        derivatives (``jacobian``) are those of the same bilinear patch.
        """
        n_rows, n_cols = self.shape
        rows = np.minimum(np.maximum(np.asarray(rows, dtype=float).reshape(-1), 0.0), n_rows - 1.0)
        cols = np.minimum(np.maximum(np.asarray(cols, dtype=float).reshape(-1), 0.0), n_cols - 1.0)
        r0 = np.minimum(rows.astype(int), n_rows - 2)
        c0 = np.minimum(cols.astype(int), n_cols - 2)
        fr = (rows - r0)[:, None]
        fc = (cols - c0)[:, None]
        q = np.take(self.map_uv.reshape(-1, 2), (r0 * n_cols + c0)[:, None] + (0, 1, n_cols, n_cols + 1),
                    axis=0).astype(float)
        top = q[:, 0] + fc * (q[:, 1] - q[:, 0])
        bot = q[:, 2] + fc * (q[:, 3] - q[:, 2])
        uv = top + fr * (bot - top)
        if not jacobian:
            return uv, None, None
        d_col = (q[:, 1] - q[:, 0]) + fr * ((q[:, 3] - q[:, 2]) - (q[:, 1] - q[:, 0]))
        return uv, d_col, bot - top

    def locate(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where strip positions are: the raw pixels they sampled and those pixels' rays on the plane.

        Parameters
        ----------
        rows, cols : ndarray, shape (N,)
            (Sub)pixel strip coordinates.

        Returns
        -------
        uv_raw : ndarray, shape (N, 2)
            :meth:`sampled_uv`: the raw pixels the strip image shows there.
        p_base : ndarray, shape (N, 3)
            The plane points those raw pixels image from ``T_base_camera``,
            ``base``: the grid points moved by one Gauss-Newton step so that
            their exact projection is ``uv_raw`` (the map's Jacobian; the
            residual, at most ``deviation_px`` before, is then ~1e-4 px). No
            lens inversion is needed, and the points are the same for a map
            made for this pose and one reused within :meth:`shifted`'s tolerance.
            For a map within 1e-3 px of this pose's the grid points are
            returned as they are (their error, the map's interpolation, is
            below 0.02 px).
        """
        rows = np.asarray(rows, dtype=float).reshape(-1)
        cols = np.asarray(cols, dtype=float).reshape(-1)
        if self.deviation_px <= 1e-3:
            # A map made for this pose (or moved exactly with it): the grid points
            # are the rays' to the map's own interpolation error (< 0.02 px).
            return self.sampled_uv(rows, cols), self.plane_points(rows, cols)
        # The map's derivatives (its bilinear patch's) as the Jacobian of the projection.
        uv, J_c, J_r = self._bilinear(rows, cols, jacobian=True)
        P = self.plane_points(rows, cols)
        e = uv - _project_base(self.camera, self.T_base_camera, P)
        # The map's Jacobian is regular wherever it images the plane (its
        # determinant is the pixel area ratio, ~1): no division guard.
        inv_det = self.res / (J_c[:, 0] * J_r[:, 1] - J_c[:, 1] * J_r[:, 0])
        dc = (e[:, 0] * J_r[:, 1] - e[:, 1] * J_r[:, 0]) * inv_det  # metres along the member
        dr = (J_c[:, 0] * e[:, 1] - J_c[:, 1] * e[:, 0]) * inv_det  # metres across
        R = self.R_base_member
        return uv, P + dc[:, None] * R[:, 0] + dr[:, None] * R[:, 1]

    def for_camera(self, T_base_camera: np.ndarray, camera: object, margin_px: int = 0) -> StripWarp | None:
        """The same strip grid, ``margin_px`` wider on every side, as seen by another camera.

        Pixel ``(row, col)`` of this warp is pixel ``(row + margin_px, col +
        margin_px)`` of the returned one (e.g. the right camera of the rig,
        with room for windows around the left strip's candidates).
        """
        rows, cols = self.shape
        e = int(margin_px)
        return make_strip_warp(self.origin, self.R_base_member, self.s0 - e * self.res, self.t0 - e * self.res,
                               self.res, rows + 2 * e, cols + 2 * e, T_base_camera, camera, self.image_size)

    def shifted(self, T_base_camera: np.ndarray, tol_px: float = 0.1, *, s0: float | None = None) -> StripWarp | None:
        """This map reused for the camera at another pose of the same pass, or None.

        A camera moved along the member at the same height, lateral offset
        and orientation sees the head plane exactly as before, moved: the
        same ``map_uv`` serves a grid moved by the camera's displacement
        along the member (``s0``). Along a straight pass the map is so made
        once. The rest of the pose (across, height, rotation) is checked
        where the map is exact (its nodes): if the moved grid projects there
        more than ``tol_px`` raw px from the map, None (the caller makes a
        new map). The grid stays where it was across the member (``t0``):
        the strip's rows keep their phase to the member's centre line, which
        the subpixel peaks are sensitive to (a separable parabola on the NCC
        is biased by up to 0.15 px between pixel phases).

        Parameters
        ----------
        T_base_camera : ndarray (4, 4)
            The new camera pose, ``base``.
        tol_px : float
            Largest reprojection difference accepted at the nodes, raw px.
        s0 : float, optional
            The moved grid's origin along the member; by default this grid's
            moved by the camera's displacement (the right strip of a rig takes
            the left one's, so that the two grids stay aligned pixel for pixel).
        """
        T = np.asarray(T_base_camera, dtype=float)
        if s0 is None:
            s0 = self.s0 + float(self.R_base_member[:, 0] @ (T[:3, 3] - self.T_base_camera[:3, 3]))
        # A shallow copy (the maps are shared; dataclasses.replace re-runs __init__,
        # and copy.copy goes through __reduce_ex__: both several times slower).
        out = object.__new__(StripWarp)
        out.__dict__.update(self.__dict__)
        out.s0, out.T_base_camera = float(s0), T
        # The nodes' plane points moved with the grid along the member.
        uv = _project_base(self.camera, T, self.nodes_base + (out.s0 - self.s0) * self.R_base_member[:, 0])
        dev = float(np.max(np.abs(uv - self.nodes_uv))) if len(uv) else np.inf
        if not dev <= tol_px:
            return None
        out.deviation_px = dev
        return out

    def warp(self, gray: np.ndarray) -> np.ndarray:
        """Resample a raw grayscale image (H, W) onto the strip grid, float32 (rows, cols)."""
        import cv2

        # Remap the 8-bit image (no full-frame float copy); only the strip becomes float.
        # The fixed-point map: the samples are at the map's positions rounded to
        # 1/32 px (within 1/64 px; the map's own interpolation error is 0.02 px).
        out = cv2.remap(np.ascontiguousarray(gray), *self.map_fixed, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return out.astype(np.float32)

    def warp_windows(self, gray: np.ndarray, rows: np.ndarray, cols: np.ndarray, h: int, w: int) -> np.ndarray:
        """Windows of the strip image of a raw image: (K, h, w) float32, window k at ``[rows[k], cols[k]]``.

        Only those pixels are resampled: their map pieces are stacked and
        remapped in one call (the fixed-point map, as :meth:`warp`: the same samples).
        """
        import cv2

        m1, m2 = self.map_fixed
        pieces = [(slice(r, r + h), slice(c, c + w)) for r, c in zip(rows, cols)]
        out = cv2.remap(np.ascontiguousarray(gray), np.concatenate([m1[q] for q in pieces]),
                        np.concatenate([m2[q] for q in pieces]), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return out.astype(np.float32).reshape(len(rows), h, w)


def _project_base(camera: object, T_base_camera: np.ndarray, p_base: np.ndarray) -> np.ndarray:
    # transform_points(invert_transform(T), p), without building the 4x4 inverse.
    T = np.asarray(T_base_camera, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    # (PinholeCamera.project returns NaN for points at z <= 0.)
    return camera.project(p_base @ R + (-R.T @ t), distort=True)


def strip_warp(
    member: object,
    T_base_camera: np.ndarray,
    camera: object,
    image_size: tuple[int, int],
    *,
    res_m: float = 0.0006,
    half_width_m: float | None = None,
    board_thickness_m: float = BOARD_THICKNESS_M,
    s_range: tuple[float, float] | None = None,
) -> StripWarp | None:
    """The strip warp of one frame, or None if the member is not in view.

    Parameters
    ----------
    member : member-like
        The member's line (see :meth:`screwsight.member.MemberEstimate.from_any`).
    T_base_camera : ndarray, shape (4, 4)
        Pose of the (raw left) camera optical frame in ``base``.
    camera : PinholeCamera
        Raw camera model.
    image_size : (width, height)
        Image size, pixels.
    res_m : float
        Strip resolution, metres per pixel. 0.6 mm is the native resolution of
        a 490 px lens at 290 mm, the heads' distance on a 300 mm pass.
    half_width_m : float, optional
        Half extent across the member; default half the member width plus 10 mm
        (room for a template on screws at the face's edges).
    board_thickness_m : float
        Head plane offset below the member face toward the camera.
    s_range : (float, float), optional
        Along-member extent, metres from ``member.point``; by default the part
        of the centre line that projects inside the image.
    """
    m = MemberEstimate.from_any(member)
    R = m.R_base_member()
    origin = m.point - board_thickness_m * R[:, 2]
    w, h = int(image_size[0]), int(image_size[1])
    if half_width_m is None:
        half_width_m = m.width_m / 2 + 0.010
    if s_range is None:
        c = np.asarray(T_base_camera, dtype=float)[:3, 3]
        sc = float((c - origin) @ R[:, 0])
        dist = abs(float((c - origin) @ R[:, 2]))
        s = sc + np.linspace(-3.0, 3.0, 241) * max(dist, 0.05)
        pl = origin + s[:, None] * R[:, 0]
        uv = _project_base(camera, T_base_camera, pl)
        pc = transform_points(invert_transform(np.asarray(T_base_camera, dtype=float)), pl)
        with np.errstate(divide="ignore", invalid="ignore"):
            rn = np.linalg.norm(pc[:, :2], axis=1) / pc[:, 2]
        inside = np.isfinite(uv).all(axis=1) & (pc[:, 2] > 0) & (rn <= _field_radius(camera))
        inside[inside] = (uv[inside, 0] >= 0) & (uv[inside, 0] <= w - 1) & (uv[inside, 1] >= 0) & (uv[inside, 1] <= h - 1)
        if inside.sum() < 2:
            return None
        step = s[1] - s[0]
        s_range = (float(s[inside].min() - step), float(s[inside].max() + step))
    s0, s1 = s_range
    cols = int(np.ceil((s1 - s0) / res_m)) + 1
    rows = int(np.ceil(2 * half_width_m / res_m)) + 1
    return make_strip_warp(origin, R, s0, -half_width_m, res_m, rows, cols, T_base_camera, camera, image_size)


_GRIDS: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}


def _fractional_grid(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Coarse-grid coordinates of every strip pixel (cached: most frames share a shape)."""
    key = (rows, cols)
    g = _GRIDS.get(key)
    if g is None:
        if len(_GRIDS) > 64:
            _GRIDS.clear()
        g = np.meshgrid(np.arange(cols, dtype=np.float32) / _MAP_STEP, np.arange(rows, dtype=np.float32) / _MAP_STEP)
        _GRIDS[key] = g
    return g


def make_strip_warp(
    origin: np.ndarray,
    R_base_member: np.ndarray,
    s0: float,
    t0: float,
    res_m: float,
    rows: int,
    cols: int,
    T_base_camera: np.ndarray,
    camera: object,
    image_size: tuple[int, int],
) -> StripWarp | None:
    """A :class:`StripWarp` on a given grid (see :func:`strip_warp` for the parameters).

    Returns None if no strip pixel falls inside the image.
    """
    import cv2

    R = R_base_member
    w, h = int(image_size[0]), int(image_size[1])
    # Exact projection on a coarse grid, bilinear in between (cv2.remap of the map itself).
    nc = (cols - 1) // _MAP_STEP + 2
    nr = (rows - 1) // _MAP_STEP + 2
    cc, rr = np.meshgrid(np.arange(nc) * _MAP_STEP, np.arange(nr) * _MAP_STEP)
    sg = s0 + cc.ravel() * res_m
    tg = t0 + rr.ravel() * res_m
    pts = origin + sg[:, None] * R[:, 0] + tg[:, None] * R[:, 1]
    coarse64 = np.nan_to_num(_project_base(camera, T_base_camera, pts).reshape(nr, nc, 2), nan=-1e6)
    coarse = coarse64.astype(np.float32)
    fx, fy = _fractional_grid(rows, cols)
    map_uv = cv2.remap(coarse, fx, fy, cv2.INTER_LINEAR)
    valid = cv2.inRange(map_uv, (0.0, 0.0), (float(w - 1), float(h - 1))).astype(bool)
    if not valid.any():
        return None
    # Nodes for StripWarp.shifted: those of the first, middle and last node rows,
    # every fourth column, inside the image (the map's shape is what changes at the ends).
    pick = np.zeros((nr, nc), dtype=bool)
    pick[[0, nr // 2, nr - 1], ::4] = True
    pick[[0, nr // 2, nr - 1], -1] = True
    pick &= (coarse[..., 0] >= 0) & (coarse[..., 0] <= w - 1) & (coarse[..., 1] >= 0) & (coarse[..., 1] <= h - 1)
    nodes = np.column_stack([rr[pick], cc[pick]]).astype(float)
    return StripWarp(origin, R, s0, t0, res_m, map_uv, valid, np.asarray(T_base_camera, dtype=float), camera,
                     (w, h), nodes, coarse64[pick], pts.reshape(nr, nc, 3)[pick],
                     cv2.convertMaps(map_uv, None, cv2.CV_16SC2))


def strip_polygon_px(
    member: object,
    T_base_camera: np.ndarray,
    camera: object,
    *,
    width_m: float | None = None,
    half_length_m: float = 2.0,
    n: int = 81,
) -> np.ndarray | None:
    """The paper's limited area: outline of the member's underside face in the RAW image.

    The two long edges of the face (the member width apart), sampled at
    ``n`` points each over ``half_length_m`` either side of the camera's foot
    point and projected with the lens distortion, joined into one polygon.
    Only points in front of the camera (and less than 80 deg off its axis,
    where plumb_bob still holds) are kept.

    Returns
    -------
    polygon : ndarray, shape (M, 2) or None
        Raw pixel vertices, or None if the face is not in front of the camera.
    """
    m = MemberEstimate.from_any(member)
    R = m.R_base_member()
    half = (m.width_m if width_m is None else width_m) / 2
    T = np.asarray(T_base_camera, dtype=float)
    sc = float((T[:3, 3] - m.point) @ R[:, 0])
    s = sc + np.linspace(-half_length_m, half_length_m, n)
    T_cam_base = invert_transform(T)
    r_max = _field_radius(camera)
    edges = []
    for side in (-half, half):
        p = m.point + s[:, None] * R[:, 0] + side * R[:, 1]
        pc = transform_points(T_cam_base, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.linalg.norm(pc[:, :2], axis=1) / pc[:, 2]
        # Only rays inside the lens's field: far outside it the plumb_bob
        # polynomial folds back and would put points inside the image.
        ok = (pc[:, 2] > 0) & (r <= r_max)
        if ok.sum() < 2:
            return None
        uv = camera.project(pc[ok], distort=True)
        edges.append(uv[np.isfinite(uv).all(axis=1)])
    return np.vstack([edges[0], edges[1][::-1]])


_FIELD: dict[int, tuple[object, float]] = {}


def _field_radius(camera: object) -> float:
    """1.15 x the largest normalised radius of the image corners' rays (the lens's field)."""
    hit = _FIELD.get(id(camera))
    if hit is not None and hit[0] is camera:
        return hit[1]
    r = _field_radius_of(camera)
    _FIELD[id(camera)] = (camera, r)
    return r


def _field_radius_of(camera: object) -> float:
    w, h = camera.width, camera.height
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], dtype=float)
    rays = camera.backproject(corners, distorted=True)
    r = np.linalg.norm(rays[:, :2], axis=1)
    return 1.15 * float(np.nanmax(r)) if np.isfinite(r).any() else 2.0


def points_in_polygon(uv: np.ndarray, polygon: np.ndarray | None) -> np.ndarray:
    """(N,) bool: raw pixels inside (or on) the polygon; all False without one."""
    import cv2

    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    if polygon is None or len(uv) == 0:
        return np.zeros(len(uv), dtype=bool)
    poly = np.asarray(polygon, dtype=np.float32).reshape(-1, 1, 2)
    return np.array([cv2.pointPolygonTest(poly, (float(u), float(v)), False) >= 0 for u, v in uv], dtype=bool)
