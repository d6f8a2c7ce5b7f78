"""Locate the LGS member in a stereo pair and measure its 3D line.

:func:`locate_member` is the one entry point: rectify the raw pair, find
the member in the rectified left image (the paper's Hough method or ours),
measure stereo points on its underside face, fit the 3D line in ``base``.
The result is a :class:`LocateResult` whose ``member`` the planner and the
screw detector consume.

The 3D points of both methods lie on the member's underside FACE: they are
measured at pixels on the face's centre line (between its two long edges),
so ``MemberEstimate.point`` is on the centre line of the face, like the
ground truth's ``start``/``end``.
"""

from __future__ import annotations

import functools
import itertools
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..member import MemberEstimate, SteepMemberError
from ..transforms import check_rigid, transform_points
from .metrics import closest_point_to_ray
from .paper import PaperParams, detect_paper, hough_to_points
from .pose3d import canonical_direction, fit_line_pca, fit_line_robust, make_horizontal
from .robust import (CHUNK_REACH_PX, BandMatch, Pair, PartnerPairs, RobustParams, _gradients, _sobel,
                     face_boundary, find_edges, find_pairs, match_band, refine_edges)

__all__ = [
    "MemberEstimate",
    "LocateResult",
    "locate_member",
    "locate_in_recording",
    "nearest_gt_member",
    "METHODS",
]

METHODS = ("robust", "paper")

#: Fewest valid 3D points for a line (a line needs 2; 3 lets one outlier be seen).
MIN_POINTS_3D = 3
#: Depth range the stereo search covers, metres.
DEPTH_RANGE_M = (0.25, 4.0)
#: Fraction of saturated (>= 250) or black (<= 5) pixels above which a frame is unusable.
MAX_CLIPPED_FRAC = 0.95


def saturated_fraction(gray: np.ndarray) -> float:
    """Fraction of saturated (>= 250) pixels of an 8-bit grey image (the pass's screw mapping checks only this)."""
    import cv2

    return cv2.countNonZero(cv2.inRange(gray, 250, 255)) / max(int(gray.size), 1)


def clipped_fractions(gray: np.ndarray) -> tuple[float, float]:
    """Fractions of saturated (>= 250) and of black (<= 5) pixels of an 8-bit grey image.

    The locator's check of a frame too over- or under-exposed to use
    (:data:`MAX_CLIPPED_FRAC`).
    """
    import cv2

    return saturated_fraction(gray), cv2.countNonZero(cv2.inRange(gray, 0, 5)) / max(int(gray.size), 1)


@dataclass
class LocateResult:
    """Outcome of one locate.

    Attributes
    ----------
    status : str
        ``ok`` or ``not_found`` (the result file's two values).
    ambiguous : bool
        ``not_found`` because two members lie equally near the image centre
        (the operator must aim at one); ``reason`` says which.
    reason : str or None
        Why not ``ok``.
    frame : int or None
        Recording frame index.
    member : MemberEstimate or None
    segment_px : ndarray, shape (2, 2), or None
        End points of the member's centre line in RAW left image pixels.
    width_px : float
        Face width in rectified pixels.
    lines : list of ndarray, each (K, 2)
        Every detected line (paper: Hough lines; robust: long edges) as a
        polyline in RAW left pixels, for the overlay.
    group : list of ndarray, each (K, 2)
        The chosen group's lines (the member's edges), RAW left pixels.
    n_points_3d : int
        3D points used by the line fit (inliers).
    residual_m : float
        RMS distance of those points from the fitted line, metres.
    timings_ms : dict
    method : str
    horizontal : bool
    extras : dict
    """

    status: str
    reason: str | None = None
    ambiguous: bool = False
    frame: int | None = None
    member: MemberEstimate | None = None
    segment_px: np.ndarray | None = None
    width_px: float = 0.0
    lines: list = field(default_factory=list)
    group: list = field(default_factory=list)
    n_points_3d: int = 0
    residual_m: float = float("nan")
    timings_ms: dict = field(default_factory=dict)
    method: str = "robust"
    horizontal: bool = False
    extras: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_json(self) -> dict[str, Any]:
        """The result file of ``docs/recording.md`` plus our extras."""
        out: dict[str, Any] = {
            "status": self.status,
            "frame": self.frame,
            "member": self.member.to_json() if self.member is not None else None,
            "segment_px": None if self.segment_px is None else np.asarray(self.segment_px).tolist(),
        }
        if self.reason:
            out["reason"] = self.reason
        if self.ambiguous:
            out["ambiguous"] = True
        out.update({
            "method": self.method,
            "horizontal": self.horizontal,
            "width_px": float(self.width_px),
            "n_points_3d": int(self.n_points_3d),
            "residual_m": None if not np.isfinite(self.residual_m) else float(self.residual_m),
            "timings_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
        })
        return out


def _gray(img: np.ndarray, what: str) -> np.ndarray:
    import cv2

    from ..errors import ImageError

    a = np.asarray(img)
    if a.dtype != np.uint8:
        raise ImageError(f"{what}: dtype {a.dtype}, expected uint8")
    if a.ndim == 2:
        return a
    if a.ndim == 3 and a.shape[2] == 3:
        return cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)
    if a.ndim == 3 and a.shape[2] == 1:
        return a[..., 0]
    raise ImageError(f"{what}: shape {a.shape} is not a grey or RGB image")


class _Geometry:
    """Rectified-left geometry of the rig in ``base``."""

    def __init__(self, rig, T_base_camera: np.ndarray) -> None:
        self.rig = rig
        self.T = T_base_camera
        self.f = rig.f_rect_px
        self.B = float(rig.baseline_m)
        self.c = T_base_camera[:3, 3].copy()

    def points(self, uv_rect: np.ndarray, d: np.ndarray) -> np.ndarray:
        uv = np.asarray(uv_rect, float).reshape(-1, 2)
        p = self.rig.points_from_disparity(uv[:, 0], uv[:, 1], np.asarray(d, float).reshape(-1))
        return transform_points(self.T, p)

    def rays(self, uv_rect: np.ndarray) -> np.ndarray:
        """Unit viewing rays (N, 3) in ``base`` of rectified-left pixels."""
        uv = np.asarray(uv_rect, float).reshape(-1, 2)
        p = self.rig.points_from_disparity(uv[:, 0], uv[:, 1], np.full(len(uv), 100.0))
        r = p @ self.T[:3, :3].T
        return r / np.linalg.norm(r, axis=1, keepdims=True)

    def line_plane(self, seg_rect: np.ndarray) -> np.ndarray:
        """Unit normal (3,) in ``base`` of the plane through the camera centre and an image line."""
        r = self.rays(seg_rect)
        n = np.cross(r[0], r[1])
        return n / np.linalg.norm(n)

    def to_raw(self, uv_rect: np.ndarray) -> np.ndarray:
        return self.rig.unrectify_points(np.asarray(uv_rect, float).reshape(-1, 2), "left")

    def polylines_raw(self, segs_rect: list, k: int = 16) -> list:
        """Many segments (each (2, 2), rectified px) as raw-pixel polylines, in one call."""
        if len(segs_rect) == 0:
            return []
        segs = np.asarray(segs_rect, float).reshape(-1, 2, 2)
        t = np.linspace(0, 1, k)[None, :, None]
        pts = segs[:, :1] + t * (segs[:, 1:] - segs[:, :1])  # (S, k, 2)
        raw = self.to_raw(pts.reshape(-1, 2)).reshape(len(segs), k, 2)
        return list(raw)

    def polyline_raw(self, seg_rect: np.ndarray, k: int = 16) -> np.ndarray:
        seg = np.asarray(seg_rect, float)
        t = np.linspace(0, 1, k)[:, None]
        return self.to_raw(seg[0] + t * (seg[1] - seg[0]))


def _not_found(reason: str, method: str, horizontal: bool, timings: dict, **kw: Any) -> LocateResult:
    return LocateResult(status="not_found", reason=reason, method=method, horizontal=horizontal,
                        timings_ms=timings, **kw)


def _not_a_member(member: MemberEstimate) -> str | None:
    """Why a fitted line cannot be a ceiling member's (``None`` if it can): within 10 deg of vertical.

    Such a line has no underside face to pass under (every later step would
    refuse it): its stereo points were off the member, so the locate says
    ``not_found`` instead of handing it on. (A face width of 0, the paper's
    nearest group being one edge, still gives that edge's line and angle: Table
    1 measures the angle; ``screwsight run`` refuses such a member.)
    """
    try:
        member.R_base_member()
    except SteepMemberError as exc:
        return f"the 3D line is no ceiling member's: {exc} (stereo points off the member)"
    return None


def _clip_hough(rho: float, theta: float, W: int, H: int) -> np.ndarray:
    """End points (2, 2) of a Hough line clipped to the image (long enough either way)."""
    L = float(np.hypot(W, H))
    return hough_to_points(rho, theta, -L, L)


def _face_width(geom: _Geometry, P: np.ndarray, v: np.ndarray, na: np.ndarray, nb: np.ndarray) -> float:
    """Face width (m) between the edge planes ``na``, ``nb`` across a level face through ``P``.

    The face is taken as level across its width (its normal is base z made
    perpendicular to the member direction ``v``): true of a ceiling member
    even where the member itself slopes.
    """
    z = np.array([0.0, 0.0, 1.0])
    nf = z - (z @ v) * v
    nf /= np.linalg.norm(nf)
    w = np.cross(nf, v)
    ts = []
    for n in (na, nb):
        den = n @ w
        if abs(den) < 1e-9:
            return float("nan")
        ts.append(n @ (geom.c - P) / den)
    return float(abs(ts[0] - ts[1]))


def _fit_in_plane(points: np.ndarray, geom: _Geometry, n_plane: np.ndarray, horizontal: bool,
                  threshold_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust 3D line in the plane of the image line (camera centre + 2D centre line).

    The 2D centre line is measured to a small fraction of a pixel, so its
    plane is known far better than any stereo depth; the points are
    projected into it and only the line's position and slope within the
    plane come from stereo.
    """
    p = points - np.outer((points - geom.c) @ n_plane, n_plane)
    if not horizontal:
        return fit_line_robust(p, threshold_m=threshold_m)
    # Horizontal: the direction is where the plane meets the horizontal;
    # only the height comes from stereo (robust: median of the points that
    # agree with it within the threshold).
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(n_plane, z)
    v = canonical_direction(v / np.linalg.norm(v))
    z0 = float(np.median(p[:, 2]))
    inl = np.abs(p[:, 2] - z0) < threshold_m
    for _ in range(2):
        if inl.sum() == 0:
            break
        z0 = float(np.median(p[inl, 2]))
        inl = np.abs(p[:, 2] - z0) < threshold_m
    if inl.sum() < 2:
        raise ValueError("fewer than 2 points agree on the member's height")
    m = p[inl].mean(axis=0)
    u = np.cross(n_plane, v)  # in the plane, across the member
    if abs(u[2]) < 1e-6:
        raise ValueError("the member's plane is horizontal (camera looks along the ceiling)")
    q = m + (z0 - m[2]) / u[2] * u
    return q, v, inl


def _locate_paper(gl, gr, geom, horizontal, expected_width_m, timings, params: PaperParams):
    import cv2

    t = time.perf_counter()
    H, W = gl.shape
    det = detect_paper(gl, geom.f * expected_width_m / 1.0, params)
    timings["detect"] = (time.perf_counter() - t) * 1e3
    lines = geom.polylines_raw([_clip_hough(r, th, W, H) for r, th in det.lines])
    if not det.ok:
        return _not_found(det.reason, "paper", horizontal, timings, lines=lines)
    group = [lines[int(k)] for k in det.group]
    t = time.perf_counter()
    # Dense stereo like the paper's Triclops step: SGBM on the rectified pair.
    dmin = int(np.floor(geom.f * geom.B / DEPTH_RANGE_M[1]))
    ndisp = int(np.ceil((geom.f * geom.B / DEPTH_RANGE_M[0] - dmin) / 16.0)) * 16
    sgbm = cv2.StereoSGBM_create(minDisparity=dmin, numDisparities=ndisp, blockSize=5,
                                 P1=8 * 25, P2=32 * 25, uniquenessRatio=10,
                                 speckleWindowSize=50, speckleRange=2)
    disp = sgbm.compute(gl, gr).astype(np.float32) / 16.0
    seg = det.segment
    n = max(2, int(np.linalg.norm(seg[1] - seg[0])))
    uv = seg[0] + np.linspace(0, 1, n)[:, None] * (seg[1] - seg[0])
    ui = np.clip(np.round(uv).astype(int), 0, [W - 1, H - 1])
    d = disp[ui[:, 1], ui[:, 0]]
    valid = d > dmin
    timings["stereo"] = (time.perf_counter() - t) * 1e3
    seg_raw = geom.to_raw(seg)
    if valid.sum() < MIN_POINTS_3D:
        return _not_found(f"only {int(valid.sum())} valid stereo points on the segment", "paper", horizontal,
                          timings, lines=lines, group=group, segment_px=seg_raw, width_px=det.width_px)
    t = time.perf_counter()
    P = geom.points(uv[valid], d[valid])
    q, v = fit_line_pca(P)
    if horizontal:
        try:
            v = make_horizontal(v)
        except ValueError as exc:
            return _not_found(str(exc), "paper", horizontal, timings, lines=lines, group=group)
    dist = np.linalg.norm((P - q) - np.outer((P - q) @ v, v), axis=1)
    depth = float(np.median(((P - geom.c) @ geom.T[:3, 2])))
    timings["fit"] = (time.perf_counter() - t) * 1e3
    member = MemberEstimate(q, v, det.width_px * depth / geom.f)
    # The published method has no check of its own output; ours must not hand on a line that is no member's.
    why = _not_a_member(member)
    if why:
        return _not_found(why, "paper", horizontal, timings, lines=lines, group=group, segment_px=seg_raw,
                          width_px=det.width_px)
    return LocateResult(
        status="ok", member=member, segment_px=seg_raw,
        width_px=det.width_px, lines=lines, group=group, n_points_3d=int(len(P)),
        residual_m=float(np.sqrt(np.mean(dist ** 2))), method="paper", horizontal=horizontal,
        timings_ms=timings,
        extras={"n_groups": det.extras["n_groups"], "family": int(det.family.sum())},
    )


#: The coarse band search looks for a face of ``width_px`` px at disparities from
#: ``BAND_PRIOR[0] * B * width_px / widest`` to ``BAND_PRIOR[1] * B * width_px /
#: narrowest``: a face seen square on is at exactly ``B * width_px / width``;
#: foreshortening only narrows it in px (a larger disparity), and 0.8 leaves
#: room below for edges measured outside the face (a bend's outline).
BAND_PRIOR = (0.8, 1.6)

#: The face's own match (and the edges' fallback) searches this far either side of the band's coarse
#: disparity, px: the face lies within the band, the coarse match's whole pixels and its edges' bias
#: (0.3-1 px) apart.
FACE_SEARCH_PX = 6.0

#: Half the length (px) of the strips beside the edges near the centre that
#: :func:`_strip_heights` matches, around the point nearest the centre: three of the
#: coarse search's 100 px sections (a median of three), where the member
#: crosses.
STRIP_HALF_PX = 150.0
#: How far (px) each section's disparity may be from the strip's: a surface
#: seen 10 deg obliquely at 1 m changes by under 1 px per 100 px section, and
#: the coarse search's peaks are whole px (the range view's joist face beside
#: its edge: 120, 121, 123 px).
STRIP_AGREE_PX = 3.0


def _measurable_width_px(geom: _Geometry, widths: tuple[float, ...]) -> float:
    """Widest band (px) whose disparity prior reaches into the stereo range.

    The coarse search starts at ``BAND_PRIOR[0] * B * width_px / max(widths)``;
    beyond this width that start is past the largest disparity searched (the
    nearest depth of ``DEPTH_RANGE_M``), so no such band can ever match: a
    pair that wide is not measured, and the partner search does not look
    for one.
    """
    return geom.f / DEPTH_RANGE_M[0] * max(widths) / BAND_PRIOR[0]


def _locate_robust(gl, gr, geom, horizontal, widths, timings, params: RobustParams):
    t = time.perf_counter()
    H, W = gl.shape
    import cv2

    # No pair wider than the stereo range can measure (see _measurable_width_px):
    # not paired, not searched for, and their edges not refined.
    params = RobustParams(**{**params.__dict__, "width_px_range": (
        params.width_px_range[0], min(params.width_px_range[1], _measurable_width_px(geom, widths)))})

    gl32, gr32 = gl.astype(np.float32), gr.astype(np.float32)
    fl, gxl, gyl = _gradients(gl32, params.blur_sigma_px)
    fr = cv2.GaussianBlur(gr32, (0, 0), params.blur_sigma_px)
    right_grads: list = []  # the right image's gradients at blur_sigma_px, for the edges' fallback only

    def _right_grads():
        if not right_grads:
            right_grads.extend(_sobel(fr))
        return right_grads
    # The face's depth is matched on less smoothed images: a 1 px blur
    # spreads the rolled strips and the bends (whose shading differs between
    # the two views) and the screw heads' halo over the narrow face. Made at
    # the first face match (a view where no band reaches one saves two blurs
    # and two Sobels, about 1.5 ms).
    face_images: list = []  # left, right, right d/du, right d/dv at face_blur_sigma_px

    def _face_images():
        if not face_images:
            face_images.append(cv2.GaussianBlur(gl32, (0, 0), params.face_blur_sigma_px))
            face_images.extend(_gradients(gr32, params.face_blur_sigma_px))
        return face_images
    # Only edges that can belong to a member crossing near the centre: the
    # gate below plus half the widest face, plus what refinement can move a
    # seed line there (search_px across, half a Hough angle step turned over
    # half the image diagonal), plus 1 px.
    reach = (params.max_centre_frac * min(W, H) + 0.5 * params.width_px_range[1] + params.search_px
             + np.deg2rad(0.5 * params.hough_theta_deg) * 0.5 * np.hypot(W, H) + 1.0)
    edges = find_edges(gl, params, (fl, gxl, gyl), near=(np.array([(W - 1) / 2.0, (H - 1) / 2.0]), reach))
    lines = geom.polylines_raw([e.endpoints() for e in edges])
    pairs = find_pairs(edges, params)
    timings["detect"] = (time.perf_counter() - t) * 1e3
    if not edges:
        return _not_found("no long straight edges in view (no member, or seen end-on)", "robust", horizontal,
                          timings)
    centre = np.array([(W - 1) / 2.0, (H - 1) / 2.0])
    pairs.sort(key=lambda p: p.distance_to(centre))
    # The operator aims the camera at the member: it crosses near the centre.
    max_d = params.max_centre_frac * min(W, H)
    aim_px = params.aim_centre_frac * min(W, H)  # where the operator aims: tried first, the partner search's range
    ring_px = min(params.aim_ring_frac, params.aim_centre_frac) * min(W, H)  # the teach poses' aim: tried first
    near = [p for p in pairs if p.distance_to(centre) <= max_d]
    # Tier 2, only when the Hough edges' pairs where the operator aims give
    # no member: pairs of an edge near the centre and a partner searched for
    # it along its normal (a dim edge, or one broken by a crossing duct, that
    # the Hough seeds missed), their centre lines within aim_px. Lazy: each
    # pair is searched for when the tries below ask for it (they stop at the
    # first member, or after max_candidates).
    partners = None if near else PartnerPairs(edges, gxl, gyl, centre, max_d, pairs, params, aim_px)
    asked = [] if near else list(itertools.islice(partners, 1))  # the partner pairs taken from it so far
    if not pairs and not asked:
        return _not_found(f"{len(edges)} long edges but no member-like pair of parallel edges", "robust",
                          horizontal, timings, lines=lines)
    if not near and not asked:
        return _not_found(f"no member-like pair of edges within {max_d:.0f} px of the image centre", "robust",
                          horizontal, timings, lines=lines)
    # Clean pairs (both edges straight to a fraction of a pixel) first. The
    # pairs formed only by leaving weaker edges between out (a face near the
    # camera shows its inner lines: ``inner_lines_px``) after the others of
    # their ring, with their own tries: at 1 m such pairs are 55 mm or
    # wider, no member, and took the tries of the member's pair (Table 1,
    # seed 5, B 14: two of them, 39 and 51 px, before its 14 px pair).
    clean = [p for p in near if max(p.a.residual_px, p.b.residual_px) <= params.clean_edge_residual_px]
    rest = [p for p in near if max(p.a.residual_px, p.b.residual_px) > params.clean_edge_residual_px]
    inner = [p for p in clean + rest if p.inner_lines]
    clean, rest = [p for p in clean if not p.inner_lines], [p for p in rest if not p.inner_lines]
    prm = RobustParams(**{**params.__dict__,
                          "min_disparity_px": max(1.0, geom.f * geom.B / DEPTH_RANGE_M[1]),
                          "max_disparity_px": geom.f * geom.B / DEPTH_RANGE_M[0]})
    prm_edges = RobustParams(**{**prm.__dict__, "outlier_halo_px": 0.0})
    t = time.perf_counter()
    verified: list[dict] = []
    rejected: list = []  # why each candidate failed: str, or a function that says it (made only if needed)
    surfaces_z: list[float] = []  # heights (base z, m) of the bands measured as one surface
    # The refined edges of a pair are paired again with looser overlap rules
    # (the refinement's extent is the longest run, shorter than the seed's).
    params_refined = RobustParams(**{**params.__dict__, "min_overlap_frac": 0.3,
                                     "min_edge_px": 0.5 * params.min_edge_px})
    deferred: list[tuple] = []  # (pair, coarse match, half, d_lo, excl) of the bands the relief test refused

    def _relief(rp, bm, half: float) -> list[float]:
        """Disparity (px) by which the view beside the band's edges is farther than the band, side by side
        until one side is ``min_relief_px`` farther (the band just outside each edge, a quarter of its width
        wide, where it matches the right image)."""
        cn_ = np.array([-rp.centre_d[1], rp.centre_d[0]])
        hs = 0.25 * rp.width_px + 1.0
        relief: list[float] = []
        for sgn in (1.0, -1.0):
            side = match_band(fl, fr, None, None, rp.centre_p + sgn * (half + 1.0 + hs) * cn_, rp.centre_d,
                              rp.overlap, hs, prm, (prm.min_disparity_px, bm.coarse_disparity + 2.0), 0.0,
                              coarse_only=True, below=params.min_band_zncc)
            if side.coarse_zncc >= params.min_band_zncc:
                relief.append(bm.coarse_disparity - side.coarse_disparity)
                if relief[-1] >= params.min_relief_px:
                    break  # one side farther is enough (the other is searched only when this one is not)
        return relief

    def _surface(rp, bm, half: float, d_lo: float, excl: float, z_above: float | None = None):
        """The band's face measured as one surface: ``(q, v, inl, P, seg, source)`` (its 3D line, the
        inliers of its points ``P`` (N, 3) in ``base``, the 2D centre segment, ``face`` or ``edges``), or
        why it is not one (str).

        ``z_above`` (base z, m): only a surface below this height is wanted; a band whose stereo search
        cannot reach a disparity that near is not measured (the reason says so)."""
        seg = rp.centre_segment()
        give_up = None if z_above is None else functools.partial(_above_at, geom, z_above)
        # The depth itself from the face's inside only: the long edges of a
        # rolled steel profile are its bends, whose outline moves with the
        # viewpoint (by about 1 px of disparity between the two cameras in
        # the simulator, as on a real profile); the face's own texture does
        # not. The screw heads are masked where they are (they hang below
        # the face), with their blurred halo.
        source = "face"
        face = 0.5 * rp.width_px - params.edge_margin_px > 1.0

        def face_match(stop):
            fl2, fr2, gxr2, gyr2 = _face_images()
            return match_band(fl2, fr2, gxr2, gyr2, rp.centre_p, rp.centre_d, rp.overlap,
                              0.5 * rp.width_px - params.edge_margin_px, prm,
                              (bm.coarse_disparity - FACE_SEARCH_PX, bm.coarse_disparity + FACE_SEARCH_PX), 0.0,
                              head_radius_px=0.5 * params.screw_head_diameter_m * bm.coarse_disparity / geom.B,
                              give_up=stop)

        def edges_match(stop):
            # No face texture (or no face inside at this distance): the
            # edges' disparity, biased as said, without the screws' strip;
            # the halo mask would take the edges themselves here.
            gxr, gyr = _right_grads()
            return match_band(fl, fr, gxr, gyr, rp.centre_p, rp.centre_d, rp.overlap, half, prm_edges,
                              (bm.coarse_disparity - FACE_SEARCH_PX, bm.coarse_disparity + FACE_SEARCH_PX), excl,
                              give_up=stop)

        bi = face_match(give_up) if face else None
        be = None
        if bi is not None and bi.extras.get("given_up"):
            # The face cannot reach below z_above; the edges band, used when
            # the face gives too few points, must not either.
            be = edges_match(give_up)
            if be.extras.get("given_up"):
                return f"no stereo point can be below {z_above:.3f} m"
            bi = face_match(None)
        if bi is not None and np.isfinite(bi.disparity).sum() >= MIN_POINTS_3D:
            use = bi
        else:
            use, source = be if be is not None else edges_match(give_up), "edges"
            if use.extras.get("given_up"):
                return f"no stereo point can be below {z_above:.3f} m"
        ok = np.isfinite(use.disparity)
        uv3, d3 = use.uv[ok], use.disparity[ok]
        if len(d3) < MIN_POINTS_3D:
            return f"{len(d3)} stereo points on the band"
        P = geom.points(uv3, d3)
        finite = np.all(np.isfinite(P), axis=1)
        P = P[finite]
        n_plane = geom.line_plane(seg)
        try:
            q, v, inl = _fit_in_plane(P, geom, n_plane, horizontal, threshold_m=0.004)
        except ValueError as exc:
            return str(exc)
        if inl.sum() < MIN_POINTS_3D:
            return f"{int(inl.sum())} consistent 3D points"
        # A face is one surface: a good part of its points (RobustParams.
        # min_inlier_frac) agree with the line. A band whose points scatter
        # over depth (a "pair" of unrelated edges with the slab between
        # them) is not a member, whatever its width.
        if inl.sum() < params.min_inlier_frac * len(P):
            return f"only {int(inl.sum())} of {len(P)} face points on one line"
        # The width prior kept the coarse search off the depths a face this
        # wide in px cannot be at. A band that matches BETTER farther away
        # (a shadow or a mark on the slab, whose true depth makes it far
        # wider than a member) has had a false match picked in range.
        if d_lo > prm.min_disparity_px + 3.0:
            far = match_band(fl, fr, None, None, rp.centre_p, rp.centre_d, rp.overlap, half, prm,
                             (prm.min_disparity_px, d_lo), excl, coarse_only=True, below=bm.coarse_zncc)
            if far.coarse_zncc > bm.coarse_zncc:
                return (f"the band matches better farther than its width allows (ZNCC {far.coarse_zncc:.2f} at "
                        f"{far.coarse_disparity:.0f} px, {bm.coarse_zncc:.2f} at {bm.coarse_disparity:.0f} px)")
        return q, v, inl, P, seg, source

    # Single faces within width_tol, double ones within double_width_tol
    # (a C-38 carrying channel, 38-42 mm measured, is neither).
    tol = [params.width_tol] + [params.double_width_tol] * (len(widths) - 1)
    cos_pair = np.cos(np.deg2rad(params.pair_angle_deg))  # two edges of one face are parallel within this

    def _width(P, q, v, inl, ea, eb) -> tuple[float, list[float]]:
        """The face width between the planes of edges ``ea``, ``eb`` at the inliers' centroid on the line
        (``q``, ``v``), m, and by how much it misses each member width's tolerance (<= 0: that member's)."""
        Pm = P[inl].mean(axis=0)
        w = _face_width(geom, q + ((Pm - q) @ v) * v, v, geom.line_plane(ea.endpoints()),
                        geom.line_plane(eb.endpoints()))
        return w, _width_misses(w, widths, tol)

    best_dist = np.inf
    tried = [0, 0, 0, 0]  # per tier: clean Hough pairs, the others, partner pairs, inner-line pairs
    measured_edges: set[int] = set()  # the Hough edges of the pairs tried (their sides were matched)

    def _queue() -> Iterator[tuple[int, Pair]]:
        """(tier, pair) to try, in order, ring by ring of where the operator aims (the centre lines within
        ``ring_px``, then within ``aim_px``): in each, the Hough edges' pairs (clean ones first, those formed
        only by leaving inner lines out last: ``Pair.inner_lines``), then the
        partner pairs while nothing is verified (or the partner search has begun: it goes on, nearest first,
        to make sure of the pairs as near as a member found); then the Hough edges' pairs farther out (the
        members of Table 1 lie within 21 px; a far pair is tried only while it can still be the nearest
        member or as near as it: ``ambiguity_px``). Each tier's pairs of a ring nearest the centre first (the
        distance of the centre segment; the partner search's rings by it too)."""
        nonlocal partners
        more = list(asked)  # partner pairs taken from the search and not yet tried
        for lo, hi in ((-np.inf, ring_px), (ring_px, aim_px)):
            yield from ((0, p) for p in clean if lo < p.line_distance_to(centre) <= hi)
            yield from ((1, p) for p in rest if lo < p.line_distance_to(centre) <= hi)
            yield from ((3, p) for p in inner if lo < p.line_distance_to(centre) <= hi)
            if verified and partners is None:
                continue
            # A partner pair is searched for only while it can still be tried.
            if partners is None:
                partners = PartnerPairs(edges, gxl, gyl, centre, max_d, pairs, params, aim_px)
            while tried[2] < params.max_candidates:
                # Only a pair that can still be tried (within ambiguity_px of
                # the nearest member verified) and lies in this ring is
                # searched for: once a member is found, the search need not
                # make sure of the next pair.
                limit = best_dist + params.ambiguity_px
                if hi < aim_px:
                    limit = min(limit, ring_px)  # the first ring's pairs only
                if more:
                    if more[0].distance_to(centre) > limit:
                        break
                    p = more.pop(0)
                else:
                    p = partners.next_within(limit)
                if p is None:
                    break
                yield 2, p
        yield from ((0, p) for p in clean if p.line_distance_to(centre) > aim_px)
        yield from ((1, p) for p in rest if p.line_distance_to(centre) > aim_px)
        yield from ((3, p) for p in inner if p.line_distance_to(centre) > aim_px)

    for tier, rp in _queue():
        if tried[tier] >= params.max_candidates:
            continue
        dist_c = rp.distance_to(centre)
        # A pair that holds a verified joist-wide band, no wider than a double
        # joist there, may be its whole face (a double joist, of which an
        # inner line and one edge were verified): measured all the same.
        holds = any(_width_class(c["w_m"], widths, tol) == 0 and _holds(rp, c, cos_pair)
                    and rp.width_px * c["w_m"] <= c["pair"].width_px * widths[-1] * (1.0 + tol[-1]) for c in verified)
        if dist_c > best_dist + params.ambiguity_px and not holds:
            continue  # it cannot win (a pair of another tier or range may still be near enough)
        if tier in (1, 3) and verified and not holds:
            continue  # a clean pair was verified: no need for the rest
        tried[tier] += 1
        hough_ab = (id(rp.a), id(rp.b))
        # Second, full-density refinement of the two edges over the pair's overlap.
        a, b = refine_edges([rp.a, rp.b], gxl, gyl, params, [_overlap_on(rp.a, rp), _overlap_on(rp.b, rp)])
        if a is None or b is None:
            rejected.append("edge refinement failed")
            continue
        rr_ = find_pairs([a, b], params_refined, between_test=False)
        rp = rr_[0] if rr_ else None
        if rp is None:
            rejected.append("refined edges no longer a pair")
            continue
        # 1. The whole band, face and both edges (+1.5 px: the blurred edge
        # profile), against the right image: is this a surface that matches
        # (a member face does, a pair of unrelated edges does not), and at
        # what disparity. Prior from the width: d = B * width_px / W for a face
        # seen square on; foreshortening only narrows it (lower bound 0.8).
        half = 0.5 * rp.width_px + 1.5
        d_lo = max(prm.min_disparity_px, BAND_PRIOR[0] * geom.B * rp.width_px / max(widths))
        d_hi = min(prm.max_disparity_px, BAND_PRIOR[1] * geom.B * rp.width_px / min(widths))
        excl = params.screw_strip_frac * rp.width_px
        bm = match_band(fl, fr, None, None, rp.centre_p, rp.centre_d, rp.overlap, half, prm, (d_lo, d_hi), excl,
                        coarse_only=True, below=params.min_band_zncc)
        if not (bm.coarse_zncc >= params.min_band_zncc):
            # A band's score is quoted only when nothing is found; a search
            # stopped as soon as the score was sure to fail finishes then.
            rejected.append(functools.partial(_poor_match, bm))
            continue
        # Its sides are matched (the relief test): the strips beside its edges
        # are measured (a band that matched nowhere had nothing beside it
        # measured, and its edges keep their strips).
        measured_edges.update(hough_ab)
        # 2. A member hangs below what is beside it (its own sides, the
        # channels, the slab): beside at least one of its edges the view goes
        # farther. A shadow or a mark on the slab has the slab on both sides.
        # This needs only the band's coarse disparity, so it comes before the
        # face's own match: a band that fails it is never the member, and its
        # face is measured (``_surface``) only when a member is found, where
        # its height may still be the lowest surface (the end). In a view with
        # no member that is most of the face matches saved (benchmark pair 3:
        # four of its five).
        relief = _relief(rp, bm, half)
        if not relief or max(relief) < params.min_relief_px:
            rejected.append("nothing beside the band is farther than it"
                            + (f" ({max(relief):.0f} px)" if relief else " (neither side matches)"))
            deferred.append((rp, bm, half, d_lo, excl))
            continue
        # 3. Each edge is this face's: a face's edge (its bend, or its outline
        # against what is behind it, which moves with the face) has the face's
        # disparity. An edge on the slab or a channel behind, paired with a
        # line inside a face (its rolled strips, resolved near the member),
        # makes a band that straddles the face's true edge and matches at the
        # face's depth: its line is half a face off (docs/lgs.md, step 5).
        behind = _edge_behind_m(geom, fl, fr, (a, b), rp, bm, prm, params)
        if behind is not None:
            rejected.append(f"an edge of the band is {behind * 1e3:.0f} mm behind its face (not its edge)")
            continue
        got = _surface(rp, bm, half, d_lo, excl)
        if isinstance(got, str):
            rejected.append(got)
            continue
        q, v, inl, P, seg, source = got
        # What passed so far is a surface measured at this height, member or
        # not (a joist's face paired at a wrong width, the slab beside a
        # shadow): the member hangs lowest, so no candidate far above it is
        # the member (see the end).
        surfaces_z.append(float(q[2]))
        w_m, rel = _width(P, q, v, inl, a, b)
        if np.isfinite(w_m) and w_m < widths[0] * (1.0 - params.width_tol):
            # Narrower than any member: a face that ends in a thin line of the
            # other shading (a bend and flange shaded away from the light,
            # against a background as bright as the face) has its edge on the
            # line's inner flank. Measured again with that edge on the line's
            # centre, from the same stereo points (docs/lgs.md, step 5). One
            # edge only, the other a step: a band between two such lines is
            # as likely a strip between two gaps (Table 1, seed 0, B 4: a
            # carrying channel's, 7.3 px, whose two moves made it a member).
            a2, b2 = (face_boundary(e, e.n if (e.p - o.p) @ e.n > 0 else -e.n, gxl, gyl, params)
                      for e, o in ((a, b), (b, a)))
            rr2 = find_pairs([a2, b2], params_refined, between_test=False) if (a2 is a) != (b2 is b) else []
            if rr2:
                seg2 = rr2[0].centre_segment()
                try:
                    q2, v2, inl2 = _fit_in_plane(P, geom, geom.line_plane(seg2), horizontal, threshold_m=0.004)
                except ValueError:
                    inl2 = np.zeros(len(P), bool)
                if inl2.sum() >= max(MIN_POINTS_3D, params.min_inlier_frac * len(P)):
                    w2, rel2 = _width(P, q2, v2, inl2, a2, b2)
                    if np.isfinite(w2) and min(rel2) <= 0:
                        rp, a, b, seg, q, v, inl, w_m, rel = rr2[0], a2, b2, seg2, q2, v2, inl2, w2, rel2
                        dist_c = rp.distance_to(centre)
        if not np.isfinite(w_m) or min(rel) > 0:
            rejected.append(f"face width {w_m * 1e3:.1f} mm is not a member's")
            continue
        res = float(np.sqrt(np.mean(np.linalg.norm((P[inl] - q) - np.outer((P[inl] - q) @ v, v), axis=1) ** 2)))
        verified.append(dict(pair=rp, a=a, b=b, q=q, v=v, inl=inl, w_m=w_m, res=res, dist=dist_c, seg=seg,
                             n_pts=int(inl.sum()), bm=bm, source=source))
        best_dist = min(best_dist, dist_c)
    if verified:
        # The bands set aside by the relief test are surfaces too where their
        # face measures as one (a joist's face paired with an edge beside it).
        # Only one below every verified candidate's height less
        # above_margin_m can change which of them stay (the end): a band
        # whose stereo cannot reach that near is not measured.
        z_need = max(c["q"][2] for c in verified) - params.above_margin_m
        for args in deferred:
            # Not even matched where the band's coarse disparity plus what the
            # face match adds to it (its search range, a chunk's own search
            # and reach; the sections' line not extrapolated past its range)
            # keeps the whole band above z_need: slab stripes 0.4 m above the
            # member (Table 1, seed 3, B 9: four of them, 4 ms).
            rp_, bm_ = args[0], args[1]
            d_top = np.ceil(bm_.coarse_disparity + FACE_SEARCH_PX) + params.chunk_search_px + CHUNK_REACH_PX
            if _above_at(geom, z_need, rp_.centre_segment()[None], np.array([d_top])):
                continue
            got = _surface(*args, z_above=z_need)
            if not isinstance(got, str):
                surfaces_z.append(float(got[0][2]))
        # The surfaces beside the edges near the centre, measured whether or
        # not any of their pairs was tried: the member may be an edge whose
        # partner the searches missed, nearer the camera than a verified
        # band on the slab (docs/lgs.md, "the lowest surface").
        surfaces_z.extend(_strip_heights(geom, fl, fr, [e for e in edges if id(e) not in measured_edges], centre,
                                         aim_px, z_need, prm, params))
    timings["stereo"] = (time.perf_counter() - t) * 1e3
    if not verified:
        why = "; ".join(sorted({r if isinstance(r, str) else r() for r in rejected})) or "no candidate near the centre"
        return _not_found(f"no member-like candidate passed the stereo checks ({why})", "robust", horizontal,
                          timings, lines=lines)
    # The LGS is the lowest thing of the ceiling (the boards are gone; the
    # channels, ducts and the slab are above the joists' faces): a
    # member-like candidate clearly above a surface measured near the centre
    # (another candidate, or a band that failed only the width or the relief
    # test: a joist's face paired with a wrong edge) is a shadow, a mark or
    # a band on the slab, or a carrying channel, not the member the camera
    # looks at.
    lowest = min(surfaces_z)
    above = [c for c in verified if c["q"][2] - lowest >= params.above_margin_m]
    verified = [c for c in verified if c["q"][2] - lowest < params.above_margin_m]
    if not verified:
        return _not_found(
            f"the member-like candidates are {min(c['q'][2] for c in above) - lowest:.2f} m or more above a "
            f"surface measured near the image centre (a band on the slab or a channel, not the member)",
            "robust", horizontal, timings, lines=lines)
    # Where the camera looks, in metres: the operator aims at the member (the
    # teach poses within 40 mm of it), so a candidate whose line passes
    # farther than max_aim_offset_m from the optical axis, at the depth it
    # was measured at, is a neighbour of a member that was missed (the px
    # gates of step 2 hold a 303 mm spacing off only near 1 m: at 2 m the
    # neighbour is 69 px off).
    off = [_off_axis_m(geom, c["q"], c["v"]) for c in verified]
    beside = [o for o in off if o > params.max_aim_offset_m]
    verified = [c for c, o in zip(verified, off) if o <= params.max_aim_offset_m]
    if not verified:
        return _not_found(
            f"the member-like candidates are {min(beside):.2f} m or more beside where the camera looks (a "
            f"neighbouring member; the one aimed at was not measured)", "robust", horizontal, timings, lines=lines)
    verified.sort(key=lambda c: c["dist"])
    best = verified[0]
    # One member measured through two pairs of edges: the pair with the
    # straighter edges locates it better (a bend's shading or a crossing
    # strip bends the other's), but never a joist-wide part of a double
    # joist's face (an inner line of it and one of its edges) over the
    # whole face (as far from the centre as it may be: it holds the first).
    same = [c for c in verified if _same_member(best, c)
            and (c["dist"] - best["dist"] <= params.ambiguity_px or _holds(c["pair"], best, cos_pair))]
    same = _whole_faces(same, widths, tol, cos_pair)
    best = min(same, key=lambda c: max(c["a"].residual_px, c["b"].residual_px))
    group = [geom.polyline_raw(best["a"].endpoints()), geom.polyline_raw(best["b"].endpoints())]
    seg_raw = geom.to_raw(best["seg"])
    for other in verified:
        if other is best:
            continue
        if other["dist"] - verified[0]["dist"] > params.ambiguity_px:
            break
        if not _same_member(best, other):
            return _not_found(
                f"two members equally near the image centre ({best['dist']:.0f} px and {other['dist']:.0f} px);"
                " aim the camera at one", "robust", horizontal, timings, ambiguous=True, lines=lines,
                group=group, segment_px=seg_raw, width_px=best["pair"].width_px)
    return LocateResult(
        status="ok", member=MemberEstimate(best["q"], best["v"], best["w_m"]), segment_px=seg_raw,
        width_px=best["pair"].width_px, lines=lines, group=group, n_points_3d=best["n_pts"],
        residual_m=best["res"], method="robust", horizontal=horizontal, timings_ms=timings,
        extras={"candidates": len(pairs), "verified": len(verified), "edge_residual_px":
                [best["a"].residual_px, best["b"].residual_px], "disparity": best["bm"].coarse_disparity,
                "depth_from": best["source"]},
    )


def _poor_match(bm: BandMatch) -> str:
    """The reason for a band whose coarse match (``BandMatch``) scores under ``min_band_zncc``, with its score
    (from the search's other sections where it stopped early: ``match_band``'s ``below``)."""
    if bm.extras.get("below"):
        bm = bm.extras["finish"]()
    return f"the band matches the right image poorly (ZNCC {bm.coarse_zncc:.2f})"


def _above_at(geom: _Geometry, z_m: float, ends: np.ndarray, d_px: np.ndarray) -> bool:
    """Whether every point of the image segments ``ends`` (K, 2, 2), rectified px, at any disparity below
    its segment's ``d_px`` (K,) is above the height ``z_m`` (base z, m), by 1 um at least.

    Along each pixel's ray the point rises with its distance (1 / disparity)
    when the ray points up; at one disparity its height is linear along a
    segment, so a segment's two ends at its ``d_px`` bound it from below.
    Any end not seen from below (a ray pointing down or level) answers False.
    """
    ends = np.asarray(ends, float).reshape(-1, 2)
    z = geom.points(ends, np.repeat(np.asarray(d_px, float), 2))[:, 2]
    if not np.all(np.isfinite(z)):
        return False
    return bool(np.all(z > geom.c[2]) and z.min() > z_m + 1e-6)


def _off_axis_m(geom: _Geometry, q: np.ndarray, v: np.ndarray) -> float:
    """Distance (m) between the 3D line (``q``, ``v``) and the optical axis of the left camera."""
    axis = geom.T[:3, 2]
    p = closest_point_to_ray(q, v, geom.c, axis) - geom.c
    return float(np.linalg.norm(p - (p @ axis) * axis))


def _strip_heights(geom: _Geometry, fl: np.ndarray, fr: np.ndarray, edges: list, centre: np.ndarray,
                   aim_px: float, z_below: float, prm: RobustParams, params: RobustParams) -> list[float]:
    """Heights (base z, m) of the strips beside the edges near the centre that lie below ``z_below``.

    Each edge whose line passes within ``aim_px`` of ``centre`` has a strip on
    either side (``width_px_range[0]`` wide, beyond the blurred edge's 1.5 px),
    coarse-matched against the right image over the whole stereo range. A strip
    whose best match (ZNCC ``min_band_zncc`` or more) puts it, one disparity px
    farther than matched (the coarse search's whole px), wholly below
    ``z_below`` is a surface there, at that bound's height. A member whose pair
    was not formed (its far edge neither a Hough seed nor among the partner
    search's nearest seeds) still shows its face beside its edge, so a band on
    the slab is not returned above it.
    """
    hs = 0.5 * params.width_px_range[0]
    out: list[float] = []
    for e in edges:
        if abs((centre - e.p) @ e.n) > aim_px:
            continue
        s_c = float((centre - e.p) @ e.d)
        span = (max(e.s0, s_c - STRIP_HALF_PX), min(e.s1, s_c + STRIP_HALF_PX))
        if span[1] - span[0] < 1.5 * params.section_px:
            continue  # fewer than two sections: no agreement to test (a 100 px strip at ZNCC 0.72-0.80 is chance)
        ends = np.array([e.p + span[0] * e.d, e.p + span[1] * e.d])
        for sgn in (1.0, -1.0):
            shift = sgn * (1.5 + hs) * e.n  # the strip's centre line from the edge's
            bm = match_band(fl, fr, None, None, e.p + shift, e.d, span, hs, prm,
                            (prm.min_disparity_px, prm.max_disparity_px), 0.0, coarse_only=True,
                            below=params.min_band_zncc)
            sec_d, sec_z = bm.extras.get("sections", (np.zeros(0), np.zeros(0)))
            # A surface, not a chance match: every section matches, at one
            # disparity (a chance match of so narrow a strip picks a peak per
            # section: 215 and 59 px, median 137).
            if not (bm.coarse_zncc >= params.min_band_zncc and len(sec_z) >= 2 and np.all(sec_z >= params.min_band_zncc)
                    and np.all(np.abs(sec_d - bm.coarse_disparity) <= STRIP_AGREE_PX)):
                continue
            z = geom.points(ends + shift, np.full(2, bm.coarse_disparity - 1.0))[:, 2]
            if np.all(np.isfinite(z)) and np.all(z > geom.c[2]) and z.max() < z_below:
                out.append(float(z.max()))
    return out


def _edge_behind_m(geom: _Geometry, fl: np.ndarray, fr: np.ndarray, edges: tuple, rp, bm, prm: RobustParams,
                   params: RobustParams) -> float | None:
    """How far (m) behind the band's face one of its ``edges`` lies, or ``None`` where both are the face's.

    The strip just inside each edge (``width_px_range[0]`` wide, the
    narrowest pair, beyond the blurred edge's 1.5 px and not past the band's
    centre line) is coarse-matched over the band's sections, from the
    farthest disparity searched to just past the band's own (``bm``'s
    sections). Inside a face's edge (its bend, or its outline against what is
    behind, which moves with the face) that strip is the face; inside a line
    on the slab or a channel it is the slab, up to the member's own edge. An
    edge is behind the face where its strip matches (``min_band_zncc``) more
    than ``above_margin_m`` farther than the band in the same section (and at
    least ``STRIP_AGREE_PX``, the coarse peaks' spread) in more sections than
    it matches at the face: the members' own parts reach 19 mm above their
    face, the channels and the slab are farther. (A strip ON the edge took the
    background's texture beyond a member's outline: Table 1, seed 1, C 5,
    10 px farther in 4 of its 8 sections.)

    Returns
    -------
    float or None
        The median, over the sections where it matched farther, of how far
        behind the face the edge's strip lies, m.
    """
    band_d = bm.extras.get("sections", (np.zeros(0), np.zeros(0)))[0]
    if not len(band_d) or not np.all(np.isfinite(band_d)):
        return None
    Z = geom.f * geom.B / band_d  # the face's depth in each section, m (along the optical axis)
    margin = np.maximum(STRIP_AGREE_PX, band_d - geom.f * geom.B / (Z + params.above_margin_m))
    hs = 0.5 * params.width_px_range[0]
    inward = min(1.5 + hs, 0.5 * rp.width_px)
    for e in edges:
        p_e = e.p + ((rp.centre_p - e.p) @ e.d) * e.d  # the edge's point across from the band's centre point
        p_e = p_e + inward * (rp.centre_p - p_e) / max(1e-9, float(np.linalg.norm(rp.centre_p - p_e)))
        em = match_band(fl, fr, None, None, p_e, rp.centre_d, rp.overlap, hs, prm,
                        (prm.min_disparity_px, float(band_d.max()) + STRIP_AGREE_PX), 0.0, coarse_only=True)
        sec_d, sec_z = em.extras.get("sections", (np.zeros(0), np.zeros(0)))
        if len(sec_d) != len(band_d):
            continue
        matched = np.isfinite(sec_z) & (sec_z >= params.min_band_zncc)
        far = matched & (sec_d < band_d - margin)
        if far.sum() > (matched & ~far).sum():
            dz = geom.f * geom.B / sec_d[far] - Z[far]
            return float(np.median(dz))
    return None


def _holds(pr, c: dict, cos_tol: float) -> bool:
    """Whether pair ``pr`` is wider than candidate ``c``'s and its band (with the blurred edges' 1.5 px) holds
    both of ``c``'s edges, parallel to it (``|cos|`` of their angle ``cos_tol`` or more)."""
    if pr.width_px <= c["pair"].width_px:
        return False
    n = np.array([-pr.centre_d[1], pr.centre_d[0]])
    h = 0.5 * pr.width_px + 1.5
    # Each edge's point across from the pair's centre point, and its offset from the centre line.
    return all(abs(float(e.d @ pr.centre_d)) >= cos_tol
               and abs(float((e.p + ((pr.centre_p - e.p) @ e.d) * e.d - pr.centre_p) @ n)) <= h
               for e in (c["a"], c["b"]))


def _width_misses(w_m: float, widths: tuple[float, ...], tol: list[float]) -> list[float]:
    """By how much the face width ``w_m`` misses each member width's relative tolerance (<= 0: that member's)."""
    return [abs(w_m - wx) / wx - t for wx, t in zip(widths, tol)]


def _width_class(w_m: float, widths: tuple[float, ...], tol: list[float]) -> int:
    """Which of ``widths`` (0: a joist, 1: a double joist) the face width ``w_m`` is nearest within its tolerance."""
    return int(np.argmin(_width_misses(w_m, widths, tol)))


def _whole_faces(cands: list[dict], widths: tuple[float, ...], tol: list[float], cos_tol: float) -> list[dict]:
    """The candidates (of one member) but those of a joist's width whose edges lie in a double joist's band.

    Near the member a double joist's face shows its inner lines (the screw
    rows 12.5 mm off its centre, its rolled strips): one of them with one of
    its edges measures as a joist, 25-30 mm, 10-13 mm beside the double's
    centre line. A face holds its inner lines, never the reverse: where a
    double joist's pair holds that band, the double is the member.
    """
    doubles = [c for c in cands if _width_class(c["w_m"], widths, tol) > 0]
    return [c for c in cands if not (_width_class(c["w_m"], widths, tol) == 0
                                     and any(_holds(d["pair"], c, cos_tol) for d in doubles))]


def _overlap_on(e, pr) -> tuple[float, float]:
    """The pair's overlap expressed along edge ``e``'s own parametrisation."""
    s = np.sort(e.along(pr.centre_segment()))
    return float(max(s[0], e.s0)), float(min(s[1], e.s1))


def _same_member(c1: dict, c2: dict) -> bool:
    """Two candidates are one member when their 3D lines nearly coincide."""
    v1, v2 = c1["v"], c2["v"]
    if abs(v1 @ v2) < np.cos(np.deg2rad(5.0)):
        return False
    d = c2["q"] - c1["q"]
    off = np.linalg.norm(d - (d @ v1) * v1)
    return bool(off < 0.6 * max(c1["w_m"], c2["w_m"]))


def locate_member(
    left_raw: np.ndarray,
    right_raw: np.ndarray,
    rig,
    T_base_camera: np.ndarray,
    method: str = "robust",
    horizontal: bool = False,
    expected_width_m: float = 0.025,
    allow_double: bool = True,
    params: PaperParams | RobustParams | None = None,
) -> LocateResult:
    """Find the LGS member nearest the image centre and measure its 3D line.

    Parameters
    ----------
    left_raw, right_raw : ndarray, shape (H, W) or (H, W, 3), uint8
        Raw (distorted, unrectified) stereo pair, RGB or grey.
    rig : screwsight.camera.StereoRig
        Calibration of the pair.
    T_base_camera : ndarray, shape (4, 4)
        Pose of the raw left optical frame in ``base``.
    method : {"robust", "paper"}
        Ours (default) or the paper's Hough method with PCA.
    horizontal : bool
        The paper's assumption that the ceiling is level: the member's
        direction has no z component.
    expected_width_m : float
        Width of a member's underside face (25 mm); the robust method
        accepts faces of this width and, with ``allow_double``, twice it
        (double joists).
    allow_double : bool
    params : PaperParams or RobustParams, optional
        Thresholds of the method.

    Returns
    -------
    LocateResult
        ``status`` ``ok`` with ``member``; otherwise ``not_found`` with
        ``reason`` (and ``ambiguous`` where two members are equally near the
        centre; never a guessed line).

    Raises
    ------
    ImageError
        Images of the wrong type or size.
    TransformError
        ``T_base_camera`` not rigid.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, not {method!r}")
    T = check_rigid(T_base_camera, "T_base_camera")
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    gl0, gr0 = _gray(left_raw, "left image"), _gray(right_raw, "right image")
    t = time.perf_counter()
    gl, gr = rig.rectify(gl0, gr0)
    timings["rectify"] = (time.perf_counter() - t) * 1e3
    import cv2

    clipped = sum(clipped_fractions(gl0))
    if clipped > MAX_CLIPPED_FRAC or float(cv2.meanStdDev(gl0)[1][0, 0]) < 2.0:
        timings["total"] = (time.perf_counter() - t_all) * 1e3
        return _not_found(f"the left image is saturated or blank ({clipped * 100:.0f} % clipped pixels)",
                          method, horizontal, timings)
    geom = _Geometry(rig, T)
    if method == "paper":
        res = _locate_paper(gl, gr, geom, horizontal, expected_width_m, timings,
                            params if isinstance(params, PaperParams) else PaperParams())
    else:
        widths = (expected_width_m, 2 * expected_width_m) if allow_double else (expected_width_m,)
        res = _locate_robust(gl, gr, geom, horizontal, widths, timings,
                             params if isinstance(params, RobustParams) else RobustParams())
    res.timings_ms["total"] = (time.perf_counter() - t_all) * 1e3
    return res


def locate_in_recording(rec, frame_index: int | None = None, **kw: Any) -> LocateResult:
    """:func:`locate_member` on one frame of a :class:`screwsight.recording.Recording`.

    Parameters
    ----------
    rec : Recording
    frame_index : int, optional
        Frame ``index``; default the teach frame.
    **kw
        Passed to :func:`locate_member`.

    Raises
    ------
    RecordingError
        No such frame, or (``frame_index`` None) no usable teach frame: bad
        input, the message names frames.jsonl and says why.
    """
    if frame_index is None:
        frame = rec.require_teach()
    else:
        frame = rec.by_index(int(frame_index))
    res = locate_member(frame.load_left(), frame.load_right(), rec.rig, frame.T_base_camera, **kw)
    res.frame = int(frame.index)
    return res


def nearest_gt_member(estimate: MemberEstimate, members, T_base_camera: np.ndarray):
    """The ground-truth member the estimate describes: the one parallel to it
    (within 20 deg, horizontal directions) nearest its reference point."""
    from .metrics import closest_point_to_ray

    T = np.asarray(T_base_camera, float)
    p = closest_point_to_ray(estimate.point, estimate.direction, T[:3, 3], T[:3, 2])
    best, best_d = None, np.inf
    for m in members:
        g = m.end - m.start
        v = estimate.direction
        c = abs(g[:2] @ v[:2]) / (np.linalg.norm(g[:2]) * np.linalg.norm(v[:2]) + 1e-12)
        if c < np.cos(np.deg2rad(20.0)):
            continue
        d = p - m.start
        u = g / np.linalg.norm(g)
        dist = float(np.linalg.norm(d - (d @ u) * u))
        if dist < best_d:
            best, best_d = m, dist
    return best
