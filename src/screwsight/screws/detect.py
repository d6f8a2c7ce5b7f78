"""Screw detection in one image: the paper's detector and ours.

``method="paper"`` (:func:`detect_paper`), as published (section 2.2): one
three-region template sized by the pinhole model from the head diameter and
the camera-to-member distance; ``cv2.matchTemplate`` over the whole raw
grayscale image with ``TM_CCORR_NORMED``; candidates by Eq. 1,
``0.99 max_k <= corr <= max_k``; then only those inside the limited area.

``method="ours"`` (:class:`ScrewDetector`), the default:

1. the screw-head plane is resampled onto a metric strip aligned with the
   member (:func:`screwsight.screws.strip.strip_warp`): the limited area
   *is* the working image, undistorted, a few tens of thousands of pixels;
   its map is made once per pass and moved with the camera along the member
   (:meth:`screwsight.screws.strip.StripWarp.shifted`), one remap per frame;
2. seeds: local maxima (non-maximum suppression) of |NCC| with two
   rotation-free head templates at half resolution (both polarities), plus
   the predicted positions of screws already seen in earlier frames;
3. at each seed, zero-mean NCC (``TM_CCOEFF_NORMED``) against a bank of
   templates (head sizes, cross rotations, dark or bright ground, glare) on
   the 3x3 pixels around it (the seed placed to the pixel from the
   response's subpixel peak) -- all seeds' patches in one gather, the 48
   templates through the 15 dimensions they span (:class:`_TemplateSet`) --,
   the best template and a quadratic subpixel peak; accepted above an
   absolute threshold (lower for predicted screws); then centred on the cross;
4. the right image: the same strip grid seen by the right camera (its map
   made with the left one), resampled only in windows around the
   candidates, the cross searched along the baseline's direction, the two
   rays triangulated; a candidate whose 3D point is not on the head plane (a
   highlight on the face, a distractor behind) or that is not seen in the
   right image is rejected.

Why the two NCC variants: the paper says "normalized grayscale
cross-correlation", which in OpenCV (``CV_TM_CCORR_NORMED`` in the 2007
library the paper used) is the cross-correlation normalised by the two
norms, without removing the means; it is what reproduces its Fig. 6 (values
near 1 everywhere bright, a "steady and high" band). Ours removes the means
(``TM_CCOEFF_NORMED``): invariant to the gain and offset of the lighting, so
one threshold holds in morning, afternoon and night.

Every candidate's pixel coordinates are in the RAW (distorted) left image.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..member import MemberEstimate
from ..transforms import invert_transform
from .strip import (
    BOARD_THICKNESS_M,
    StripWarp,
    points_in_polygon,
    strip_polygon_px,
    strip_warp,
)
from .template import head_diameter_px, paper_template, template_bank

__all__ = [
    "Candidate",
    "FrameDetections",
    "to_gray",
    "detect_paper",
    "ScrewDetector",
    "backproject_to_plane",
    "METHODS",
    "INITIAL_HEIGHT_GATE_M",
    "THRESHOLD",
]

METHODS = ("paper", "ours")

#: The stereo gate around the nominal head plane before a pass has measured
#: the plane (:class:`ScrewDetector`'s ``initial_height_gate_m``): the locator's
#: height error the pass can absorb. The fusion needs it too: a measured level
#: that may be the member face's texture with the heads one board below it
#: still inside this gate must not narrow the gate
#: (:meth:`screwsight.screws.fusion.ScrewTracker.gate_plane_offset`).
INITIAL_HEIGHT_GATE_M = 0.0085

#: The NCC a candidate needs in the left image, unpredicted (:class:`ScrewDetector`'s
#: ``threshold``). The fusion takes a left-only match the right camera could not
#: check down to it as a weak view (:meth:`screwsight.screws.fusion.ScrewTracker.update`).
THRESHOLD = 0.6


@dataclass
class Candidate:
    """One detection in one image.

    Attributes
    ----------
    u, v : float
        Position in the RAW left image, px.
    score : float
        Correlation value (the method's NCC variant).
    in_strip : bool
        Inside the limited area (ours only ever reports such candidates).
    p_base : ndarray, shape (3,) or None
        The ray's intersection with the head plane (the member face moved
        the board thickness toward the camera), ``base``.
    stereo : bool
        Confirmed (and triangulated) in the right image.
    p_stereo : ndarray, shape (3,) or None
        The triangulated point, ``base``, when ``stereo``.
    right_score : float or None
        NCC in the right image.
    template : str
        Kind of the best template of the bank (``paper`` for the paper's).
    predicted : bool
        Found at a position predicted from earlier frames.
    right_ray : tuple of two ndarray (3,), or None
        When ``stereo``: the right match's viewing ray, ``base``: the right
        camera's centre and the match's point on the nominal head plane
        (the fusion places a head from its right views when the left match
        lies off it, :meth:`screwsight.screws.fusion.ScrewTracker._accept_single`).
    """

    u: float
    v: float
    score: float
    in_strip: bool = True
    p_base: np.ndarray | None = None
    stereo: bool = False
    right_score: float | None = None
    template: str = "paper"
    predicted: bool = False
    p_stereo: np.ndarray | None = None
    right_ray: tuple[np.ndarray, np.ndarray] | None = None

    def to_dict(self) -> dict:
        d = {"u": round(float(self.u), 3), "v": round(float(self.v), 3), "score": round(float(self.score), 4)}
        if self.p_base is not None:
            d["position_on_plane"] = [round(float(x), 6) for x in self.p_base]
        if self.p_stereo is not None:
            d["position_stereo"] = [round(float(x), 6) for x in self.p_stereo]
        d["stereo"] = bool(self.stereo)
        if self.right_score is not None:
            d["right_score"] = round(float(self.right_score), 4)
        d["template"] = self.template
        if self.predicted:
            d["predicted"] = True
        return d


@dataclass
class FrameDetections:
    """Detections of one frame.

    Attributes
    ----------
    index : int
        Frame index in the recording.
    method : str
        ``paper`` or ``ours``.
    candidates : list of Candidate
        The candidates kept (inside the limited area): the paper's protocol
        scores these.
    outside : list of Candidate
        Candidates dropped for lying outside the limited area (paper) -- for
        the overlays.
    max_corr : float
        The image's maximum correlation (the paper's ``max_k``); NaN if none.
    strip_polygon : ndarray (M, 2) or None
        Outline of the limited area in the raw image (the paper's detector
        computes it; ours works inside the strip and leaves it to the caller).
    seconds : float
        Detection time of this frame (image decoding excluded).
    """

    index: int
    method: str
    candidates: list[Candidate] = field(default_factory=list)
    outside: list[Candidate] = field(default_factory=list)
    max_corr: float = float("nan")
    strip_polygon: np.ndarray | None = None
    seconds: float = 0.0

    def uv(self) -> np.ndarray:
        """(N, 2) raw pixels of the kept candidates."""
        return np.array([[c.u, c.v] for c in self.candidates], dtype=float).reshape(-1, 2)


def to_gray(image: np.ndarray) -> np.ndarray:
    """uint8 grayscale (H, W) from a mono or RGB image (ITU-R BT.601 weights)."""
    import cv2

    a = np.asarray(image)
    if a.ndim == 2:
        return a
    if a.ndim == 3 and a.shape[2] == 1:
        return a[..., 0]
    return cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)


def backproject_to_plane(camera: object, T_base_camera: np.ndarray, uv_raw: np.ndarray,
                         origin: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Intersect the viewing rays of raw pixels (N, 2) with a plane; base points (N, 3).

    NaN rows where a ray is parallel to the plane or meets it behind the camera.
    """
    T = np.asarray(T_base_camera, dtype=float)
    rays = camera.backproject(np.asarray(uv_raw, dtype=float).reshape(-1, 2), distorted=True) @ T[:3, :3].T
    c = T[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = ((origin - c) @ normal) / (rays @ normal)
    p = c + lam[:, None] * rays
    p[~(lam > 0)] = np.nan
    return p


# --------------------------------------------------------------------------
# The paper's detector
# --------------------------------------------------------------------------

def detect_paper(
    gray: np.ndarray,
    camera: object,
    T_base_camera: np.ndarray,
    member: object,
    *,
    head_diameter_m: float = 0.008,
    band: float = 0.99,
    index: int = -1,
    board_thickness_m: float = BOARD_THICKNESS_M,
) -> FrameDetections:
    """The paper's detector (section 2.2), as published.

    Parameters
    ----------
    gray : ndarray (H, W) uint8
        Raw left image, grayscale.
    camera : PinholeCamera
        Raw left camera.
    T_base_camera : ndarray (4, 4)
        Its pose in ``base``.
    member : member-like
        The LGS member's line (locator estimate).
    head_diameter_m : float
        Screw head diameter.
    band : float
        Eq. 1's factor: candidates where ``band * max_k <= corr <= max_k``.

    Notes
    -----
    Eq. 1 selects correlation *pixels*; the pixels of one plateau around a
    peak are one screw, so each 8-connected region of selected pixels gives
    one candidate at its maximum (the "squared patterns" of Fig. 9). The
    template's size comes from the camera-to-member distance (the face, as
    the paper sets it), the focal length and the head diameter. The 3D point
    of a candidate (for fusing the paper's candidates too) is its ray's
    intersection with the head plane -- the paper itself stops in 2D.
    """
    import cv2
    from scipy import ndimage

    t_start = time.perf_counter()
    m = MemberEstimate.from_any(member)
    R = m.R_base_member()
    T = np.asarray(T_base_camera, dtype=float)
    dist = abs(float((T[:3, 3] - m.point) @ R[:, 2]))
    tpl = paper_template(head_diameter_px(head_diameter_m, dist, camera.fx))
    g = np.asarray(gray, dtype=np.float32)
    corr = cv2.matchTemplate(g, tpl, cv2.TM_CCORR_NORMED)
    max_k = float(corr.max())
    selected = (corr >= band * max_k).astype(np.uint8)
    n, labels = cv2.connectedComponents(selected, connectivity=8)
    peaks = ndimage.maximum_position(corr, labels, index=np.arange(1, n)) if n > 1 else []
    off = (tpl.shape[1] - 1) / 2.0, (tpl.shape[0] - 1) / 2.0
    uv = np.array([[c + off[0], r + off[1]] for r, c in peaks], dtype=float).reshape(-1, 2)
    scores = np.array([corr[r, c] for r, c in peaks], dtype=float)
    poly = strip_polygon_px(m, T, camera)
    inside = points_in_polygon(uv, poly)
    origin = m.point - board_thickness_m * R[:, 2]
    p3 = backproject_to_plane(camera, T, uv, origin, R[:, 2]) if len(uv) else np.zeros((0, 3))
    out = FrameDetections(index, "paper", max_corr=max_k, strip_polygon=poly)
    for k in range(len(uv)):
        c = Candidate(float(uv[k, 0]), float(uv[k, 1]), float(scores[k]), bool(inside[k]),
                      p3[k] if np.all(np.isfinite(p3[k])) else None)
        (out.candidates if inside[k] else out.outside).append(c)
    out.seconds = time.perf_counter() - t_start
    return out


# --------------------------------------------------------------------------
# Ours
# --------------------------------------------------------------------------

def _clamp(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``np.clip`` without its per-call overhead (a dozen small calls per frame)."""
    return np.minimum(np.maximum(x, lo), hi)


def _parabola_vertex(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Offset in [-0.5, 0.5] of the vertex of the parabola through (-1, a), (0, b), (1, c); 0 where not a peak."""
    den = a - 2 * b + c
    off = np.divide(0.5 * (a - c), den, out=np.zeros(np.shape(den)), where=den < 0)
    return _clamp(off, -0.5, 0.5)


# Row and column offsets of the three samples (before, at, after the peak) of a
# separable parabola, (3, 2): along the rows in column 0, along the columns in column 1.
_PARABOLA_ROWS = np.array([[-1, 0], [0, 0], [1, 0]])
_PARABOLA_COLS = np.array([[0, -1], [0, 0], [0, 1]])
# The same samples in a flattened 3 x 3 (the bank's search around a seed):
# rows through (0, 1), (1, 1), (2, 1) in column 0, columns through (1, 0), (1, 1), (1, 2) in column 1.
_BANK_PARABOLA = np.array([[1, 3], [4, 4], [7, 5]])
# The (row, col) offsets of the bank's 3 x 3 places around a seed, row-major (:func:`_window_index`'s order).
_BANK_PLACES = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)])


def _peak_offsets(z: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Subpixel (drow, dcol) (K,) of the separable parabolas through z (K, H, W) around (a, b) (K,), 1 <= a, b <= H, W - 2.

    One gather of the five samples of every map (the two parabolas share the centre).
    """
    k = np.arange(len(z))[:, None, None]
    s = z[k, a[:, None, None] + _PARABOLA_ROWS, b[:, None, None] + _PARABOLA_COLS]  # (K, 3, 2)
    d = _parabola_vertex(s[:, 0], s[:, 1], s[:, 2])
    return d[:, 0], d[:, 1]


@dataclass(frozen=True)
class _TemplateSet:
    """Zero-mean, unit-norm templates (T, N) on a common mask, factorised through their span.

    ``basis`` (N, r + 1): an orthonormal basis of the templates' span (r of
    them) and a column of ones; ``coef`` (r + 1, T): the templates in it, and
    a zero row for the ones column (the product then reads the projections
    as they are, contiguous); ``coef_t`` its transpose, C-contiguous (for
    :meth:`zncc_best`); ``pix`` (N, 2) the mask's pixels (row, col). The bank
    is 48 templates of 3 sizes x 4 rotations x 4 looks, but a look is a
    linear mix of the same three region images (ground, head, recess), so
    after the means are removed it lies in 15 dimensions: each patch is
    projected once on those and its sum comes with them (``sum p`` from the
    ones column), then the 48 scores are a small product. Same scores as
    matching every template, to float rounding.
    """

    basis: np.ndarray
    coef: np.ndarray
    coef_t: np.ndarray
    pix: np.ndarray

    @classmethod
    def of(cls, templates: np.ndarray, pix: np.ndarray) -> _TemplateSet:
        t = _normalise_rows(np.asarray(templates, dtype=np.float64))
        _, sv, vt = np.linalg.svd(t, full_matrices=False)
        r = int(np.sum(sv > 1e-6 * sv[0]))
        basis = vt[:r].T
        coef = np.vstack([(t @ basis).T, np.zeros((1, len(t)))])
        # C-contiguous float32: BLAS reads them as they are (no copy per call).
        return cls(np.ascontiguousarray(np.column_stack([basis, np.ones(len(basis))]), dtype=np.float32),
                   np.ascontiguousarray(coef, dtype=np.float32), np.ascontiguousarray(coef.T, dtype=np.float32), pix)

    def zncc(self, patches: np.ndarray) -> np.ndarray:
        """Zero-mean NCC of 8-bit-valued patches (..., N) with every template: (..., T).

        ``sum((p - mean p) t) = sum(p t)`` for a zero-mean ``t``, so the
        patches need no normalising pass: the product, divided by the
        patches' own spread ``sqrt(sum p^2 - (sum p)^2 / N)`` (sums of 8-bit
        values are exact in float32 below 2^24; the difference is taken in
        double). A patch of integers that is not constant has a squared
        spread of at least ``(N - 1) / N``; a constant one (a saturated
        glare) scores 0, as it has no shape.
        """
        proj = patches @ self.basis
        return (proj @ self.coef) * self._inv_spread(proj[..., -1], patches)[..., None]

    def zncc_best(self, patches: np.ndarray) -> np.ndarray:
        """The best template's score for each patch: :meth:`zncc` ``.max(axis=-1)``, (K, ...).

        The spread is positive, so the maximum is taken on the products
        before it is divided out (the same value: rounding is monotonic),
        and across rows (templates in rows: numpy's maximum along a short
        last axis is ~30x slower). The products run per leading index (K
        small matrices: below OpenBLAS's size for threads, which on a
        single core only contend).
        """
        flat = patches.reshape(len(patches), -1, patches.shape[-1])
        proj = flat @ self.basis
        best = (self.coef_t @ proj.swapaxes(1, 2)).max(axis=1)
        return (best * self._inv_spread(proj[..., -1], flat)).reshape(patches.shape[:-1])

    @staticmethod
    def _inv_spread(s1: np.ndarray, patches: np.ndarray) -> np.ndarray:
        """1 / spread of patches (..., N) with sums ``s1`` (...), float32; 0 for a constant patch (see :meth:`zncc`)."""
        s1 = s1.astype(np.float64)
        var = np.einsum("...i,...i->...", patches, patches).astype(np.float64)
        var -= s1 * s1 * (1.0 / patches.shape[-1])
        # (whole-array operations: a few hundred small patches, so the count of calls is the cost)
        return ((var > 0.5) / np.sqrt(np.maximum(var, 0.5))).astype(np.float32)


def _normalise_rows(a: np.ndarray) -> np.ndarray:
    a = a - a.mean(axis=-1, keepdims=True)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.maximum(n, 1e-6)


def _ray_midpoints(c1: np.ndarray, p1: np.ndarray, c2: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Midpoints (N, 3) of the closest points of rays ``c1 -> p1`` and ``c2 -> p2`` (p: (N, 3), c: (3,)).

    The stereo pair's triangulation from two rays we already have in
    ``base``: each strip position is a plane point on its camera's ray
    (:meth:`StripWarp.locate`), so no lens inversion is needed. For exact
    matches it is the same point as the DLT of the rectified pixels.
    """
    d1, d2 = p1 - c1, p2 - c2
    w0 = c1 - c2
    a = np.einsum("ij,ij->i", d1, d1)
    b = np.einsum("ij,ij->i", d1, d2)
    c = np.einsum("ij,ij->i", d2, d2)
    d = d1 @ w0
    e = d2 @ w0
    # The two cameras' rays are never parallel (the baseline is across them): no division guard.
    inv = 1.0 / (a * c - b * b)
    s = (b * e - c * d) * inv
    t = (a * e - b * d) * inv
    return 0.5 * (c1 + s[:, None] * d1 + c2 + t[:, None] * d2)


def _window_index(win: int, pix_rc: np.ndarray, reach: int) -> np.ndarray:
    """Flat indices (P, N) into a ``win`` x ``win`` window of N template pixels at each of the (2 reach + 1)^2 offsets.

    ``pix_rc`` (N, 2) are the template pixels' (row, col); offset ``(a, b)``
    (row-major, ``P = (2 reach + 1)^2``) puts the template's corner at
    window pixel ``(a, b)``.
    """
    g = np.arange(2 * reach + 1)
    pos = np.column_stack([np.repeat(g, len(g)), np.tile(g, len(g))])
    return (pos[:, None, 0] + pix_rc[None, :, 0]) * win + pos[:, None, 1] + pix_rc[None, :, 1]


def _patches(S: np.ndarray, rows: np.ndarray, cols: np.ndarray, size: int, index: np.ndarray) -> np.ndarray:
    """Template patches around points of an image: (K, P, N) from the ``size``-square windows centred there.

    The windows (K, size^2) are cut first (one ``take`` of the flat image at
    the windows' offsets, a copy of K small squares), then ``index`` (P, N)
    from :func:`_window_index` picks every patch of every window in one
    ``take``. The windows must lie inside ``S``.
    """
    return np.take(_windows(S, rows, cols, size), index, axis=1)


def _windows(S: np.ndarray, rows: np.ndarray, cols: np.ndarray, size: int) -> np.ndarray:
    """The ``size``-square windows (K, size^2) of an image centred at integer points (K,): one ``take``; inside ``S``."""
    h, w = size // 2, S.shape[1]
    g = np.arange(size)
    return np.take(S, ((rows - h) * w + (cols - h))[:, None] + (g[:, None] * w + g[None, :]).ravel())


def _nms(cands: list[tuple[float, float, float, int, bool]], min_d: float) -> list[tuple[float, float, float, int, bool]]:
    """Non-maximum suppression of candidates ``(row, col, score, template, predicted)``: one per ``min_d`` px.

    Strongest first. A suppressed candidate that a track predicted makes the
    one kept in its place predicted too: else a plain seed on the same head
    (equal or higher score) would hold it to the unpredicted threshold.
    """
    kept: list[tuple[float, float, float, int, bool]] = []
    d2 = min_d * min_d
    for c in sorted(cands, key=lambda c: -c[2]):
        near = [i for i, q in enumerate(kept) if (c[0] - q[0]) ** 2 + (c[1] - q[1]) ** 2 < d2]
        if not near:
            kept.append(c)
        elif c[4]:
            q = kept[near[0]]
            kept[near[0]] = (q[0], q[1], q[2], q[3], True)
    return kept


class _StageClock:
    """Seconds spent in each stage of one :meth:`ScrewDetector.detect` call (``stages``, in order)."""

    def __init__(self, t0: float) -> None:
        self.t = t0
        self.stages: dict[str, float] = {}

    def __call__(self, name: str) -> None:
        t = time.perf_counter()
        self.stages[name] = t - self.t
        self.t = t


#: Pass maps a detector keeps (one per member line, camera and image size):
#: a pass's left and right cameras, with room for a second member.
_MAX_PASS_STRIPS = 4


@dataclass
class _PassStrips:
    """The strip maps of a pass (one member, one camera, one pose relative to the member), made once.

    Attributes
    ----------
    key : tuple
        Member line, cameras and image size they were made for.
    left : StripWarp
        The left strip as made (the frames' warps are :meth:`StripWarp.shifted` copies).
    ok : ndarray (rows, cols) bool
        Where a seed may lie: a head centre within the member (plus the
        lateral margin), its template window inside the image; ``ok2`` the
        same at half resolution.
    inside : ndarray (rows, cols) bool
        Where a template window centred there lies inside the image (and
        the bank's search around it inside the strip array): the bank scores
        only those places; ``rim`` where some of its places are not.
    right : StripWarp or None
        The right camera's strip on the same grid, ``right_margin`` px wider
        on every side; ``right_bad`` its summed-area table of pixels outside
        the right image (for the check windows).
    """

    key: tuple
    left: StripWarp
    ok: np.ndarray
    ok2: np.ndarray
    inside: np.ndarray
    rim: np.ndarray
    right: StripWarp | None = None
    right_margin: int = 0
    right_bad: np.ndarray | None = None


@dataclass(frozen=True)
class _Templates:
    """What a detector matches with, for one strip resolution and head size (see :func:`_templates`)."""

    bank: tuple
    tsize: int
    kinds: tuple
    bank_set: _TemplateSet
    cross_set: _TemplateSet
    seed_tpls: tuple
    r_px: float
    cross_sparse: _TemplateSet


@functools.lru_cache(maxsize=8)
def _templates(res_m: float, head_diameter_m: float) -> _Templates:
    """The bank, the cross set and the seed templates, made once per (resolution, head size).

    Rendering them is ~30 ms, as long as ten frames of detection; every pass
    makes a detector, so they are shared (read-only) between detectors.
    """
    from .template import render_head

    bank = template_bank(res_m)
    tsize = bank[0].image.shape[0]
    kinds = [t.kind for t in bank]
    r_px = head_diameter_m / 2 / res_m
    yy, xx = np.mgrid[0:tsize, 0:tsize]
    rad = np.hypot(xx - (tsize - 1) / 2.0, yy - (tsize - 1) / 2.0).ravel()

    def on_mask(keep: np.ndarray, templates: list) -> _TemplateSet:
        """The templates' pixels where ``keep`` (tsize^2,) is True, as one set."""
        idx = np.flatnonzero(keep)
        return _TemplateSet.of(np.stack([t.image.ravel()[idx] for t in templates]),
                               np.column_stack([yy.ravel()[idx], xx.ravel()[idx]]))

    # One mask for the whole bank (1.25 nominal head radii): one gather of
    # the image patches and one matrix product score every template.
    bank_set = on_mask(rad <= 1.25 * r_px, bank)
    # For the right image: the cross alone, inside the head (0.9 radii). The
    # cross lies on the head's face; the dark crescent a lamp casts beside a
    # head lies on the member face 9.5 mm behind it, and matched together
    # with the head it pulls the triangulated point up to the face.
    glare = [t for t in bank if t.kind == "glare"]
    cross_set = on_mask(rad <= 0.9 * r_px, glare)
    # The same on a checkerboard for the cross search's coarse stage (it only
    # picks where the fine stage looks).
    cross_sparse = on_mask((rad <= 0.9 * r_px) & ((yy + xx) % 2 == 0).ravel(), glare)
    # Two seed templates: a bright head on a dark ground, and a head lost in
    # glare where only the cross is left (a dark blob); each the cross
    # averaged over its rotations.
    # (Half resolution: the seed search runs on the strip downsampled by 2.)
    r2 = r_px / 2
    size = int(np.ceil(2 * r2 * 1.3)) | 1
    rots = np.linspace(0, np.pi / 2, 6, endpoint=False)
    seed_tpls = [
        np.mean([render_head(size, 2 * r2, cross_angle_rad=a, recess=0.15, cross_width=0.22)
                 for a in rots], axis=0).astype(np.float32),
        np.mean([render_head(size, 2 * r2, cross_angle_rad=a, background=1.0, recess=0.15, cross_width=0.22)
                 for a in rots], axis=0).astype(np.float32),
    ]
    for t in bank:
        t.image.flags.writeable = False
    for t in seed_tpls:
        t.flags.writeable = False
    return _Templates(tuple(bank), tsize, tuple(kinds), bank_set, cross_set, tuple(seed_tpls), r_px, cross_sparse)


class ScrewDetector:
    """Our detector (see the module docstring).

    Parameters
    ----------
    res_m : float
        Strip resolution, metres per pixel (0.6 mm: native at 290 mm for f = 490 px).
    head_diameter_m : float
        Nominal head diameter; it tunes the seed filter.
    threshold : float
        NCC (zero-mean) a candidate needs in the left image.
    predicted_threshold : float
        Lower NCC accepted at a position predicted from earlier frames.
    right_threshold : float
        NCC needed at the matching place in the right image.
    mono_threshold, mono_predicted_threshold : float
        NCC a candidate needs when the right image cannot check it (the
        screw is outside the right view, or there is no right image): on the
        simulator's passes the stereo check removes nearly every false match
        of the face's texture, so without it only strong matches are kept.
        Such a candidate enters the map only if the fusion's motion-parallax
        check puts it on the head plane; with that check 0.72 -> 0.68 (0.7
        -> 0.66 predicted) brought the pass-start heads matched at 0.71 in
        the first images into the map (30/m recall 0.988 -> 1.0 on the
        simulator's 21 passes of scenes default, 1-6, no false screw;
        chosen on those passes, checked on scenes 7-9).
    height_gate_m : float
        Largest distance of a triangulated candidate from the head plane
        (once the pass has measured the plane).
    initial_height_gate_m : float
        The same around the nominal plane, before the pass has measured it:
        wide enough for a few mm of locator height error, short of the
        member face 9.5 mm above the heads: the face's texture is a real 3D
        pattern, confirmed by the right image at the face's height (a 9 mm
        gate let it in and the measured plane then locked onto the face).
        The locator's height error reaches 7.7 mm on the simulator's scenes
        (scene 4, afternoon: with a 6 mm gate no head was confirmed and the
        pass mapped nothing), so 8.5 mm; the face's texture may then come in
        before the plane is measured, and
        :meth:`ScrewTracker.running_plane_offset` tells the levels apart
        (the heads are the lower of two levels 9.5 mm apart; a level that
        may be the face is not passed here, :meth:`ScrewTracker.gate_plane_offset`). Once the plane
        is measured the gate stops halfway toward the face
        (``board_thickness_m / 2`` above its centre).
    lateral_margin_m : float
        Screws are searched up to half the member width plus this across it
        (room for the locator's lateral error).
    max_seeds : int
        Plain seeds per frame (the strongest; the predicted positions come on
        top). The seed response ranks heads poorly against the face's
        texture (heads are found by seeds down to rank 39 of 40), so the cap
        trades time for the heads a frame alone would find; the fusion sees
        each head in several frames. On the 60 captured fig7 passes (scenes
        1-9 and default, three lightings, 10 and 30/m) the maps were the same
        with 25, 30 and 40 (recall, precision; error medians within 0.005 mm),
        and with 20 two 10/m morning passes lost a screw each: 30, for a
        margin (the bank costs ~8 us a seed).
    seed_threshold : float
        |NCC| a seed needs with the rotation-free seed template.
    use_right : bool
        Confirm candidates in the right image when it is given.
    reuse_tol_px : float
        Largest reprojection difference, raw px, at which a frame reuses the
        pass's strip maps (:meth:`StripWarp.shifted`) instead of making new
        ones. Positions do not depend on it (:meth:`StripWarp.locate` puts
        each candidate on the ray of the pixel it was sampled from); it bounds
        how far the resampled strip may be from the exact head-plane image,
        which moves the heads' pixel phase (the subpixel peak's bias changes
        by at most ~0.6 of it) and the right-image search (+-1 px slack).
        0.3 px (0.2 mm across the member at 0.3 m): the closed loop's servo
        error (1e-4 rad per joint) moves the view 0.07 px median, 0.13 px p90
        from the pass's first pose on the simulator's passes (0.04-0.30 px on
        the benchmark's flown pass); at 0.1 px a third of the simulator's
        frames made new maps (+2.3 ms each), and fig7 on scenes 1-6 at 10 and
        30/m gave the same recall and precision with 0.3 px, error medians
        and p95 within 0.04 mm either way.
    right_reuse_tol_px : float
        The same for the right image's strip map. It only places the check's
        search windows: the matched positions come through the map as it is
        (:meth:`StripWarp.locate`), and a deviation moves a head within the
        +-1 px across and the epipolar search. Its strip is wider than the
        left one and its nodes reach the image's corners, where the servo
        error moves them more (0.09-0.37 px on the benchmark's flown pass):
        at 0.3 px its map was remade in 7 of 19 frames there, at 0.6 px in
        0-3 of the three flown passes' 19, with the same or smaller stereo
        errors (view median 0.34-0.38 mm, map 0.02-0.10 mm against the
        truth); the simulator's recorded fig7 passes never reach 0.3 px.

    Notes
    -----
    The detector keeps the strip maps of its pass (:class:`_PassStrips`), one
    set per camera (the fusion's sweeps detect in the right images alone
    between left frames): one detector per pass makes them once per pass and
    camera, plus where a frame's pose is past ``reuse_tol_px``.
    """

    def __init__(
        self,
        res_m: float = 0.0006,
        head_diameter_m: float = 0.008,
        threshold: float = THRESHOLD,
        predicted_threshold: float = 0.45,
        right_threshold: float = 0.5,
        height_gate_m: float = 0.005,
        initial_height_gate_m: float = INITIAL_HEIGHT_GATE_M,
        lateral_margin_m: float = 0.004,
        mono_threshold: float = 0.68,
        mono_predicted_threshold: float = 0.66,
        max_seeds: int = 30,
        seed_threshold: float = 0.4,
        use_right: bool = True,
        board_thickness_m: float = BOARD_THICKNESS_M,
        reuse_tol_px: float = 0.3,
        right_reuse_tol_px: float = 0.6,
    ) -> None:
        self.res_m = float(res_m)
        self.head_diameter_m = float(head_diameter_m)
        self.threshold = float(threshold)
        self.predicted_threshold = float(predicted_threshold)
        self.right_threshold = float(right_threshold)
        self.mono_threshold = float(mono_threshold)
        self.mono_predicted_threshold = float(mono_predicted_threshold)
        self.height_gate_m = float(height_gate_m)
        self.initial_height_gate_m = float(initial_height_gate_m)
        self.lateral_margin_m = float(lateral_margin_m)
        self.max_seeds = int(max_seeds)
        self.use_right = bool(use_right)
        self.seed_threshold = seed_threshold
        self.reuse_tol_px = float(reuse_tol_px)
        self.right_reuse_tol_px = float(right_reuse_tol_px)
        # Cross refinement: +-5 px (3 mm) and a clear cross (NCC >= 0.6).
        self.cross_search_px = 5
        self.cross_threshold = 0.6
        self.board_thickness_m = float(board_thickness_m)
        tpl = _templates(self.res_m, self.head_diameter_m)
        self.bank, self.tsize, self.kinds = tpl.bank, tpl.tsize, tpl.kinds
        self._bank, self._cross, self._seed_tpls = tpl.bank_set, tpl.cross_set, tpl.seed_tpls
        r_px = tpl.r_px
        self.nms_px = int(round(r_px))
        self._nms_kernel = np.ones((self.nms_px + 1 | 1,) * 2, np.uint8)
        # The pass maps per camera: the fusion's later sweeps detect in the right
        # images (the right camera alone) between left frames of the same pass.
        self._strips: dict[tuple, _PassStrips] = {}
        self._rig_inverse: tuple[np.ndarray, np.ndarray] | None = None
        self._member_hit: tuple[MemberEstimate, tuple, MemberEstimate] | None = None
        self._right_index: tuple | None = None
        # Patch indices in the windows around seeds (+-srch px) and candidates (cross, +-5 px).
        # The bank's search around a seed: +-1 px. A seed is placed to the pixel
        # from the half-resolution response's subpixel peak; from its integer
        # peak (2i + 1) the bank's best fell 2 px away for 14 % of the heads and
        # needed +-2 px (25 places for 9). On the 60 replayed fig7 passes (scenes
        # 1-9 and default, three lightings, 10 and 30/m) the maps came out the
        # same (recall, precision; error medians within 0.01 mm), the images'
        # hits up 0.5 %, their false alarms down 3 %; the bank's stage 0.40 ->
        # 0.23 ms.
        # (The bank's subpixel step, _BANK_PARABOLA, reads this 3 x 3.)
        self._srch = 1
        self._bank_index = _window_index(self.tsize + 2 * self._srch, self._bank.pix, self._srch)
        # The cross search's places (see _centre_on_cross): every 2 px of the +-5 px
        # square, then a 5 x 5 square of it (its corner added per candidate).
        size = self.tsize + 2 * self.cross_search_px
        self._cross_steps = np.arange(1, 2 * self.cross_search_px, 2)
        pos = np.array([(a, b) for a in self._cross_steps for b in self._cross_steps])
        self._cross_sparse = tpl.cross_sparse
        self._cross_coarse = (pos[:, None, 0] + self._cross_sparse.pix[None, :, 0]) * size + pos[:, None, 1] \
            + self._cross_sparse.pix[None, :, 1]
        self._cross_fine = _window_index(size, self._cross.pix, 2)
        # The seed templates, zero-mean and unit-norm, for one shared normalisation (see _seed_response).
        self._seed_unit = [((t - t.mean()) / np.linalg.norm(t - t.mean())).astype(np.float32) for t in self._seed_tpls]
        #: Strip maps made (new passes, or poses too far from the pass's) since construction.
        self.maps_made = 0
        #: Seconds per stage of the last :meth:`detect`: maps, warp, seeds, bank (with the first NMS), cross (with the
        #: second), locate (positions), right, output.
        self.last_stages: dict[str, float] = {}

    # -- one frame -------------------------------------------------------
    def strip_for(self, member: object, T_base_camera: np.ndarray, camera: object,
                  image_size: tuple[int, int]) -> StripWarp | None:
        """A new strip warp of the grid this detector works on, for a frame."""
        m = MemberEstimate.from_any(member)
        half = m.width_m / 2 + self.lateral_margin_m + (self.tsize // 2 + 3) * self.res_m
        return strip_warp(m, T_base_camera, camera, image_size, res_m=self.res_m, half_width_m=half,
                          board_thickness_m=self.board_thickness_m)

    def _pass_strips(self, m: MemberEstimate, T: np.ndarray, camera: object,
                     image_size: tuple[int, int]) -> tuple[_PassStrips | None, StripWarp | None]:
        """The pass's maps and this frame's left warp: reused when the pose allows, else made anew."""
        import cv2

        key = (tuple(m.point), tuple(m.direction), m.width_m, id(camera), tuple(image_size))
        ps = self._strips.get(key)
        if ps is not None and ps.left.camera is camera:
            w = ps.left.shifted(T, self.reuse_tol_px)
            if w is not None:
                return ps, w
        self._strips.pop(key, None)
        if len(self._strips) >= _MAX_PASS_STRIPS:
            self._strips.clear()
        w = self.strip_for(m, T, camera, image_size)
        self.maps_made += 1
        if w is None:
            return None, None
        n, half, srch = self.tsize, self.tsize // 2, self._srch
        rows, cols = w.shape
        # Where a head centre may lie: within the member (+ margin) across it, and
        # where its template window lies inside the image (the grid keeps its rows
        # on the member along the pass: fixed per pass). Not the window plus the
        # bank's +-srch search around a seed: that cut one strip column (0.4-0.6 px
        # at the image's ends) off where a whole head is in view, and a pass-start
        # head there, whole in the image, was never searched (scene 11 at night,
        # 30/m: frame 1, u = 7.20 px against the search's 7.38). The search's
        # places whose window leaves the image are not scored (``inside``).
        inside = cv2.erode(w.valid.astype(np.uint8), np.ones((n, n), np.uint8)).astype(bool)
        # (and the search's windows inside the strip array: _patches cuts them there)
        inside[:, : half + srch] = False
        inside[:, cols - half - srch:] = False
        inside[: half + srch] = False
        inside[rows - half - srch:] = False
        ok = inside.copy()
        # The seeds whose whole search fits in the image need no check (nearly all).
        rim = inside & ~cv2.erode(w.valid.astype(np.uint8), np.ones((n + 2 * srch,) * 2, np.uint8)).astype(bool)
        t_max = m.width_m / 2 + self.lateral_margin_m
        ok[: max(int(np.floor((-t_max - w.t0) / w.res)), half + srch)] = False
        ok[min(int(np.ceil((t_max - w.t0) / w.res)), rows - 1 - half - srch) + 1:] = False
        ok2 = cv2.resize(ok.astype(np.uint8), (cols // 2, rows // 2), interpolation=cv2.INTER_NEAREST).astype(bool)
        # (Already so: a seed's subpixel step reads the 3 x 3 around its peak.)
        ok2[[0, -1]] = False
        ok2[:, [0, -1]] = False
        ps = self._strips[key] = _PassStrips(key, w, ok, ok2, inside, rim)
        return ps, w

    def _right_strip(self, ps: _PassStrips, warp: StripWarp, T_base_right: np.ndarray, cam_r: object,
                     margin: int) -> StripWarp | None:
        """This frame's right strip (the left grid, ``ps.right_margin`` px wider), made once per pass."""
        import cv2

        if ps.right is None or ps.right_margin < margin or ps.right.camera is not cam_r:
            # 8 px of headroom: the search reach grows once the pass has measured
            # its head plane (8.5 mm gate around the nominal plane -> 5 mm around
            # a plane up to 10 mm off), without new maps.
            r = warp.for_camera(T_base_right, cam_r, margin + 8)
            self.maps_made += 1
            if r is None:
                return None
            ps.right, ps.right_margin = r, margin + 8
            ps.right_bad = cv2.integral((~r.valid).view(np.uint8))
            return r
        # Moved with the left strip (the rig is rigid): the same grid, the same pixels.
        r = ps.right.shifted(T_base_right, self.right_reuse_tol_px, s0=warp.s0 - ps.right_margin * warp.res)
        if r is None:
            ps.right = None
            return self._right_strip(ps, warp, T_base_right, cam_r, margin)
        return r

    def detect(
        self,
        gray: np.ndarray,
        camera: object,
        T_base_camera: np.ndarray,
        member: object,
        *,
        right_gray: np.ndarray | None = None,
        rig: object | None = None,
        predicted_base: np.ndarray | None = None,
        plane_offset_m: float | None = None,
        index: int = -1,
    ) -> FrameDetections:
        """Detect the screws of one frame.

        Parameters
        ----------
        gray : ndarray (H, W) uint8
            Raw left image.
        camera : PinholeCamera
            Raw left camera.
        T_base_camera : ndarray (4, 4)
            Left camera pose in ``base``.
        member : member-like
            The member's line.
        right_gray : ndarray (H, W) uint8, optional
            Raw right image; with ``rig`` it enables the stereo check.
        rig : StereoRig, optional
            ``right`` camera and ``T_right_left``.
        predicted_base : ndarray (P, 3), optional
            Screws already mapped (earlier frames), ``base``: searched here
            with the lower ``predicted_threshold``.
        plane_offset_m : float, optional
            Height of the real head plane above the nominal one, measured by
            stereo earlier in the pass (:meth:`ScrewTracker.running_plane_offset`):
            the stereo gate is centred there; without it the gate is
            ``initial_height_gate_m`` around the nominal plane (the locator's
            height error is not known yet).
        """
        t_start = time.perf_counter()
        clock = _StageClock(t_start)
        out = self._detect(gray, camera, T_base_camera, member, right_gray, rig, predicted_base, plane_offset_m,
                           index, clock)
        out.seconds = time.perf_counter() - t_start
        self.last_stages = clock.stages
        return out

    def _detect(self, gray, camera, T_base_camera, member, right_gray, rig, predicted_base, plane_offset_m,
                index, clock: _StageClock) -> FrameDetections:
        """:meth:`detect` without its timing (``clock`` marks the stages)."""
        import cv2

        m = self._member(member)
        T = np.asarray(T_base_camera, dtype=float)
        h_img, w_img = gray.shape[:2]
        out = FrameDetections(index, "ours")
        ps, warp = self._pass_strips(m, T, camera, (w_img, h_img))
        clock("maps")
        if warp is None:
            return out
        S = warp.warp(gray)
        clock("warp")
        rows, cols = S.shape
        n = self.tsize
        srch = self._srch  # NCC neighbourhood around a seed: +-1 px
        okc, ok2 = ps.ok, ps.ok2
        if not okc.any():
            return out
        # Seeds: local maxima (non-maximum suppression) of |NCC| with one
        # rotation-free head template, both polarities (zinc and phosphate heads).
        # At half resolution (a quarter of the pixels): the bank below places
        # each seed to the pixel, +-srch around it.
        h2, w2 = rows // 2, cols // 2
        dog = self._seed_response(cv2.resize(S[: 2 * h2, : 2 * w2], (w2, h2), interpolation=cv2.INTER_AREA))
        peak = (dog >= cv2.dilate(dog, self._nms_kernel)) & ok2 & (dog >= self.seed_threshold)
        pr, pc = np.divmod(np.flatnonzero(peak), peak.shape[1])  # (1-D nonzero: ~7x faster than 2-D here)
        order = np.argsort(-dog[pr, pc])[: self.max_seeds]
        pr, pc = pr[order], pc[order]
        # Each seed at its full-resolution pixel: the half-resolution peak to the
        # subpixel (a separable parabola; half-resolution pixel i is the mean of
        # rows 2i and 2i + 1, centred at 2i + 0.5), then rounded. The bank then
        # searches +-1 px around it (see _srch).
        # (A peak lies inside ok2, whose border is False: its 3 x 3 is inside dog.)
        d = dog.ravel()[(pr * w2 + pc)[:, None, None] + np.array([[-w2, -1], [0, 0], [w2, 1]])]  # (K, 3, 2)
        d = _parabola_vertex(d[:, 0], d[:, 1], d[:, 2])
        pr = _clamp(np.rint(2.0 * (pr + d[:, 0]) + 0.5).astype(int), 0, rows - 1)
        pc = _clamp(np.rint(2.0 * (pc + d[:, 1]) + 0.5).astype(int), 0, cols - 1)
        keep = okc[pr, pc]
        sr, sc, spred = pr[keep], pc[keep], np.zeros(int(keep.sum()), dtype=bool)
        if predicted_base is not None and len(predicted_base):
            # Strip (col, row) of each: along and across the member from the grid's origin.
            st = (np.asarray(predicted_base, dtype=float).reshape(-1, 3) - warp.origin) @ warp.R_base_member[:, :2]
            pcol, prow = np.rint((st - (warp.s0, warp.t0)) * (1.0 / warp.res)).astype(int).T
            inside = (prow >= 0) & (prow < rows) & (pcol >= 0) & (pcol < cols)
            inside[inside] = okc[prow[inside], pcol[inside]]
            prow, pcol = prow[inside], pcol[inside]
            # A plain seed within 1 px of a prediction searches the same head (its
            # +-srch square nearly the same): it takes the prediction's lower threshold
            # and the prediction adds no seed.
            if len(sr) and len(prow):
                near = (np.abs(sr[:, None] - prow[None]) <= 1) & (np.abs(sc[:, None] - pcol[None]) <= 1)
                spred = near.any(axis=1)
                new = ~near.any(axis=0)
                prow, pcol = prow[new], pcol[new]
            sr = np.concatenate([sr, prow])
            sc = np.concatenate([sc, pcol])
            spred = np.concatenate([spred, np.ones(len(prow), dtype=bool)])
        clock("seeds")
        if not len(sr):
            return out
        # NCC of the bank on a (2 srch + 1)^2 neighbourhood of each seed: one
        # gather of every patch, one matrix product for every template.
        ncc = self._bank.zncc(_patches(S, sr, sc, n + 2 * srch, self._bank_index))
        # A seed at the image's end: the places of its search whose window leaves
        # the image read the warp's replicated border, not the image: not scored
        # (the subpixel step then leans away from them; the cross search re-places it).
        e = np.flatnonzero(ps.rim[sr, sc])
        if len(e):
            out_ = ~ps.inside[sr[e, None] + _BANK_PLACES[:, 0], sc[e, None] + _BANK_PLACES[:, 1]]  # (E, P)
            sub = ncc[e]
            sub[out_] = -1.0
            ncc[e] = sub
        i = np.arange(len(sr))
        per_t = ncc.max(axis=1)  # (K, T): each template's best over the neighbourhood
        best_t = per_t.argmax(axis=1)
        score = per_t[i, best_t]
        acc = score >= np.where(spred, self.predicted_threshold, self.threshold)
        # Subpixel: the separable parabola through the 3 x 3's centre row and
        # column (each seed's best template). A best place on the square's edge
        # moves the candidate at most 0.5 px; the cross search re-places it.
        d = ncc[i[:, None, None], _BANK_PARABOLA, best_t[:, None, None]]  # (K, 3, 2)
        d = _parabola_vertex(d[:, 0], d[:, 1], d[:, 2])
        cr = (sr + d[:, 0])[acc]
        cc = (sc + d[:, 1])[acc]
        # As Python numbers: the NMS is a short Python loop, ~5x slower on numpy scalars.
        cands = list(zip(cr.tolist(), cc.tolist(), score[acc].tolist(), best_t[acc].tolist(), spred[acc].tolist()))
        min_d = self.head_diameter_m / self.res_m * 0.75
        # One per head before the cross search (a head's plain and predicted seeds, and
        # seeds +-2 px apart, find it alike), and again after it (two candidates the
        # cross moved onto one head).
        kept = _nms(cands, min_d)
        clock("bank")
        # Centre on the cross: a lamp's dark crescent beside a head can pull the
        # whole-head match a few mm aside (dark phosphate heads).
        if kept:
            kr, kc = self._centre_on_cross(S, np.array([c[0] for c in kept]), np.array([c[1] for c in kept]))
            kept = _nms([(r_, c_) + q[2:] for r_, c_, q in zip(kr.tolist(), kc.tolist(), kept)], min_d)
        clock("cross")
        if not kept:
            out.max_corr = float(np.max(ncc)) if ncc.size else float("nan")
            return out
        kr = np.array([c[0] for c in kept], dtype=float)
        kc = np.array([c[1] for c in kept], dtype=float)
        uv, p_plane = warp.locate(kr, kc)
        clock("locate")
        stereo_ok = np.zeros(len(kept), dtype=bool)
        right_scores: list[float | None] = [None] * len(kept)
        p_st = np.full_like(p_plane, np.nan)
        p_rt = np.full_like(p_plane, np.nan)
        seen_right = np.zeros(len(kept), dtype=bool)
        c_right = None  # the right camera's centre, base
        if self.use_right and right_gray is not None and rig is not None:
            T_base_right = T @ self._T_left_right(rig)
            c_right = T_base_right[:3, 3].copy()
            # The gate: around the head plane measured so far in the pass, or
            # wider around the nominal plane until it is measured.
            centre = 0.0 if plane_offset_m is None else float(plane_offset_m)
            gate = self.initial_height_gate_m if plane_offset_m is None else self.height_gate_m
            reach = abs(centre) + gate
            rs = math.ceil(reach * 1.5 * rig.baseline_m / max(self._depth(warp), 0.05) / warp.res) + 2
            # Baseline direction in the plane, in strip (row, col) units (Python
            # floats: a few scalars, where numpy's per-call cost is the whole cost).
            b_col, b_row = (warp.R_base_member[:, :2].T @ (T_base_right[:3, 3] - T[:3, 3])).tolist()
            b_len = max(math.hypot(b_col, b_row), 1e-9)
            epi = (b_row / b_len, b_col / b_len)
            # Margin: the check's neighbourhood (half + rs + 3 around a candidate,
            # which lies at least half a template inside the strip).
            rwarp = self._right_strip(ps, warp, T_base_right, rig.right, rs + 3)
            if rwarp is not None:
                p_r, rsc, vis = self._match_right(right_gray, rwarp, ps, kr, kc, rs, epi)
                seen_right = vis
                right_scores = [float(x) if v else None for x, v in zip(rsc.tolist(), vis.tolist())]
                good = vis & (rsc >= self.right_threshold)
                if good.any():
                    p_b = _ray_midpoints(T[:3, 3], p_plane[good], T_base_right[:3, 3], p_r[good])
                    height = (p_b - warp.origin) @ warp.R_base_member[:, 2]
                    # Once the head plane is measured, the face lies board_thickness_m
                    # above it: the gate stops halfway toward the face.
                    dh = height - centre
                    top = gate if plane_offset_m is None else min(gate, 0.5 * self.board_thickness_m)
                    on_plane = (dh >= -gate) & (dh <= top)
                    idx = np.flatnonzero(good)
                    stereo_ok[idx[on_plane]] = True
                    p_st[idx[on_plane]] = p_b[on_plane]
                    p_rt[idx[on_plane]] = p_r[good][on_plane]
        clock("right")
        for j, (r, c, score_j, ti, pred) in enumerate(kept):
            score_j, ti, pred = float(score_j), int(ti), bool(pred)
            # Seen in the right image but not confirmed there: not a head on the plane.
            # Not seen there (or no right image): only a strong match is kept.
            mono_thr = self.mono_predicted_threshold if pred else self.mono_threshold
            if (seen_right[j] and not stereo_ok[j]) or (not seen_right[j] and score_j < mono_thr):
                out.outside.append(Candidate(float(uv[j, 0]), float(uv[j, 1]), score_j, False, p_plane[j], False,
                                             right_scores[j], self.kinds[ti], pred))
                continue
            out.candidates.append(Candidate(float(uv[j, 0]), float(uv[j, 1]), score_j, True, p_plane[j],
                                            bool(stereo_ok[j]), right_scores[j], self.kinds[ti], pred,
                                            p_st[j] if stereo_ok[j] else None,
                                            (c_right, p_rt[j]) if stereo_ok[j] else None))
        out.max_corr = max((c.score for c in out.candidates), default=float("nan"))
        clock("output")
        return out

    def _member(self, member: object) -> MemberEstimate:
        """``MemberEstimate.from_any(member)``, kept while the same estimate comes back unchanged (every frame of a pass)."""
        if not isinstance(member, MemberEstimate):
            return MemberEstimate.from_any(member)
        values = (tuple(member.point), tuple(member.direction), member.width_m)
        hit = self._member_hit
        if hit is None or hit[0] is not member or hit[1] != values:
            hit = self._member_hit = (member, values, MemberEstimate.from_any(member))
        return hit[2]

    def _T_left_right(self, rig: object) -> np.ndarray:
        """``inv(rig.T_right_left)`` (4, 4), computed once per rig calibration."""
        T_rl = np.asarray(rig.T_right_left, dtype=float)
        hit = self._rig_inverse
        if hit is None or not np.array_equal(hit[0], T_rl):
            hit = self._rig_inverse = (T_rl.copy(), invert_transform(T_rl))
        return hit[1]

    def _seed_response(self, S2: np.ndarray) -> np.ndarray:
        """|NCC| (zero-mean, ``TM_CCOEFF_NORMED``) of the two seed templates on the half-resolution strip, the max.

        Returned at each template's centre pixel (an (h, w) image, 0 where
        the template does not fit). The two correlations share one
        normalisation, the windows' spread from two box sums (accumulated
        in double by OpenCV); each correlation is one ``filter2D`` with the
        zero-mean, unit-norm template (the window's mean drops out, as in
        ``TM_CCOEFF_NORMED``). A window with no spread (Sum (p - mean)^2 <= 1,
        flat to a tenth of a grey level) scores 0, as in OpenCV.
        """
        import cv2

        n = self._seed_unit[0].shape[0]
        h = n // 2
        core = (slice(h, S2.shape[0] - h), slice(h, S2.shape[1] - h))
        s1 = cv2.boxFilter(S2, cv2.CV_32F, (n, n), normalize=False)[core]
        s2 = cv2.sqrBoxFilter(S2, cv2.CV_32F, (n, n), normalize=False)[core]
        var = s2 - s1 * s1 * (1.0 / (n * n))
        inv = (var > 1.0) / np.sqrt(np.maximum(var, 1.0))
        resp = np.zeros_like(S2)
        r = resp[core]
        np.abs(cv2.filter2D(S2, -1, self._seed_unit[0])[core], out=r)
        for t in self._seed_unit[1:]:
            np.maximum(r, np.abs(cv2.filter2D(S2, -1, t)[core]), out=r)
        r *= inv
        return resp

    def _centre_on_cross(self, S: np.ndarray, r: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Move candidates to the best cross match within +-``self.cross_search_px`` (where the cross is clear).

        ``S`` is the strip image (rows, cols); ``r``, ``c`` (N,) the
        candidates' subpixel strip positions. Those too near the strip's
        border, or without a clear cross, stay where they are.

        Coarse to fine: the cross's score is smooth over a few pixels (a
        13 px head), so the +-5 px square is scored every 2 px (25 places,
        ``_cross_coarse``, on a checkerboard of the cross's pixels:
        ``_cross_sparse``), then pixel by pixel on the 5 x 5 around the best
        of those (``_cross_fine``, kept inside the square, the whole cross):
        50 places for 121. On the 1270 detector calls of fig7's scenes 1-6 (10 and 30/m)
        it found the whole square's best place for 5904 of the 5907
        candidates.
        """
        half, k = self.tsize // 2, self.cross_search_px
        rows, cols = S.shape
        ri, ci = np.rint(r).astype(int), np.rint(c).astype(int)
        ok = (ri - half - k >= 0) & (ci - half - k >= 0) & (ri + half + k < rows) & (ci + half + k < cols)
        if not ok.any():
            return r, c
        size = self.tsize + 2 * k
        win = _windows(S, ri[ok], ci[ok], size)
        n = len(win)
        j = np.arange(n)
        coarse = self._cross_sparse.zncc_best(np.take(win, self._cross_coarse, axis=1))  # (n, 25)
        ac, bc = np.divmod(coarse.argmax(axis=1), len(self._cross_steps))
        # The fine square's corner in the search square (0 .. 2k), kept inside it.
        fr = _clamp(self._cross_steps[ac] - 2, 0, 2 * k - 4)
        fc = _clamp(self._cross_steps[bc] - 2, 0, 2 * k - 4)
        shift = j * size * size + fr * size + fc
        res = self._cross.zncc_best(np.take(win.ravel(), shift[:, None, None] + self._cross_fine)).reshape(n, 5, 5)
        flat = res.reshape(n, -1).argmax(axis=1)
        a, b = np.divmod(flat, 5)
        best = res.reshape(n, -1)[j, flat]
        a1, b1 = _clamp(a, 1, 3), _clamp(b, 1, 3)
        # Subpixel only where both neighbours were scored (inside the fine square).
        inner = (a > 0) & (a < 4) & (b > 0) & (b < 4)
        dy, dx = _peak_offsets(res, a1, b1)
        dy, dx = np.where(inner, dy, 0.0), np.where(inner, dx, 0.0)
        move = best >= self.cross_threshold
        r, c = r.copy(), c.copy()
        sel = np.flatnonzero(ok)[move]
        r[sel] = (ri[ok] - k + fr + a + dy)[move]
        c[sel] = (ci[ok] - k + fc + b + dx)[move]
        return r, c

    @staticmethod
    def _depth(warp: StripWarp) -> float:
        c = warp.T_base_camera[:3, 3]
        return abs(float((c - warp.origin) @ warp.R_base_member[:, 2]))

    def _match_right(self, right_gray: np.ndarray, rwarp: StripWarp, ps: _PassStrips, kr: np.ndarray,
                     kc: np.ndarray, rs: int, epi: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each candidate in the right image, searched along the epipolar direction.

        The right strip (the left strip's grid seen by the right camera,
        ``ps.right_margin`` px wider) is resampled only in a small window
        around each candidate: the pixels the search reads. In the two strips
        a head on the plane sits at the same pixel; a point above or below it
        moves along ``epi`` (the baseline's direction in the plane, (drow,
        dcol)) by ``b dz / (Z - dz)``. The search covers +-``rs`` px along it
        and +-1 px across (calibration and subpixel slack). The cross alone
        scores each place (``_cross``): it is what lies on the head's face
        in every light.

        Returns the base points (N, 3) on the right camera's rays (plane
        points of :meth:`StripWarp.locate`), NCC (N,), and whether the
        search window lay inside the right image (else the candidate is
        unchecked, not rejected).
        """
        half, e = self.tsize // 2, ps.right_margin
        K = len(kr)
        p_r = np.full((K, 3), np.nan)
        scores = np.full(K, -1.0)
        # The places, relative to the candidate's pixel: +-rs steps along epi,
        # three lines across it, each rounded to a pixel (ns, 3); their windows'
        # patch indices are the same for every candidate.
        off_r, off_c, index, (r_min, c_min, h, w) = self._right_places(rs, epi)
        ri, ci = np.rint(kr).astype(int) + e, np.rint(kc).astype(int) + e
        # Checked only where the right image shows the whole neighbourhood of
        # the search, +-(half + rs + 3) px around the candidate.
        R_rows, R_cols = rwarp.shape
        m = half + rs + 3
        t_nb, l_nb = ri - m, ci - m
        vis = (t_nb >= 0) & (l_nb >= 0) & (t_nb + 2 * m + 1 <= R_rows) & (l_nb + 2 * m + 1 <= R_cols)
        sat = ps.right_bad
        ti, li = _clamp(t_nb, 0, R_rows - 2 * m - 1), _clamp(l_nb, 0, R_cols - 2 * m - 1)
        b_, r_ = ti + 2 * m + 1, li + 2 * m + 1
        vis &= (sat[b_, r_] - sat[ti, r_] - sat[b_, li] + sat[ti, li]) == 0
        j = np.flatnonzero(vis)
        if not len(j):
            return p_r, scores, vis
        top, left = ri[j] + (r_min - half), ci[j] + (c_min - half)
        win = rwarp.warp_windows(right_gray, top, left, h, w)
        res = self._cross.zncc_best(np.take(win, (np.arange(len(j)) * (h * w))[:, None, None, None] + index))  # (J, ns, 3)
        ns = res.shape[1]
        res = res.reshape(len(j), -1)
        flat = res.argmax(axis=1)
        a, b = np.divmod(flat, 3)
        q = np.arange(len(j))
        scores[j] = res[q, flat]
        # The parabola along epi through the best place's line (rs >= 2: ns >= 5).
        d = res[q[:, None], (_clamp(a, 1, ns - 2)[:, None] + (-1, 0, 1)) * 3 + b[:, None]]
        dt = np.where((a > 0) & (a < ns - 1), _parabola_vertex(d[:, 0], d[:, 1], d[:, 2]), 0.0)
        # The best place's pixel, then subpixel along the epipolar direction (across
        # it, the nearest of the three lines). The place, not the candidate's subpixel
        # position plus the step: the template sat on the rounded pixel.
        row = ri[j] + off_r[a, b] + dt * epi[0]
        col = ci[j] + off_c[a, b] + dt * epi[1]
        p_r[j] = rwarp.locate(row, col)[1]
        return p_r, scores, vis

    def _right_places(self, rs: int, epi: tuple[float, float]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int, int, int]]:
        """The right search's places and their patch indices, for a reach and epipolar direction (cached).

        Returns the places' row and column offsets from the candidate's
        pixel, (2 rs + 1, 3) ints, the flat indices (2 rs + 1, 3, N) of
        the cross's pixels in the window ``[min offset - half, max offset +
        half]`` around it, and that window's place: the least row and
        column offsets and its height and width. The direction changes little along a pass (the
        rig's baseline in the member frame, moved by the arm's servo error):
        the last places are kept while no rounded offset can change, i.e.
        while the direction has moved less than the unrounded offsets' least
        distance to a rounding boundary (an offset ``step epi + line perp``,
        ``|step| <= rs``, ``|line| <= 1``, moves by at most ``(rs + 1) |d epi|_max``).
        """
        e0, e1 = epi
        hit = self._right_index
        if hit is not None and hit[0] == rs and (rs + 1) * max(abs(e0 - hit[1]), abs(e1 - hit[2])) < hit[3]:
            return hit[4]
        steps = np.arange(-rs, rs + 1, dtype=float)[:, None]
        lines = np.array([-1.0, 0.0, 1.0])[None, :]
        exact_r = steps * e0 - lines * e1  # across: perp = (-epi[1], epi[0])
        exact_c = steps * e1 + lines * e0
        off_r, off_c = np.rint(exact_r).astype(int), np.rint(exact_c).astype(int)
        margin = 0.5 - max(float(np.abs(exact_r - off_r).max()), float(np.abs(exact_c - off_c).max()))
        half = self.tsize // 2
        r_min, c_min = int(off_r.min()), int(off_c.min())
        h = int(off_r.max()) - r_min + 2 * half + 1
        w = int(off_c.max()) - c_min + 2 * half + 1
        pix = self._cross.pix
        index = ((off_r - r_min)[..., None] + pix[:, 0]) * w + (off_c - c_min)[..., None] + pix[:, 1]
        places = (off_r, off_c, index, (r_min, c_min, h, w))
        self._right_index = (rs, e0, e1, margin, places)
        return places
