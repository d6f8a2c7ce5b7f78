"""Our 2D detection and stereo matching of the LGS member (``method="robust"``).

Where the paper's method (:mod:`screwsight.lgs.paper`) takes the Hough
lines of the largest parallel family and the group nearest the image centre,
this one looks for things shaped like a member:

1. long straight edges of the rectified left image (:func:`find_edges`):
   Hough seeds refined to subpixel edge lines (gradient maxima along the
   normal, a parabola through the three samples around each, a
   total-least-squares line with outliers dropped), each with its polarity;
2. pairs of long edges (:func:`find_pairs`) that are parallel, of opposite
   polarity (a face brighter or darker than both its sides), overlapping,
   a plausible width apart, with no other long edge between them;
3. stereo on the band between the two edges (:func:`match_band`): ZNCC of
   the whole band against the right image shifted along the rows (is it a
   surface, at what disparity), then the disparity from the face's inside
   in chunks by Gauss-Newton with gain and offset, without the screw heads
   (found against the face beside them, :func:`_mask_heads`), with an error
   that includes the aperture of edges along the rows; when no pair of the
   Hough edges is a member, partners of the edges near the centre searched
   along their normals (:func:`find_partner_edges`, :func:`find_partner_pairs`);
4. the member-likeness test in the locator: the face's width in metres must
   match an expected width, the lowest candidates win over ones above them,
   and the candidate nearest the image centre among those that pass is the
   member (:mod:`screwsight.lgs.locate`, ``docs/lgs.md``).

Every threshold is a field of :class:`RobustParams` with its reason.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "RobustParams",
    "EdgeLine",
    "BandMatch",
    "find_edges",
    "refine_edge",
    "refine_edges",
    "find_pairs",
    "find_partner_edges",
    "find_partner_pairs",
    "face_boundary",
    "PartnerPairs",
    "match_band",
    "sample_image",
]


@dataclass(frozen=True)
class RobustParams:
    """Thresholds of our method.

    Attributes
    ----------
    blur_sigma_px : float
        Gaussian sigma before gradients: 1 px, against sensor noise; it
        moves no edge (symmetric kernel).
    min_inlier_frac : float
        At least a fifth of a candidate face's stereo points must agree with
        its 3D line within the fit's 4 mm. That is about one standard
        deviation of a face point's depth at 1 m (the face disparities
        scatter by 0.2-0.3 px), so a real face keeps 30-60 % of its points
        (29 % at worst in the Table 1 runs); a band over the slab between
        two unrelated edges, whose points spread over 0.3 m of depth, kept 14 %
        (2 of 14, which alone passed the old 2-point rule: case C, run 5).
    face_blur_sigma_px : float
        Gaussian sigma of the images the face's depth is matched on: 0.5 px.
        The 1 px of the edge stage spreads the rolled strips and bends (their
        shading differs between the two views) and the screw heads' halo over
        a face only 6 px wide at 1 m; measured on the worst case-A runs of
        Table 1, 0.5 px cut the height error from 5.5 to 3.2 mm on average.
    canny_low, canny_high : float
        Canny thresholds for the Hough seeds: 20/60 (1:3), lower than the
        paper's 50/150 because a member edge against a sunlit slab can have
        little contrast; the refinement rejects what is not an edge.
    hough_votes : int
        Edge pixels a seed line needs: 60 (the shortest member edge we accept).
    hough_theta_deg : float
        Angle step of the seeds' Hough transform: 1 deg; a seed is then at
        most 0.5 deg off, 2.6 px at the end of a 600 px edge, inside the
        refinement's +-3 px search. (0.5 deg with 1000 lines was slower and,
        in the Table 1 runs, found fewer members under the lamps of case C:
        more near-duplicate seeds fill the ``max_seeds``.)
    max_seeds : int
        Strongest distinct Hough lines refined: 30 (the view holds about
        five members, two edges each, plus channels, pipes, boards); in the
        locator, the strongest of the lines that pass near the image centre
        (:func:`find_edges`' ``near``).
    max_hough_lines : int
        Strongest Hough lines (by votes) considered for the seeds: 400 (a
        textured slab under bright lamps gives thousands; the suppression
        loop's cost grows with them).
    seed_step_px : float
        Sample spacing of the first refinement of every seed (4 px); the
        edges of the pairs that are measured are refined again at
        ``sample_step_px``.
    min_contrast : float
        Gradient (grey levels per px) below which a sample is not an edge:
        3, about twice the smoothed sensor noise's gradient; a member face in
        the dark case A has edges of 4-7.
    merge_gap_px : float
        An edge continues across gaps up to 40 px (a screw head, a crossing
        channel); a longer gap ends it.
    max_edge_residual_px : float
        A real edge is straight to a fraction of a pixel (0.1-0.3 px RMS
        here, up to 1.1 px for a dim edge in the dark case A); a "line" the
        Hough transform assembled from texture scatters by 1.4 px or more.
        Edges above 1.2 px are dropped.
    clean_edge_residual_px : float
        Pairs whose two edges are both straighter than 0.6 px are measured
        first (then the others, each group nearest the centre first).
    min_edge_px : float
        A member edge covers at least 60 px (about 12 % of the image height):
        shorter things are not what the operator pointed the camera at.
    pair_angle_deg : float
        Two edges of one face are parallel within 3 deg in the image
        (perspective of a 25 mm face seen obliquely at 1 m: < 1 deg).
    allow_same_polarity : bool
        Accept edge pairs whose brighter sides face the same way (a grey
        face between a darker and a brighter side). Off: in the simulator it
        added more false pairs (an edge of one member with an edge of the
        next, whose band then matched at a wrong disparity) than faces.
    min_overlap_frac : float
        The two edges overlap along the member for at least half of the
        shorter one.
    width_px_range : (float, float)
        Edge distance of a face in px: 4 px (25 mm at 3 m) to 180 px (50 mm at 0.14 m).
        The locator lowers the upper end to the widest band its stereo range
        can measure (``locate._measurable_width_px``: 114 px for the
        Bumblebee2 rig and the 0.25 m nearest depth); a pair wider than that
        can never match, and used to take one of the six tries.
    sample_step_px : float
        Spacing of subpixel edge samples along an edge.
    search_px : float
        Half-length of the normal profile searched for the gradient maximum.
    edge_outlier_px : float
        Edge samples further than this from the fitted line are dropped (and
        the line refitted); 3 * MAD is used when larger.
    min_disparity_px, max_disparity_px : float
        Search range of the coarse band match, set by the locator from the
        rig (depth 0.25 m to 4 m).
    chunk_px : float
        Length of a band chunk matched on its own (subpixel disparity samples).
    min_zncc : float
        A chunk's ZNCC at its disparity must reach 0.6 (a real match of edges
        and screws is above 0.8; a flat band is noise).
    min_band_zncc : float
        The whole band must match the right image with ZNCC 0.7 or more: a
        member face with its edges matches at 0.95; a "pair" of unrelated
        edges (two members, a member and a shadow) spans surfaces at
        different depths and matches nowhere that well.
    outlier_mad : float
        In the edges' band (the fallback when the face's inside gives no
        depth), grey levels of its central part more than 2 robust standard
        deviations (MAD) from its median are left out of the fine match
        (screw heads, glints).
    head_mad : float
        Inside the face, a sample more than 3 robust standard deviations from
        the median of its own offset across the band before and after it
        (:func:`_mask_heads`) is a screw head (bright zinc or dark phosphate,
        9.5 mm below the face, 0.56 px more disparity at 1 m) or a glint, and
        is left out with its halo. Against that local reference the face's
        own texture is a few grey levels; the heads of Table 1 runs A8 and B2
        stand out by 3.5-13 MAD of the centre line's profile. (The earlier
        rule, 2 MAD from the whole band's median, missed most heads in the
        dim part of a shaded face, and tested only a central strip that is
        empty on faces under 10 px wide: the face disparity came out
        0.2-0.3 px too large, -4 to -8.5 mm of height, in 9 of the 55 runs.)
    screw_head_diameter_m : float
        The largest head diameter, 8.5 mm (heads of 7-8.5 mm); with the
        band's coarse depth it sets a head's radius in px for the mask.
    outlier_halo_px : float
        Samples within a head's radius plus 3 px (along and across the band)
        of a head sample are left out too: the rest of the disc and the
        blurred halo of a head (the sensor's blur plus our smoothing) still
        carry the head's disparity. With the true heads' positions projected
        into the Table 1 images, masking each disc plus 2 px removed the face
        disparity's bias (+0.2-0.5 px to -0.02-+0.1 px).
    screw_strip_frac : float
        Half-width, as a fraction of the face width, of the central strip
        (the screws' row) left out when the depth falls back to the edges'
        band (no usable face inside): 0.22, heads of 8 mm on a 25 mm face
        cover +-0.16 of it, plus a pixel at 1 m. The face-inside match masks
        the heads where they are instead (``outlier_halo_px``): a fixed
        strip left only 1-2 px of face at 1 m, next to the bends, and did not
        remove the bias (measured).
    edge_margin_px : float
        The face's inside, from which depth is measured, stops this far
        inside each long edge: the smoothed edge profile reaches about 2 px.
    max_sigma_px : float
        Largest standard error of a chunk's disparity: 0.15 px, 2.5 mm of
        depth at 1 m (f 490 px, baseline 0.12 m). A chunk whose edges run
        along the rows has no horizontal gradient, a large error and is
        dropped.
    epipolar_sigma_px : float
        Standard deviation of the row offset between matching points of the
        rectified pair: 0.15 px, the rectification error a good calibration
        leaves (RMS reprojection 0.1-0.3 px). It makes the disparity of an
        edge at angle t to the rows uncertain by 0.15 px / tan t (added to
        the chunk's noise error), which is what an edge along the rows
        really gives.
    width_tol : float
        Relative tolerance of the face width in metres against an expected
        width (25 mm, 50 mm): 20 %. The measured width of a joist is
        0.86-0.97 of its 25 mm (its edges are the bends of the rolled
        profile, and the face is foreshortened up to 10 deg); a C-38
        carrying channel (38 mm) must fail both.
    double_width_tol : float
        The same for a double joist's 50 mm face: 14 % (43-57 mm; double
        joists measure 47-56 mm, carrying channels 38-42 mm).
    ambiguity_px : float
        Two member-like candidates whose distances to the image centre differ
        by less than this are reported as ambiguous: the operator's choice is
        not clear (10 px is under one member width at 1 m).
    max_centre_frac : float
        The member must cross within 0.2 of the image height (96 px) of the
        image centre: the operator aims at it (the teach poses put it within
        40 mm, 20 px at 1 m), and the next joist, 303 mm away, is 150 px off.
        A neighbour is never reported in place of a target we failed to measure.
    inner_lines_px : float
        A pair this wide (20 px) or wider may hold its face's own inner lines:
        the "nothing between" test (:func:`find_pairs`, the partner search)
        then counts only the edges between at least as strong (``contrast``)
        as the pair's weaker edge. A joist's face is a flat 13 mm between a
        4 mm strip rolled by 2 deg and a 2 mm bend at 25 deg on each side
        (``sim.scene._c_profile``), its screws on the centre line (a double
        joist's two rows 12.5 mm off it); near the member the strips'
        boundaries and the screw rows' edges are long Hough lines (range
        sweep, 0.3-0.35 m: 3-5 of them, contrast 4-9 inside faces whose
        outline has 6-31). Their shading differs by a 2 deg turn or a row of
        heads with gaps; the face's outline is a surface against what is
        behind it, or the 25 deg bend. At 20 px a joist's rolled strip is
        3.2 px (the joist 0.57 m away or nearer), and a double joist's face
        (23 px at 1 m: Table 1, seed 1, C 8) holds its screw rows as lines
        5-6 px inside its edges, each paired with one edge as a joist 11 mm
        beside the double's centre line. Below 20 px every edge counts, as
        before (25 px until a double joist at 1 m was found that way): a
        joist's face at 1 m is 11 px.
    max_aim_offset_m : float
        The member's 3D line must pass within 0.1 m of the left camera's
        optical axis: the teach poses aim within 40 mm of it, and 0.1 m is
        the 48 px of ``aim_centre_frac`` at 1 m (48 px x 1 m / 456 px). In
        pixels a neighbour 303 mm away is 150 px off at 1 m but 99 px at
        1.4 m and 69 px at 2 m, inside ``max_centre_frac``: where the target
        was missed there, the neighbour was returned (the range sweep,
        scenes 800-811: 1.4 m k = 9, 2.0 m k = 2, 9, 11, 301-305 mm off).
    max_candidates : int
        Pairs nearest the image centre that are measured in stereo: 6.
    above_margin_m : float
        A candidate more than 30 mm above the lowest surface measured near
        the centre is dropped: shadows and marks on the slab, and the
        carrying channels the joists hang from, are above the joists' faces.
        The surfaces are the member-like candidates and every band that
        failed only the width or the relief test (a joist's face paired with
        a wrong edge is still a joist's face: in Table 1, seed 1, case B run
        11, such a face 0.6 m below was all that told a band on the slab from
        a double joist).
    chunk_search_px : float
        Each chunk's integer disparity is searched within +-4 px of the line
        fitted to the sections' disparities.
    coarse_step_px : int
        The coarse search tries every 2nd disparity, then the integers
        beside the best: the whole band's ZNCC peak, blurred by 1 px, is
        several px wide.
    coarse_along_px : float
        Sample spacing along the band in the coarse search: 4 px (the band
        is smooth along the member; the fine stage samples every px).
    min_relief_px : float
        A member hangs below what is beside it: the band just outside at
        least one of its edges (a quarter of its width wide, where it matches
        the right image) must be 1.5 px of disparity farther than the band
        (25 mm at 1 m; the slab is 0.1 m or more above a joist's face, 5 px;
        the coarse disparities are whole px). A shadow or a mark on the slab,
        or a pattern on a duct, has the same surface on both sides. (A band
        over the slab 0.12 m above the joists, 53 mm wide there, passed
        every other check in a benchmark view of case C once the rest of the
        candidates were given their own tries.)
    max_partners_per_side : int
        When no pair of the Hough edges passes the stereo checks, each edge
        near the centre is given partners searched along its normal
        (:func:`find_partner_edges`): the 2 nearest on each side (the
        nearest is the face's other edge; the second allows a double
        joist's seam or a screw row that interrupts the first).
    aim_centre_frac : float
        Where the operator aims, 0.1 of the image height (48 px) of the
        image centre: the teach poses put the member within 40 mm, 20 px at
        1 m, and every member found in Table 1's runs of seeds 0-3 had its
        centre line 0.1-21.4 px from the centre (its visible segment up to 84
        px: edges broken by a duct), while 98 of the pairs tried there had
        their centre lines beyond 48 px (their segments within the 96 px of
        ``max_centre_frac``), none of them a member. The pairs of the Hough
        edges whose centre line passes within it are tried first; the
        partner search (``max_partners_per_side``) comes next and looks only
        within it (the offsets that put the pair's centre line there: half
        the offsets, half the cost; and each partner pair is one more
        candidate that could pass the checks by chance: seed 1, B 11, a band
        on the slab 54 px off, the sixth partner pair, was refused only by
        the lowest-surface rule); the Hough edges' pairs beyond it last,
        while nothing nearer is verified.
    aim_ring_frac : float
        The teach poses' own aim, 0.05 of the image height (24 px; taken as
        ``aim_centre_frac`` where that is less): the image centre is a point
        up to 40 mm beside the member at 0.9-1.1 m, so the member's centre
        line passes within 40 mm x 456 px / 0.9 m = 20.3 px of it (the
        Bumblebee2 rig's rectified focal length; the edges, its bends, may
        add a pixel). Every tier's pairs within it are tried before any
        beyond it (the Hough edges' pairs, then the partner search's): a
        member found there is the nearest, and the pairs 24-48 px off
        (``aim_centre_frac``) need then be tried only within
        ``ambiguity_px`` of it. Before, the Hough edges' pairs out to 48 px
        were all tried before the partner search began: seed 0, B 4 tried
        five pairs 30-41 px off (stripes on the slab, a crossing strip: 22
        ms) before the partner search found its member 0.6 px off.
    section_px : float
        Length of the sections of the coarse search: 100 px, over which the
        disparity of a member seen 10 deg obliquely at 1 m changes by under
        1 px (it changes by about 5 px over the whole view).
    valley_px : float
        How far beyond a pair's edge its face may end, px, where the face's
        boundary is a thin line of the other shading (:func:`face_boundary`):
        a joist's bend strip (2 mm at 25 deg, 1.8 mm across) and its flange
        seen edge-on, shaded away from the light, against a background as
        bright as the face. The gradient maximum of the face's polarity is
        then the line's inner flank, inside the face by half the line and
        the blur; the boundary is the line's centre. 3 px: the refinement's
        own ``search_px``; scene 6's teach view puts the inner flank 2.1-2.3 px
        inside the true boundary at 1.0 m (its line's centre 0.4 px inside),
        where 25 mm are 11.2 px.
    """

    blur_sigma_px: float = 1.0
    canny_low: float = 20.0
    canny_high: float = 60.0
    hough_votes: int = 60
    hough_theta_deg: float = 1.0
    max_seeds: int = 30
    max_hough_lines: int = 400
    seed_step_px: float = 4.0
    min_contrast: float = 3.0
    merge_gap_px: float = 40.0
    max_edge_residual_px: float = 1.2
    clean_edge_residual_px: float = 0.6
    min_edge_px: float = 60.0
    pair_angle_deg: float = 3.0
    allow_same_polarity: bool = False
    min_overlap_frac: float = 0.5
    width_px_range: tuple[float, float] = (4.0, 180.0)
    sample_step_px: float = 2.0
    search_px: float = 3.0
    edge_outlier_px: float = 0.5
    min_disparity_px: float = 10.0
    max_disparity_px: float = 240.0
    chunk_px: float = 40.0
    min_zncc: float = 0.6
    min_band_zncc: float = 0.7
    outlier_mad: float = 2.0
    screw_strip_frac: float = 0.22
    edge_margin_px: float = 2.0
    max_sigma_px: float = 0.15
    epipolar_sigma_px: float = 0.15
    width_tol: float = 0.2
    double_width_tol: float = 0.14
    ambiguity_px: float = 10.0
    max_candidates: int = 6
    max_centre_frac: float = 0.2
    above_margin_m: float = 0.03
    chunk_search_px: float = 4.0
    section_px: float = 100.0
    outlier_halo_px: float = 3.0
    face_blur_sigma_px: float = 0.5
    min_inlier_frac: float = 0.2
    coarse_step_px: int = 2
    coarse_along_px: float = 4.0
    max_partners_per_side: int = 2
    aim_centre_frac: float = 0.1
    aim_ring_frac: float = 0.05
    head_mad: float = 3.0
    screw_head_diameter_m: float = 0.0085
    min_relief_px: float = 1.5
    valley_px: float = 3.0
    max_aim_offset_m: float = 0.1
    inner_lines_px: float = 20.0


@dataclass
class EdgeLine:
    """A straight edge in the rectified left image.

    Attributes
    ----------
    p : ndarray, shape (2,)
        A point of the line, px.
    d : ndarray, shape (2,)
        Unit direction.
    n : ndarray, shape (2,)
        Unit normal pointing to the brighter side.
    s0, s1 : float
        Extent along ``d`` from ``p``, px.
    support_px : float
        Summed length of the segments (or samples) that make it up.
    contrast : float
        Mean gradient magnitude across the edge, grey levels per px.
    residual_px : float
        RMS distance of the subpixel samples from the line (after refinement).
    """

    p: np.ndarray
    d: np.ndarray
    n: np.ndarray
    s0: float
    s1: float
    support_px: float
    contrast: float = 0.0
    residual_px: float = float("nan")

    @property
    def length(self) -> float:
        return self.s1 - self.s0

    def endpoints(self) -> np.ndarray:
        """(2, 2) end points, px."""
        # p + s d for s = s0, s1 (the values of stacking the two, in one expression).
        return self.p + np.array([[self.s0], [self.s1]]) * self.d

    def offset(self, pts: np.ndarray) -> np.ndarray:
        """Signed distance of ``pts`` (N, 2) along the normal ``n``, px."""
        return (np.asarray(pts, float).reshape(-1, 2) - self.p) @ self.n

    def along(self, pts: np.ndarray) -> np.ndarray:
        """Coordinate of ``pts`` (N, 2) along ``d``, px."""
        return (np.asarray(pts, float).reshape(-1, 2) - self.p) @ self.d


def sample_image(img: np.ndarray, pts) -> np.ndarray:
    """Bilinear samples of a float32 image at ``pts``; NaN outside.

    ``pts``: (..., 2) ``(u, v)`` px, or a pair ``(u, v)`` of float32 arrays
    of one shape (the maps of :func:`_shifted`); the samples have the shape
    of the points.
    """
    import cv2

    if isinstance(pts, tuple):
        # Two CV_32FC1 maps, contiguous: the same samples as the points
        # interleaved (cv2.remap reads the same coordinates either way).
        u, v = pts
        shape = u.shape
        maps = (np.ascontiguousarray(u, np.float32).reshape(-1), np.ascontiguousarray(v, np.float32).reshape(-1))
    else:
        pts = np.asarray(pts, dtype=np.float32)
        shape = pts.shape[:-1]
        # One interleaved CV_32FC2 map (two strided CV_32FC1 views would be copied first).
        maps = (np.ascontiguousarray(pts.reshape(-1, 2)), None)
    n = len(maps[0])
    if n == 0:
        return np.zeros(shape, np.float32)
    # cv2.remap wants maps under 32767 rows and columns: fold into rows of
    # 4096, the remainder as one short row (each sample is computed on its
    # own either way).
    full = n - n % 4096
    out = np.empty(n, np.float32)
    for a, b, cols in ((0, full, 4096), (full, n, n - full)):
        if b > a:
            m1 = maps[0][a:b].reshape(-1, cols, 2) if maps[1] is None else maps[0][a:b].reshape(-1, cols)
            m2 = None if maps[1] is None else maps[1][a:b].reshape(-1, cols)
            cv2.remap(img, m1, m2, cv2.INTER_LINEAR, dst=out[a:b].reshape(-1, cols),
                      borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    return out.reshape(shape)


def _median(x: np.ndarray) -> float:
    """``np.median`` of a 1D finite float array, without its generic overhead (same value)."""
    n = len(x)
    h = n // 2
    if n % 2:
        return np.partition(x, h)[h]
    part = np.partition(x, (h - 1, h))
    return (part[h - 1] + part[h]) / 2.0


def _gradients(gray: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The image (H, W) as float32 smoothed by a Gaussian of ``sigma`` px, and its d/du, d/dv (per px)."""
    import cv2

    f = np.asarray(gray, dtype=np.float32)
    if sigma > 0:
        f = cv2.GaussianBlur(f, (0, 0), sigma)
    return (f, *_sobel(f))


def _sobel(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d/du and d/dv (H, W) of a float32 image ``f``: 3x3 Sobel scaled to grey levels per px."""
    import cv2

    return (cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3, scale=0.125),
            cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3, scale=0.125))


def find_edges(gray: np.ndarray, params: RobustParams = RobustParams(), grads=None,
               near: tuple[np.ndarray, float] | None = None) -> list[EdgeLine]:
    """Long straight edges of an image, with polarity and subpixel position.

    Seeds are the standard Hough transform's lines of the Canny edges: the
    Hough accumulator integrates an edge over its whole length, so a member
    edge broken by screw heads, the galvanised face's sparkle or a crossing
    channel still gives one line (segment detectors such as LSD return it in
    pieces). Each seed is then refined (:func:`refine_edge`): its polarity
    from the gradient along it, subpixel samples, a TLS line, and its extent
    as the longest run of samples with gaps under ``params.merge_gap_px``.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    params : RobustParams
    grads : tuple, optional
        ``(smoothed, gx, gy)`` float32 images already computed.
    near : (ndarray (2,), float), optional
        ``(centre_px, radius_px)``: only the Hough lines that pass within
        ``radius_px`` of ``centre_px`` are seeds (before the suppression and
        the ``max_seeds`` strongest). The locator's member crosses near the
        image centre; lines further away cannot be its edges nor lie between
        them, and they no longer take its seeds: in Table 1, seed 2, case C
        run 9 (carrying channels' stripes and a duct in view) the member's
        edges were the 35th-38th Hough lines before the suppression
        (27th-30th of those near the centre) and not among the seeds; it is
        found now. Where fewer than ``max_seeds`` distinct lines are kept
        either way the edges near the centre are those of the full search.

    Returns
    -------
    list of EdgeLine
        Distinct edges at least ``params.min_edge_px`` long, longest first.
    """
    import cv2

    f, gx, gy = grads if grads is not None else _gradients(gray, params.blur_sigma_px)
    H, W = gray.shape
    edges_img = cv2.Canny(cv2.GaussianBlur(gray, (5, 5), 0), params.canny_low, params.canny_high)
    raw = cv2.HoughLines(edges_img, 1.0, np.deg2rad(params.hough_theta_deg), params.hough_votes)
    if raw is None:
        return []
    lines = raw.reshape(-1, 2).astype(float)[: params.max_hough_lines]
    # Lines that miss the circle near the centre can be no edge of its
    # member: they take none of the max_seeds (nor suppress a line in it).
    if near is not None:
        (cu, cv), rad = near
        lines = lines[np.abs(lines[:, 0] - (cu * np.cos(lines[:, 1]) + cv * np.sin(lines[:, 1]))) <= rad]
        if not len(lines):
            return []
    # Non-maximum suppression: OpenCV sorts by votes; drop a line within
    # 1.5 px and 1 deg of a stronger one (the accumulator's spread).
    # Greedy, strongest first, in blocks of lines: which lines of a block
    # suppress which in one matrix test (the same float operations as
    # pairwise), the greedy pass over it in Python; the lines kept before
    # the block suppress in it too. The first block usually holds all
    # max_seeds lines kept.
    rhos, ths = lines[:, 0], lines[:, 1]

    def suppresses(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(len(a), len(b)): line a[i] suppresses line b[j] (indices into ``lines``)."""
        dt = ths[b][None, :] - ths[a][:, None]
        dth = np.abs((dt + np.pi / 2) % np.pi - np.pi / 2)
        r2 = np.where(np.abs(dt) < np.pi / 2, rhos[b][None, :], -rhos[b][None, :])
        return (dth < np.deg2rad(1.0)) & (np.abs(r2 - rhos[a][:, None]) < 1.5)

    kept_i: list[int] = []
    block = 64
    for b0 in range(0, len(lines), block):
        if len(kept_i) >= params.max_seeds:
            break
        idx = np.arange(b0, min(b0 + block, len(lines)))
        sup = suppresses(np.array(kept_i, dtype=int), idx).any(axis=0) if kept_i else np.zeros(len(idx), bool)
        within = suppresses(idx, idx)
        for j in range(len(idx)):
            if sup[j]:
                continue
            kept_i.append(int(idx[j]))
            if len(kept_i) >= params.max_seeds:
                break
            sup |= within[j] & (np.arange(len(idx)) > j)
    kept: list[np.ndarray] = [lines[i].copy() for i in kept_i]
    L = float(np.hypot(W, H))
    cand = []
    for rho, th in kept:
        n = np.array([np.cos(th), np.sin(th)])
        d = np.array([-n[1], n[0]])
        p = rho * n
        # Clip to the image: the parameter range where p + t d is inside.
        lo, hi = -L, L
        for k, size in ((0, W), (1, H)):
            if abs(d[k]) > 1e-9:
                t0, t1 = sorted(((1 - p[k]) / d[k], (size - 2 - p[k]) / d[k]))
                lo, hi = max(lo, t0), min(hi, t1)
            elif not (1 <= p[k] <= size - 2):
                lo, hi = 1.0, 0.0
        if hi - lo >= params.min_edge_px:
            cand.append((p, d, n, lo, hi))
    # One set of samples serves the polarity and the first subpixel pass:
    # every candidate's normal profile (+-search_px every 0.5 px) every
    # seed_step_px along it, all candidates in one pass. A coarser step here;
    # the locator refines the edges of the pairs it measures once more
    # (:func:`refine_edge`, full step).
    step_s = params.seed_step_px
    r_ = np.arange(-params.search_px, params.search_px + 1e-9, 0.5)
    out: list[EdgeLine] = []
    seeds: list[EdgeLine] = []
    if cand:
        prof_s = [np.arange(lo, hi + 1e-9, step_s) for _, _, _, lo, hi in cand]
        cnt = np.array([len(s_) for s_ in prof_s])
        cid = np.repeat(np.arange(len(cand)), cnt)
        CP = np.array([c[0] for c in cand])
        CD = np.array([c[1] for c in cand])
        CN = np.array([c[2] for c in cand])
        s_all = np.concatenate(prof_s)
        allP = _grid_points(CP[cid], CD[cid], CN[cid], s_all, r_)
        Gx, Gy = sample_image(gx, allP), sample_image(gy, allP)
        Gu = Gx * CN[cid, :1] + Gy * CN[cid, 1:]  # along the unsigned normal, (rows, len(r_))
        # Polarity: the sign of the strongest normal gradient within 2 px
        # (the whole-px offsets of the profile), by majority.
        pol = (np.abs(r_) <= 2.0) & (r_ == np.round(r_))
        g = Gu[:, pol]
        with np.errstate(invalid="ignore"):
            ag = np.abs(g)
            gm_all = np.max(np.where(np.isnan(ag), -np.inf, ag), axis=1)
        # A row of NaNs only (outside the image): nanmax gives NaN, not strong.
        gm_all[np.all(np.isnan(ag), axis=1)] = np.nan
        gs_all = np.take_along_axis(g, np.argmax(np.abs(np.nan_to_num(g)), axis=1)[:, None], 1)[:, 0]
        with np.errstate(invalid="ignore"):
            strong_all = gm_all > params.min_contrast
        # The end point itself (a length that is a whole number of steps) is
        # not a polarity sample.
        strong_all &= s_all < np.repeat([hi for *_, hi in cand], cnt)
        # Per candidate (rows of the padded arrays): strong samples, the
        # majority sign, the median contrast.
        _, ST, GS, GM = _padded(cid, len(cand), strong_all, np.where(strong_all, np.sign(gs_all), 0.0), gm_all)
        use = ST > 0
        ns = use.sum(1)
        is_seed = ns * step_s >= params.min_edge_px
        sign_c = np.where(is_seed, np.where(GS.sum(1) >= 0, 1.0, -1.0), 0.0)
        contrast_c = _row_medians(GM, use)
        seeds = [EdgeLine(p, d, sign_c[j] * n, float(lo), float(hi), float(ns[j] * step_s), float(contrast_c[j]))
                 for j, (p, d, n, lo, hi) in enumerate(cand) if is_seed[j]]
        # The seeds' profiles along their signed normals: a flipped normal
        # reverses the profile and negates it (exactly: the sample points are
        # the same).
        sel = sign_c[cid] != 0
        G = np.where((sign_c[cid] > 0)[:, None], Gu, -Gu[:, ::-1])[sel]
        sid = (np.cumsum(sign_c != 0) - 1)[cid[sel]]
        s_all = s_all[sel]
    if seeds:
        # The per-sample part of the refinement for all seeds at once
        # (row-wise, the values of a per-seed pass), then all line fits at once.
        for e in _fit_edge_profiles(seeds, params, G, sid, s_all, r_, step_s):
            if (e is not None and e.length >= params.min_edge_px and e.residual_px <= params.max_edge_residual_px
                    and e.contrast >= params.min_contrast):
                out.append(e)
    # Refinement can bring two seeds onto one edge: keep the longer.
    out.sort(key=lambda e: -e.support_px)
    if not out:
        return out
    # dup[i, j]: edge i lies on edge j (parallel within 1 deg, its point
    # within 1 px of j's line, the same polarity); all pairs at once.
    EP, ED, EN = (np.array([getattr(e, k) for e in out]) for k in ("p", "d", "n"))
    dup = ((np.abs(ED @ ED.T) > np.cos(np.deg2rad(1.0)))
           & (np.abs(np.sum((EP[:, None, :] - EP[None, :, :]) * EN[None, :, :], axis=2)) < 1.0)
           & (EN @ EN.T > 0))
    kept: list[int] = []
    for i in range(len(out)):
        if not dup[i, kept].any():
            kept.append(i)
    return [out[i] for i in kept]


def refine_edge(edge: EdgeLine, gx: np.ndarray, gy: np.ndarray, params: RobustParams = RobustParams(),
                s_range: tuple[float, float] | None = None, step_px: float | None = None) -> EdgeLine | None:
    """Subpixel refinement: gradient maxima along the normal, then a TLS line.

    Parameters
    ----------
    edge : EdgeLine
        Initial edge (from :func:`find_edges`).
    gx, gy : ndarray, shape (H, W), float32
        Image gradients.
    params : RobustParams
    s_range : (float, float), optional
        Part of the edge to sample (along ``edge.d`` from ``edge.p``).
    step_px : float, optional
        Sample spacing; default ``params.sample_step_px``.

    Returns
    -------
    EdgeLine or None
        None when fewer than 10 samples survive.
    """
    return refine_edges([edge], gx, gy, params, [s_range], step_px)[0]


def refine_edges(edges: list[EdgeLine], gx: np.ndarray, gy: np.ndarray, params: RobustParams = RobustParams(),
                 s_ranges: list | None = None, step_px: float | None = None) -> list[EdgeLine | None]:
    """:func:`refine_edge` of many edges in one pass (one sampling, one batch of line fits).

    Each sample and each row of the profile is computed as for the edge on
    its own; the line fits of :func:`_fit_edge_lines` on padded rows may
    differ from a one-edge fit in the last bit of a sum.

    Parameters
    ----------
    edges : list of EdgeLine
        Initial edges (rectified left px).
    gx, gy : ndarray, shape (H, W), float32
        Image gradients.
    params : RobustParams
    s_ranges : list of (float, float) or None, optional
        Per edge, the part to sample (None: the whole edge ``s0..s1``).
    step_px : float, optional
        Sample spacing; default ``params.sample_step_px``.

    Returns
    -------
    list of EdgeLine or None
        One per edge; None where fewer than 10 samples survive.
    """
    G = len(edges)
    if G == 0:
        return []
    step = params.sample_step_px if step_px is None else step_px
    rngs = s_ranges if s_ranges is not None else [None] * G
    spans = [rg if rg is not None else (e.s0, e.s1) for e, rg in zip(edges, rngs)]
    prof_s = [np.arange(s0, s1 + 1e-9, step) for s0, s1 in spans]
    r = np.arange(-params.search_px, params.search_px + 1e-9, 0.5)
    cid = np.repeat(np.arange(G), [len(s_) for s_ in prof_s])
    s_all = np.concatenate(prof_s)
    EP, ED, EN = (np.array([getattr(e, k) for e in edges]) for k in ("p", "d", "n"))
    P = _grid_points(EP[cid], ED[cid], EN[cid], s_all, r)
    g = sample_image(gx, P) * EN[cid, :1] + sample_image(gy, P) * EN[cid, 1:]
    return _fit_edge_profiles(edges, params, g, cid, s_all, r, step)


def _fit_edge_profiles(edges: list[EdgeLine], params: RobustParams, g: np.ndarray, cid: np.ndarray,
                       s_all: np.ndarray, r: np.ndarray, step: float) -> list[EdgeLine | None]:
    """Subpixel maxima of gradient profiles across edges, then each edge's line fit.

    Parameters
    ----------
    edges : list of EdgeLine
    params : RobustParams
    g : ndarray, shape (M, len(r))
        Row i: the gradient along edge ``cid[i]``'s normal at offsets ``r`` px,
        at ``s_all[i]`` px along it (NaN outside the image).
    cid : ndarray of int, shape (M,)
    s_all : ndarray, shape (M,)
    r : ndarray
        Offsets across the edge, px (0.5 px apart).
    step : float
        Sample step along the edges, px.

    Returns
    -------
    list of EdgeLine or None
        As :func:`_fit_edge_lines`.
    """
    fin = np.isfinite(g)
    valid = fin.all(axis=1)
    g = np.where(fin, g, -np.inf)
    k = np.argmax(g, axis=1)
    rows = np.flatnonzero(valid & (k > 0) & (k < len(r) - 1))
    kr = k[rows]
    gm, g0, gp = g[rows, kr - 1], g[rows, kr], g[rows, kr + 1]
    den = gm - 2 * g0 + gp
    delta = np.where(den < 0, 0.5 * (gm - gp) / np.where(den < 0, den, -1.0), 0.0)
    # Keep samples that are real edge maxima (at least a third of the edge's contrast).
    thr = np.array([max(1.0, e.contrast / 3.0) for e in edges])
    strong = g0 > thr[cid[rows]]
    rows, kr, delta, g0 = rows[strong], kr[strong], delta[strong], g0[strong]
    off = r[kr] + delta * 0.5
    srow = cid[rows]
    EP, ED, EN = (np.array([getattr(e, k) for e in edges]) for k in ("p", "d", "n"))
    pts = EP[srow] + s_all[rows, None] * ED[srow] + off[:, None] * EN[srow]
    return _fit_edge_lines(edges, params, pts, g0, srow, step)


def _grid_points(p: np.ndarray, d: np.ndarray, n: np.ndarray, s: np.ndarray,
                 r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points ``p + s d + r n`` of a grid (rows along, columns across), for sampling: their ``u`` and ``v``
    maps, float32 arrays of shape (len(s), len(r)) that :func:`sample_image` samples at.

    ``p``, ``d``, ``n``: (2,) for one line, or (len(s), 2) per row, px;
    ``s`` (len(s),), ``r`` (len(r),) px. Computed in float64, ``(p + s d) +
    r n`` as written, then cast: each coordinate on its own has the values
    of the same sum of (..., 2) arrays, 5-7x faster (numpy's broadcast loop
    over a last axis of 2 takes about 7 ns per value: 0.44 ms for a partner
    grid of 32 000 points, 0.06 ms as two planes), and two contiguous maps
    are what ``cv2.remap`` reads fastest.
    """
    return tuple(((p[..., k] + s * d[..., k])[:, None] + r[None, :] * np.asarray(n[..., k])[..., None])
                 .astype(np.float32) for k in (0, 1))


def _padded(gid: np.ndarray, G: int, *vals: np.ndarray) -> tuple[np.ndarray, ...]:
    """Grouped samples as rows: ``vals`` (N,) with group ids ``gid`` (N,) -> (G, M) arrays.

    ``gid`` must be non-decreasing (each group's samples together). Returns
    the mask (G, M) of real entries first, then one float array per value
    (0 where padded); M is the largest group. Row-wise numpy operations on
    these are several times faster than per-group loops or ``bincount``
    with weights.
    """
    cnt = np.bincount(gid, minlength=G)
    M = int(cnt.max()) if len(gid) else 0
    col = np.arange(len(gid)) - (np.cumsum(cnt) - cnt)[gid]
    mask = np.zeros((G, M), dtype=bool)
    mask[gid, col] = True
    out = [mask]
    for v in vals:
        a = np.zeros((G, M))
        a[gid, col] = v
        out.append(a)
    return tuple(out)


def _row_tls(X: np.ndarray, Y: np.ndarray, use: np.ndarray, D: np.ndarray, Nrm: np.ndarray):
    """Centroid, direction and normal of the TLS line through each row's points ``use``.

    ``X``, ``Y``, ``use`` (G, M); the direction is turned along ``D`` (G, 2),
    the normal to the side of ``Nrm`` (G, 2). The direction is the first
    right-singular vector of the centred points, in closed form from the 2x2
    scatter matrix. Returns ``cx``, ``cy``, ``dnx``, ``dny``, ``nnx``,
    ``nny`` (G,) and the centred coordinates ``dx``, ``dy`` (G, M). (Plain
    array methods: this runs for single edges too, where numpy's per-call
    overhead is the cost.)
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        n = use.sum(1)
        cx = np.where(use, X, 0.0).sum(1) / n
        cy = np.where(use, Y, 0.0).sum(1) / n
    dx, dy = X - cx[:, None], Y - cy[:, None]
    ux, uy = np.where(use, dx, 0.0), np.where(use, dy, 0.0)
    a = 0.5 * np.arctan2(2.0 * (ux * uy).sum(1), (ux * ux).sum(1) - (uy * uy).sum(1))
    c, s = np.cos(a), np.sin(a)
    sd = np.where(c * D[:, 0] + s * D[:, 1] >= 0, 1.0, -1.0)
    dnx, dny = sd * c, sd * s
    sn = np.where(-dny * Nrm[:, 0] + dnx * Nrm[:, 1] >= 0, 1.0, -1.0)
    return cx, cy, dnx, dny, -sn * dny, sn * dnx, dx, dy


def _row_medians(A: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Median (G,) of each row's entries ``A[use]`` (G, M) (NaN for a row with none)."""
    n = use.sum(1)
    S = np.sort(np.where(use, A, np.inf), axis=1)
    rows = np.arange(len(S))
    lo = S[rows, np.maximum(n - 1, 0) // 2]
    hi = S[rows, np.minimum(n // 2, S.shape[1] - 1)]
    return np.where(n > 0, 0.5 * (lo + hi), np.nan)


def _fit_edge_lines(edges: list[EdgeLine], params: RobustParams, pts: np.ndarray, g0: np.ndarray,
                    gid: np.ndarray, step: float) -> list[EdgeLine | None]:
    """TLS lines with outliers dropped, and their extents, of many edges at once.

    Parameters
    ----------
    edges : list of EdgeLine
        The G initial edges (their ``d`` and ``n`` orient the results).
    params : RobustParams
    pts : ndarray, shape (N, 2)
        Subpixel edge samples of all edges, px.
    g0 : ndarray, shape (N,)
        The samples' normal gradients.
    gid : ndarray of int, shape (N,)
        Index into ``edges`` of each sample, non-decreasing.
    step : float
        The samples' spacing along the edges, px.

    Returns
    -------
    list of EdgeLine or None
        One per edge; None where fewer than 10 samples survive.
    """
    G = len(edges)
    out: list[EdgeLine | None] = [None] * G
    if G == 0 or len(gid) == 0:
        return out
    D = np.array([e.d for e in edges])
    Nrm = np.array([e.n for e in edges])
    real, X, Y, Gg = _padded(gid, G, pts[:, 0], pts[:, 1], g0)
    alive = real.sum(1) >= 10
    keep = real.copy()
    active = alive.copy()  # rows still iterating
    for _ in range(3):
        cx, cy, dnx, dny, nnx, nny, dx, dy = _row_tls(X, Y, keep, D, Nrm)
        ares = np.abs(dx * nnx[:, None] + dy * nny[:, None])
        mad = 1.4826 * _row_medians(ares, keep)
        new = (ares <= np.maximum(params.edge_outlier_px, 3 * mad)[:, None]) & real
        alive &= ~active | (new.sum(1) >= 10)
        same = (new == keep).all(1)
        upd = active & alive & ~same
        keep = np.where(upd[:, None], new, keep)
        active &= alive & ~same
        if not active.any():
            break
    keep &= alive[:, None]
    # Extent: the longest run of inlier samples with gaps under merge_gap_px
    # (a Hough line may also collect edge pixels of other, collinear things).
    ad = dx * dnx[:, None] + dy * dny[:, None]
    A = np.sort(np.where(keep, ad, np.inf), axis=1)
    nk = keep.sum(1)
    j = np.arange(A.shape[1])
    start = np.ones(A.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        start[:, 1:] = (A[:, 1:] - A[:, :-1]) > max(params.merge_gap_px, 2 * step)
    first = np.maximum.accumulate(np.where(start, j, 0), axis=1)
    rows = np.arange(G)
    with np.errstate(invalid="ignore"):
        length = np.where(j < nk[:, None], A - A[rows[:, None], first], -np.inf)
    # The first longest run of each row (np.argmax's choice).
    jl = length.argmax(1)
    a1 = A[rows, jl]
    a0 = A[rows, first[rows, jl]]
    run = (ad >= a0[:, None]) & (ad <= a1[:, None]) & keep
    nrun = run.sum(1)
    ok = alive & (nrun >= 10)
    if not ok.any():
        return out
    cx, cy, dnx, dny, nnx, nny, dx, dy = _row_tls(X, Y, run, D, Nrm)
    res = np.where(run, dx * nnx[:, None] + dy * nny[:, None], 0.0)
    al = dx * dnx[:, None] + dy * dny[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt((res * res).sum(1) / nrun)
        contrast = np.where(run, Gg, 0.0).sum(1) / nrun
    lo = np.where(run, al, np.inf).min(1)
    hi = np.where(run, al, -np.inf).max(1)
    for k in np.flatnonzero(ok):
        out[k] = EdgeLine(np.array([cx[k], cy[k]]), np.array([dnx[k], dny[k]]), np.array([nnx[k], nny[k]]),
                          float(lo[k]), float(hi[k]), float(nrun[k] * step), float(contrast[k]), float(rms[k]))
    return out


def face_boundary(edge: EdgeLine, outward: np.ndarray, gx: np.ndarray, gy: np.ndarray,
                  params: RobustParams = RobustParams()) -> EdgeLine:
    """The edge of a face moved out onto the face's boundary where that is a thin line of the other shading.

    A rolled joist ends in a bend strip (25 deg) and its flange: seen from
    below, a line 1-3 px wide whose shading differs from the face's. Against
    a background darker than the face the line is lost in the step; against
    one as bright as the face (or brighter, a dark face's against one as
    dark) it is a valley (a ridge) and the gradient maximum of the face's
    polarity, where the edge was put, is its INNER flank: inside the face by
    half the line and the blur (scene 6's teach view: 2.1-2.3 px of the
    11.2 px a 25 mm face is at 1 m, faces of 19.8-19.9 mm, refused; in the
    afternoon the line's outer side is the slab's shading, 2.7 grey levels
    per px, under ``min_contrast``). The boundary is the
    line's centre, where the gradient along ``edge.n`` changes sign
    (0.4 px inside the true boundary there): found in each sample across
    the edge (every ``params.sample_step_px``) within ``params.valley_px``
    outward, with the line's outer flank (a gradient of the other sign, at
    least a third of the edge's contrast and 1 grey level/px, the
    refinement's test of an edge sample) within twice that. Where at least
    half of the samples show such a line the edge is moved, parallel, by the
    median of their crossings; otherwise it is returned as it is.

    The locator asks for it only for a pair whose face measured narrower
    than a member (``locate``, the width check), and takes it only where
    one of the two edges moves: beyond a correct step edge the flange's
    side seen obliquely can dip too (Table 1, seed 0, B 0: a dip 9 grey
    levels deep past a step of 34), and moving every pair's edges this way
    moved 12 lines of Table 1's 220 runs (seeds 0-3) by up to 13.7 mm, lost
    2 members and took a carrying channel for one; with both edges of a
    narrow pair moved, that channel's 7.3 px strip between two dark lines
    (seed 0, B 4) measured 26.4 mm and displaced the joist.

    Parameters
    ----------
    edge : EdgeLine
        A refined edge of a pair (rectified left px).
    outward : ndarray, shape (2,)
        Unit normal pointing away from the face (away from the pair's other
        edge): ``edge.n`` for a face darker than its sides, ``-edge.n`` for a
        brighter one.
    gx, gy : ndarray, shape (H, W), float32
        Gradients of the rectified left image (the edge stage's smoothing).
    params : RobustParams

    Returns
    -------
    EdgeLine
        ``edge`` itself, or a copy moved along ``outward``.
    """
    step = 0.25
    t = np.arange(0.0, 2.0 * params.valley_px + 1e-9, step)
    s = np.arange(edge.s0, edge.s1 + 1e-9, params.sample_step_px)
    if len(s) < 10:
        return edge
    P = _grid_points(edge.p, edge.d, np.asarray(outward, float), s, t)
    # The gradient along the brighter side's normal: positive at the edge,
    # negative beyond a line of the other shading.
    k = sample_image(gx, P) * edge.n[0] + sample_image(gy, P) * edge.n[1]
    ok = np.all(np.isfinite(k), axis=1) & (k[:, 0] > 0)
    neg = k < 0
    j = np.argmax(neg, axis=1)  # the first sample of the other sign (0: none)
    ok &= j > 0
    rows = np.flatnonzero(ok)
    jr = j[rows]
    k0, k1 = k[rows, jr - 1], k[rows, jr]
    tz = t[jr - 1] + step * k0 / (k0 - k1)
    thr = max(1.0, edge.contrast / 3.0)  # the refinement's test of an edge sample (_fit_edge_profiles)
    outer = np.where(t[None, :] >= t[jr - 1][:, None], k[rows], np.inf).min(axis=1)
    line = (tz <= params.valley_px) & (outer <= -thr)
    if line.sum() < 0.5 * len(s):
        return edge
    shift = float(_median(tz[line]))
    return EdgeLine(edge.p + shift * np.asarray(outward, float), edge.d.copy(), edge.n.copy(), edge.s0, edge.s1,
                    edge.support_px, edge.contrast, edge.residual_px)


@dataclass
class Pair:
    """Two edges that may be the long edges of one member face (rectified left px)."""

    a: EdgeLine
    b: EdgeLine
    width_px: float
    overlap: tuple[float, float]  # along a.d from the centre point
    centre_p: np.ndarray
    centre_d: np.ndarray
    angle_deg: float
    #: Formed only because the "nothing between" test left out the weaker edges
    #: between (``RobustParams.inner_lines_px``): the locator tries such pairs
    #: after the others of their ring, with their own ``max_candidates``.
    inner_lines: bool = False

    def centre_segment(self) -> np.ndarray:
        """(2, 2) end points of the centre line over the overlap."""
        return np.stack([self.centre_p + self.overlap[0] * self.centre_d,
                         self.centre_p + self.overlap[1] * self.centre_d])

    def line_distance_to(self, c: np.ndarray) -> float:
        """Distance of point ``c`` (2,) from the centre LINE (where the member lies where its edges are
        hidden or broken), px."""
        (px, py), (dx, dy) = self.centre_p.tolist(), self.centre_d.tolist()
        return abs((float(c[0]) - px) * dy - (float(c[1]) - py) * dx)

    def distance_to(self, c: np.ndarray) -> float:
        """Distance of point ``c`` (2,) from the centre SEGMENT, px."""
        # Scalar arithmetic: it is called for every pair, several times.
        (px, py), (dx, dy) = self.centre_p.tolist(), self.centre_d.tolist()
        o0, o1 = self.overlap
        x0, y0 = px + o0 * dx, py + o0 * dy
        vx, vy = (px + o1 * dx) - x0, (py + o1 * dy) - y0
        cx, cy = float(c[0]), float(c[1])
        t = min(max(((cx - x0) * vx + (cy - y0) * vy) / max(1e-9, vx * vx + vy * vy), 0.0), 1.0)
        return math.hypot(x0 + t * vx - cx, y0 + t * vy - cy)


def find_pairs(edges: list[EdgeLine], params: RobustParams = RobustParams(),
               between_test: bool = True) -> list[Pair]:
    """Pairs of parallel, opposite-polarity, overlapping edges a plausible width apart.

    With ``between_test`` (default), a pair with more than one other long
    edge of ``edges`` between its two is left out (in a pair
    ``params.inner_lines_px`` wide or more, only the edges at least as strong
    as its weaker edge count: :func:`_counted_between`); without, every pair that
    passes the other tests is returned (the pairs ``find_pairs([a, b])``
    gives for each two edges, in one call).
    """
    out: list[Pair] = []
    cos_tol = np.cos(np.deg2rad(params.pair_angle_deg))
    if not edges:
        return out
    # Every pair (i < j) of edges at once: the tests, then one Pair per survivor.
    EP = np.array([e.p for e in edges])
    ED = np.array([e.d for e in edges])
    EN = np.array([e.n for e in edges])
    EE = np.array([e.endpoints() for e in edges])  # (n, 2, 2)
    EL = np.array([e.length for e in edges])
    I, J = np.triu_indices(len(edges), 1)
    dd = np.sum(ED[I] * ED[J], axis=1)
    ok = np.abs(dd) >= cos_tol
    # Opposite polarity: a face brighter (or darker) than both sides. Same
    # polarity: a face between a darker and a brighter side (a grey face
    # under ambient light, shadowed on one side) -- kept only on request,
    # the stereo and width checks decide.
    if not params.allow_same_polarity:
        ok &= np.sum(EN[I] * EN[J], axis=1) <= 0
    I, J, dd = I[ok], J[ok], dd[ok]
    # Width: distance of b's end points from a's line, and vice versa.
    wa = np.abs(np.sum((EE[J] - EP[I][:, None]) * EN[I][:, None], axis=2)).mean(1)
    wb = np.abs(np.sum((EE[I] - EP[J][:, None]) * EN[J][:, None], axis=2)).mean(1)
    W = 0.5 * (wa + wb)
    ok = (params.width_px_range[0] <= W) & (W <= params.width_px_range[1])
    I, J, dd, W = I[ok], J[ok], dd[ok], W[ok]
    # Opposite polarity has two cases: normals facing each other (bright
    # face on darker surroundings) or away (dark face); both are faces.
    CD = ED[I] + np.where((dd >= 0)[:, None], ED[J], -ED[J])
    CD /= np.linalg.norm(CD, axis=1, keepdims=True)
    C = 0.5 * (EP[I] + EP[J])
    cc = np.sum(C * CD, axis=1)
    sa = np.sort(np.sum(EE[I] * CD[:, None], axis=2) - cc[:, None], axis=1)
    sb = np.sort(np.sum(EE[J] * CD[:, None], axis=2) - cc[:, None], axis=1)
    LO, HI = np.maximum(sa[:, 0], sb[:, 0]), np.minimum(sa[:, 1], sb[:, 1])
    ok = (HI - LO >= params.min_overlap_frac * np.minimum(EL[I], EL[J])) & (HI - LO >= params.min_edge_px)
    I, J, dd, W, CD, C, LO, HI = I[ok], J[ok], dd[ok], W[ok], CD[ok], C[ok], LO[ok], HI[ok]
    # Put the centre point on the mid-line between the two edges.
    CN = np.stack([-CD[:, 1], CD[:, 0]], axis=1)
    mid = 0.5 * (np.sum((EP[I] - C) * CN, axis=1) + np.sum((EP[J] - C) * CN, axis=1))
    CP = C + mid[:, None] * CN
    ang = np.degrees(np.arccos(np.minimum(1.0, np.abs(dd))))
    if not between_test:
        return [Pair(edges[I[q]], edges[J[q]], float(W[q]), (float(LO[q]), float(HI[q])), CP[q], CD[q],
                     float(ang[q])) for q in range(len(I))]
    # One face holds no other long edge between its two (a double joist at
    # most its seam): a "pair" of edges of two different members encloses
    # theirs. (pairs, edges) at once.
    others = np.ones((len(I), len(edges)), dtype=bool)
    k = np.arange(len(I))
    others[k, I] = False
    others[k, J] = False
    EC = np.array([e.contrast for e in edges])
    # Every edge between, and those the test counts (inner lines left out).
    inside_all, inside = _edges_inside(CD, CP, W, LO, HI, ED, EP, EE, cos_tol, np.stack(
        [others, others & _counted_between(EC, np.minimum(EC[I], EC[J]), W, params)]))
    for q in np.flatnonzero(inside <= 1):
        out.append(Pair(edges[I[q]], edges[J[q]], float(W[q]), (float(LO[q]), float(HI[q])), CP[q], CD[q],
                        float(ang[q]), bool(inside_all[q] > 1)))
    return out


def _counted_between(EC: np.ndarray, weaker: np.ndarray, W: np.ndarray, params: RobustParams) -> np.ndarray:
    """Which edges the "nothing between" test counts for each pair, (pairs, edges) bool.

    In a pair ``inner_lines_px`` wide or more, only the edges at least as
    strong (``contrast``) as the pair's weaker edge: a face that wide shows
    its own inner lines, weaker than its outline (``RobustParams.inner_lines_px``).

    Parameters
    ----------
    EC : ndarray, shape (E,)
        The edges' contrasts.
    weaker : ndarray, shape (P,)
        The contrast of each pair's weaker edge.
    W : ndarray, shape (P,)
        The pairs' widths, px.
    params : RobustParams
    """
    return (W < params.inner_lines_px)[:, None] | (EC[None, :] >= weaker[:, None])


def _edges_inside(CD: np.ndarray, CP: np.ndarray, W: np.ndarray, LO: np.ndarray, HI: np.ndarray, ED: np.ndarray,
                  EP: np.ndarray, EE: np.ndarray, cos_tol: float, among: np.ndarray) -> np.ndarray:
    """How many long edges lie inside each pair's band (the "nothing between" test of :func:`find_pairs`).

    An edge is inside a pair when it is parallel to the pair's centre line
    (``cos_tol``), its point is more than 1.5 px inside the band and it
    overlaps 0.3 of the pair's overlap.

    Parameters
    ----------
    CD, CP : ndarray, shape (P, 2)
        The pairs' centre-line directions and points, px.
    W, LO, HI : ndarray, shape (P,)
        Their widths and overlaps (along ``CD`` from ``CP``), px.
    ED, EP : ndarray, shape (E, 2)
        The edges' directions and points, px.
    EE : ndarray, shape (E, 2, 2)
        The edges' end points, px.
    cos_tol : float
    among : ndarray of bool, shape (..., P, E)
        Which edges are counted for each pair (several such masks at once:
        the geometry is computed once).

    Returns
    -------
    ndarray of int, shape (..., P)
    """
    CN = np.stack([-CD[:, 1], CD[:, 0]], axis=1)
    par = (np.abs(CD @ ED.T) >= cos_tol) & among
    off = EP @ CN.T - np.sum(CP * CN, axis=1)  # (edges, pairs)
    se = np.sort(np.einsum("kej,pj->pke", EE, CD) - np.sum(CP * CD, axis=1)[:, None, None], axis=2)
    ov = np.minimum(HI[:, None], se[:, :, 1]) - np.maximum(LO[:, None], se[:, :, 0])
    return np.sum(par & (np.abs(off.T) < 0.5 * W[:, None] - 1.5) & (ov > 0.3 * (HI - LO)[:, None]), axis=-1)


@dataclass
class BandMatch:
    """Disparity samples along a member's band.

    Attributes
    ----------
    uv : ndarray, shape (K, 2)
        Chunk centres on the centre line, rectified left px.
    disparity : ndarray, shape (K,)
        Subpixel disparity of each chunk, px (NaN where rejected).
    zncc : ndarray, shape (K,)
        Peak ZNCC of each chunk.
    coarse_disparity : float
        Whole-band disparity, px (NaN when the band has no match).
    coarse_zncc : float
    """

    uv: np.ndarray
    disparity: np.ndarray
    zncc: np.ndarray
    coarse_disparity: float
    coarse_zncc: float
    extras: dict = field(default_factory=dict)


def _zncc_rows(L: np.ndarray, R: np.ndarray) -> np.ndarray:
    """ZNCC of a template ``L`` (M,) against each row of ``R`` (K, M).

    Each row uses the columns finite in ``L`` and in that row (a shift that
    leaves the right image loses its samples); a row with fewer than half
    the template's samples (or 10) is NaN. One template of :func:`_zncc_batch`.
    """
    return _zncc_batch(np.asarray(L)[None], np.asarray(R, float)[None])[0]


def _shifted(P: tuple[np.ndarray, np.ndarray], d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points ``P`` (their ``u`` and ``v``: float64 arrays of one shape, :func:`_band_points`) moved by ``-d``
    along u (``d`` broadcasts against them): their ``u`` and ``v``, each a float32 array of the broadcast shape,
    the maps :func:`sample_image` samples at.

    The values of ``u - d`` and ``v`` computed in float64 and cast to float32.
    """
    # float64 arithmetic, rounded once into float32 (the float64 loop casts
    # each result as it stores it: the same values as a float64 array cast
    # afterwards). Two contiguous maps rather than one interleaved: the
    # casting stores and cv2.remap's reads are 15-25 % faster, the samples
    # the same.
    Pu, Pv = P
    shape = np.broadcast_shapes(Pu.shape, np.shape(d))
    u = np.empty(shape, np.float32)
    np.subtract(Pu, d, out=u, casting="unsafe")
    v = np.empty(shape, np.float32)
    v[...] = Pv.astype(np.float32)
    return u, v


def _band_points(centre_p: np.ndarray, centre_d: np.ndarray, cn: np.ndarray, s: np.ndarray,
                 r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points ``centre_p + s centre_d + r cn`` of a band, ``s`` (...,) along it and ``r`` (n_r,) across:
    their ``u`` and ``v``, float64 arrays of shape (..., n_r).

    Each coordinate on its own, in the order written: the values of the same
    sum of (..., 2) arrays, several times faster (numpy's broadcast loop over
    a last axis of 2: :func:`_grid_points`).
    """
    return tuple(centre_p[k] + s[..., None] * centre_d[k] + r * cn[k] for k in (0, 1))


def _zncc_template(L: np.ndarray) -> tuple:
    """The template's own part of :func:`_zncc_batch` for templates ``L`` (K, M): computed once where the
    same templates meet two sets of shifts (the coarse search's two passes)."""
    fL = np.isfinite(L)
    Lz = np.where(fL, L, 0.0)
    return fL, fL.sum(1), bool(fL.all()), Lz, Lz.sum(1)[:, None], (Lz * Lz).sum(1)[:, None]


def _zncc_batch(L: np.ndarray, R: np.ndarray, template: tuple | None = None) -> np.ndarray:
    """:func:`_zncc_rows` of each template ``L[k]`` (K, M) against ``R[k]`` (K, N, M), at once: (K, N).

    ``template``: :func:`_zncc_template` of ``L``, when already computed."""
    fL, nL, all_fL, Lz, sL, sLL = template if template is not None else _zncc_template(L)
    R_in = R
    R = np.asarray(R, float)
    # All of R finite (the usual case) is all its row sums finite: the
    # samples are grey levels or NaN (outside the image), so no sum of them
    # overflows.
    sR = R.sum(2)
    if math.isfinite(float(sR.sum())):
        # Nothing missing on the right: the template's own sums once per
        # template, not once per shift (the same values).
        n = np.broadcast_to(nL.astype(float)[:, None], R.shape[:2])
        Rz = R if all_fL else np.where(fL[:, None, :], R, 0.0)
        # Sums of products by einsum and BLAS, without (K, N, M) temporaries
        # (5x faster on the coarse search's 250k samples; they differ from
        # pairwise sums by ~1e-15 relative).
        sR = sR if all_fL else Rz.sum(2)
        sRR, sLR = np.einsum("knm,knm->kn", Rz, Rz), np.matmul(Rz, Lz[:, :, None])[..., 0]
    else:
        # Some right samples missing (a shift past the image's side): the
        # sums over the samples finite on both sides. The right's as above,
        # with the missing samples zeroed in place (our float64 copy). The
        # template's count and sums: a row with nothing missing has the
        # template's own (as above); only the others (a fifth of the rows
        # in the slow runs' wide bands, whose shifts reach past the image's
        # side for part of the band) take them per row, as the product of
        # their mask with [1, L, L^2] (zero where the template is missing).
        # The whole rows' template sums in another order than that product:
        # the ZNCCs equal to ~1e-12 (these calls 1.5x faster: the mask's
        # float copy and its product were most of them).
        miss = np.isnan(R)
        whole = ~miss.any(axis=2)  # (K, N) rows with every right sample
        if R is R_in:
            R = R.copy()
        np.copyto(R, 0.0, where=miss)
        if not all_fL:
            np.copyto(R, 0.0, where=~fL[:, None, :])
        Rz = R
        T = np.stack([fL.astype(float), Lz, Lz * Lz])  # (3, K, M): the mask's products' factors
        # The whole rows' template sums in float64, as the product's (not the
        # template's own: a float32 template's are float32 sums, 1e-5 off).
        n, sL, sLL = np.repeat(T.sum(2)[:, :, None], R.shape[1], axis=2)
        T3 = T.transpose(1, 2, 0)  # (K, M, 3)
        for k in np.flatnonzero(~whole.all(axis=1)):
            part = np.flatnonzero(~whole[k])
            ok = ~miss[k, part] if all_fL else fL[k] & ~miss[k, part]
            n[k, part], sL[k, part], sLL[k, part] = (ok.astype(float) @ T3[k]).T
        if all_fL:
            # The whole rows' sums are those taken above (each row's sum is its own).
            rows = np.nonzero(~whole)
            sR = np.where(whole, sR, 0.0)
            sR[rows] = Rz[rows].sum(1)
        else:
            sR = Rz.sum(2)
        sRR, sLR = np.einsum("knm,knm->kn", Rz, Rz), np.matmul(Rz, Lz[:, :, None])[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sLR - sL * sR / n
        vL = sLL - sL * sL / n
        vR = sRR - sR * sR / n
        z = cov / np.sqrt(vL * vR)
    z[(n < 0.5 * nL[:, None]) | (n < 10)] = np.nan
    return z


#: A chunk's subpixel disparity is accepted within this much of its integer start, px (:func:`match_band`).
CHUNK_REACH_PX = 1.5

#: The coarse band search samples a band at most this many offsets across it (every 0.5 px up to 16 px
#: wide, evenly spread on a wider band): what is seen nearer is wider in px and its texture coarser in px
#: alike, so a fixed count across keeps the same detail (:func:`match_band`). A band 30-110 px wide
#: (pairs that are no member at 1 m) took 60-220 columns and 1-3 ms a search.
COARSE_ACROSS_SAMPLES = 33

#: ``match_band``'s early stop (``below``) searches in two batches only where the first pass samples this many
#: points or more (a band 500 px long and about 10 px wide over a 60-disparity prior); under that, the overhead of a
#: second batch (about 0.2 ms) costs more than the sections it can save.
EARLY_STOP_MIN_SAMPLES = 100_000


def match_band(left: np.ndarray, right: np.ndarray, right_gx: np.ndarray, right_gy: np.ndarray,
               centre_p: np.ndarray,
               centre_d: np.ndarray, s_range: tuple[float, float], half_width_px: float,
               params: RobustParams = RobustParams(), d_range: tuple[float, float] | None = None,
               exclude_centre_px: float = 0.0, coarse_only: bool = False,
               head_radius_px: float = 0.0,
               give_up: Callable[[np.ndarray, np.ndarray], bool] | None = None,
               below: float | None = None) -> BandMatch:
    """Disparity along a band of the rectified pair.

    1. Coarse: ZNCC of the whole band (every 4th px along it, every 0.5 px
       across it or ``COARSE_ACROSS_SAMPLES`` offsets on a wider band)
       against the right image shifted by each integer disparity of
       ``d_range``.
    2. Fine, per chunk of ``params.chunk_px`` along the band: Gauss-Newton on
       ``L(x) = a R(x - d) + b`` (gain and offset absorb the view-dependent
       shine of the metal), three steps from the coarse disparity. The
       disparity's standard error follows from the residual and the
       horizontal gradient energy of the chunk; a chunk whose edges run
       along the rows has no horizontal gradient and is rejected.

    Parameters
    ----------
    left, right : ndarray, shape (H, W), float32
        Rectified (smoothed) grey images.
    right_gx, right_gy : ndarray, shape (H, W), float32, or None
        d/du and d/dv of ``right`` (per px); unused (may be None) with
        ``coarse_only``.
    centre_p, centre_d : ndarray, shape (2,)
        A point and the unit direction of the band's centre line, left px.
    s_range : (float, float)
        Extent of the band along ``centre_d`` from ``centre_p``, px.
    half_width_px : float
        Half the band's width across the line, px.
    params : RobustParams
    d_range : (float, float), optional
        Coarse search range, px; default ``params.min/max_disparity_px``.
    exclude_centre_px : float
        Leave out of the fine match the strip within this distance of the
        centre line (where screw heads are), px.
    coarse_only : bool
        Stop after the coarse stage (no chunk disparities).
    head_radius_px : float
        Radius of a screw head in the image, px. Above 0 (the face's inside),
        the heads are found against the face beside them at the same place
        along the band and left out with their halo (:func:`_mask_heads`);
        0 (a band with its edges) leaves out the grey levels far from the
        band's median.
    give_up : callable, optional
        Called once the chunks' integer search ranges are known (after the
        coarse stage) as ``give_up(ends, d_px)``: ``ends`` (K, 2, 2) the end
        points of each chunk's stretch of the centre line (rectified left
        px; a chunk's point lies between them) and ``d_px`` (K,) a disparity
        it cannot be accepted at or above (each chunk is searched within
        ``params.chunk_search_px`` of the sections' line and kept within
        1.5 px of its integer start); if it answers False, called again once
        the chunks' integer disparities are known, with the chunks that have
        one (a chunk without is never accepted; none left is giving up) and
        1.5 px above each. True stops there, without chunk
        disparities and with ``extras["given_up"]`` True: the locator's test
        of whether a band can be nearer than some depth, without measuring it.
    below : float, optional
        Only whether the band's score (``coarse_zncc``, the median of the
        sections' peaks) reaches this much is wanted where it does not: the
        coarse stage searches a strict majority of the sections first and
        stops there when enough of them peak under ``below`` for the median
        to be under it whatever the rest give (in a search of
        ``EARLY_STOP_MIN_SAMPLES`` samples or more; a smaller one is one
        batch). That result has ``coarse_zncc`` and ``coarse_disparity``
        NaN, ``extras["below"]`` True, and ``extras["finish"]`` a function
        that searches the other sections and returns the full coarse result
        (the locator's reason for a band rejected, quoted only when nothing
        is found). The wide bands of pairs that are no member (another
        member's edge and a channel's, 30-70 px apart) span 60-150
        disparities: this saves 25-40 % of those that fail (2 or 3 of 4 or 5
        sections searched).

    Returns
    -------
    BandMatch
        ``disparity`` NaN for rejected chunks; ``extras["sigma"]`` the
        standard errors, px.
    """
    cn = np.array([-centre_d[1], centre_d[0]])
    s0, s1 = s_range
    lo, hi = d_range if d_range is not None else (params.min_disparity_px, params.max_disparity_px)
    empty = BandMatch(np.zeros((0, 2)), np.zeros(0), np.zeros(0), float("nan"), float("nan"),
                      extras={"sigma": np.zeros(0), "aperture": np.zeros(0)})
    r = np.arange(-half_width_px, half_width_px + 1e-9, 0.5)
    rc = r if len(r) <= COARSE_ACROSS_SAMPLES else np.linspace(-half_width_px, half_width_px, COARSE_ACROSS_SAMPLES)
    # Coarse: sections of ``section_px`` (the disparity changes along a member
    # seen obliquely), each against every integer disparity of the range;
    # the band's score is the median of the sections' peaks.
    ds = np.arange(np.floor(lo), np.ceil(hi) + 1e-9, 1.0)
    if len(ds) < 3:
        return empty
    nsec = max(1, int(round((s1 - s0) / params.section_px)))
    sec_edges = np.linspace(s0, s1, nsec + 1)
    # Every ``coarse_step_px``-th disparity first, then the integers around
    # the best of them (a band blurred by 1 px has a ZNCC peak several px
    # wide, so the peak is not stepped over).
    step = max(1, int(params.coarse_step_px))
    ds1 = ds[::step]
    secs = [np.arange(a0, a1 + 1e-9, params.coarse_along_px) for a0, a1 in zip(sec_edges[:-1], sec_edges[1:])]

    def sections(idx: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """The best disparity and its ZNCC (NaN where none) of the sections ``idx``, (len(idx),) each."""
        sub = [secs[i] for i in idx]
        if len({len(sc) for sc in sub}) == 1:
            # Sections of equal length at once (the same samples and row sums
            # as one section at a time): the first pass, then the integers
            # beside each section's best (clipped to the range: a repeated
            # disparity at its ends gives the same sample and leaves the
            # first best first).
            SC = np.stack(sub)
            Pc = tuple(c.reshape(len(idx), -1) for c in _band_points(centre_p, centre_d, cn, SC, rc))
            Lc = sample_image(left, Pc)
            tmpl = _zncc_template(Lc)
            Pc1 = (Pc[0][:, None], Pc[1][:, None])
            z1 = _zncc_batch(Lc, sample_image(right, _shifted(Pc1, ds1[None, :, None])), tmpl)
            fin1 = np.isfinite(z1).any(axis=1)
            k1 = np.argmax(np.where(np.isnan(z1), -np.inf, z1), axis=1)
            rows = np.arange(len(idx))
            if step == 1:
                return np.where(fin1, ds1[k1], np.nan), np.where(fin1, z1[rows, k1], np.nan)
            ds2 = np.clip(ds1[k1][:, None] + np.arange(1 - step, step)[None, :], ds[0], ds[-1])
            z2 = _zncc_batch(Lc, sample_image(right, _shifted(Pc1, ds2[:, :, None])), tmpl)
            k2 = np.argmax(np.where(np.isnan(z2), -np.inf, z2), axis=1)
            hit = fin1 & np.isfinite(z2).any(axis=1)
            return np.where(hit, ds2[rows, k2], np.nan), np.where(hit, z2[rows, k2], np.nan)
        out_d, out_z = [], []
        for sc in sub:
            Pc = tuple(c.reshape(1, -1) for c in _band_points(centre_p, centre_d, cn, sc, rc))
            Lc = sample_image(left, Pc)[0]
            z = _zncc_rows(Lc, sample_image(right, _shifted(Pc, ds1[:, None])))
            dsk = ds1
            if np.any(np.isfinite(z)) and step > 1:
                k = int(np.nanargmax(z))
                dsk = ds[(ds >= ds1[k] - step + 1) & (ds <= ds1[k] + step - 1)]
                z = _zncc_rows(Lc, sample_image(right, _shifted(Pc, dsk[:, None])))
            if np.any(np.isfinite(z)):
                k = int(np.nanargmax(z))
                out_d.append(float(dsk[k]))
                out_z.append(float(z[k]))
            else:
                out_d.append(np.nan)
                out_z.append(np.nan)
        return np.array(out_d, float), np.array(out_z, float)

    def scored(sec_d: np.ndarray, sec_z: np.ndarray) -> BandMatch:
        """The coarse result of the sections' peaks (``empty`` where none matches)."""
        if not np.any(np.isfinite(sec_z)):
            return empty
        # The medians of the finite values (np.nanmedian's, without its overhead).
        fin = np.isfinite(sec_z)
        good_sec = fin & (sec_z >= params.min_band_zncc)
        return BandMatch(np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                         float(_median(sec_d[good_sec] if good_sec.any() else sec_d[np.isfinite(sec_d)])),
                         float(_median(sec_z[fin])), extras={"sigma": np.zeros(0), "aperture": np.zeros(0),
                                                             "sections": (sec_d, sec_z)})

    # With ``below``: first the fewest sections that can decide the median
    # (a strict majority), the rest only where they do not; a search too
    # small for the second batch's overhead to pay is one batch.
    small = nsec * len(ds1) * len(rc) * len(secs[0]) < EARLY_STOP_MIN_SAMPLES
    first = list(range(nsec)) if below is None or small else list(range(nsec // 2 + 1))
    sec_d, sec_z = sections(first)
    if len(first) < nsec:
        rest = list(range(len(first), nsec))
        fin = np.isfinite(sec_z)
        if np.sum(fin & (sec_z < below)) >= (fin.sum() + len(rest)) // 2 + 1:
            # The median is under ``below`` whatever the other sections give
            # (were some of them without a match, fewer would be needed).

            def finish() -> BandMatch:
                d2, z2 = sections(rest)
                return scored(np.concatenate([sec_d, d2]), np.concatenate([sec_z, z2]))

            return BandMatch(np.zeros((0, 2)), np.zeros(0), np.zeros(0), float("nan"), float("nan"),
                             extras={"sigma": np.zeros(0), "aperture": np.zeros(0), "below": True,
                                     "finish": finish})
        d2, z2 = sections(rest)
        sec_d, sec_z = np.concatenate([sec_d, d2]), np.concatenate([sec_z, z2])
    got = scored(sec_d, sec_z)
    if coarse_only or not (got.coarse_zncc >= params.min_band_zncc):
        return got
    coarse, coarse_z = got.coarse_disparity, got.coarse_zncc
    good_sec = np.isfinite(sec_z) & (sec_z >= params.min_band_zncc)
    # The member's disparity is smooth along it: fit a line to the good
    # sections' disparities (position along the band -> disparity).
    sec_mid = 0.5 * (sec_edges[:-1] + sec_edges[1:])
    if good_sec.sum() >= 2:
        slope, icpt = np.polyfit(sec_mid[good_sec], sec_d[good_sec], 1)
    else:
        slope, icpt = 0.0, coarse
    # Fine, per chunk (equal-length chunks, all solved at once).
    nchunk = max(1, int((s1 - s0) // params.chunk_px))
    clen = (s1 - s0) / nchunk
    sf = np.arange(0.0, clen, 1.0)
    starts = s0 + clen * np.arange(nchunk)
    # Each chunk's integer disparity is searched around the sections' line,
    # and its subpixel one kept within reach_px of that start.
    dk = np.arange(-params.chunk_search_px, params.chunk_search_px + 1e-9, 1.0)
    pred = np.round(icpt + slope * (starts + 0.5 * clen))
    reach_px = CHUNK_REACH_PX
    ends = centre_p + np.stack([starts, starts + clen], axis=1)[:, :, None] * centre_d
    given_up = BandMatch(np.zeros((0, 2)), np.zeros(0), np.zeros(0), coarse, coarse_z,
                         extras={"sigma": np.zeros(0), "aperture": np.zeros(0), "given_up": True})
    if give_up is not None and give_up(ends, pred + dk[-1] + reach_px):
        return given_up
    S = starts[:, None] + sf[None, :]  # (K, n_s)
    P = tuple(c.reshape(nchunk, -1) for c in _band_points(centre_p, centre_d, cn, S, r))  # u, v (K, n_s * n_r)
    Lf = sample_image(left, P).astype(float)  # (K, M)
    # Screw heads protrude below the face (and are its strongest texture):
    # leave the interior's outlying grey levels (heads, their recesses,
    # glints) out, so the disparity is the face's own.
    rr = np.broadcast_to(np.abs(r)[None, None, :], (nchunk, len(sf), len(r))).reshape(nchunk, -1)
    inner = rr < half_width_px - 2.5
    # The screws sit on the face's centre line: their heads stand proud of
    # the face by several mm (0.5 px of disparity at 1 m), so the central
    # strip they occupy is left out.
    Lf = np.where(rr < exclude_centre_px, np.nan, Lf)
    if head_radius_px > 0:
        Lf = _mask_heads(Lf.reshape(nchunk * len(sf), len(r)), head_radius_px, params).reshape(nchunk, -1)
    elif inner.any():
        vals = Lf[inner & np.isfinite(Lf)]
        if len(vals) > 20:
            med = _median(vals)
            mad = 1.4826 * _median(np.abs(vals - med)) + 1.0
            out = inner & (np.abs(Lf - med) > params.outlier_mad * mad)
            if params.outlier_halo_px > 0 and out.any():
                # The blurred halo of a head (or glint) is not the face either.
                import cv2

                ks, kr = int(round(params.outlier_halo_px)), int(round(2 * params.outlier_halo_px))
                o = out.reshape(nchunk * len(sf), len(r)).astype(np.uint8)
                o = cv2.dilate(o, np.ones((2 * ks + 1, 2 * kr + 1), np.uint8))
                out = o.reshape(nchunk, -1).astype(bool)
            Lf = np.where(out, np.nan, Lf)
    # Integer disparity per chunk (the member's depth varies along it): ZNCC
    # over the whole range on every 2nd sample.
    Psub, Lsub = (P[0][:, None, ::2], P[1][:, None, ::2]), Lf[:, ::2]
    d_int = np.full(nchunk, np.nan)
    shifts = pred[:, None] + dk[None, :]  # (K, nd)
    Qs = _shifted(Psub, shifts[:, :, None])
    Rk = sample_image(right, Qs)
    Zk = _zncc_batch(Lsub, Rk)
    Zn = np.where(np.isnan(Zk), -np.inf, Zk)  # nanmax / nanargmax of each row
    kbest = np.argmax(Zn, axis=1)
    zbest = Zn[np.arange(nchunk), kbest]
    hit = np.isfinite(Zk).any(axis=1) & (zbest >= params.min_zncc)
    d_int[hit] = shifts[np.flatnonzero(hit), kbest[hit]]
    # Asked again with each chunk's integer disparity (a chunk is accepted
    # only within reach_px of it, and one without is not): a band whose
    # integer search reached the depths asked about but found its chunks
    # farther gives up before the Gauss-Newton steps, most of the match.
    if give_up is not None and (not hit.any() or give_up(ends[hit], d_int[hit] + reach_px)):
        return given_up
    d = np.where(np.isfinite(d_int), d_int, pred)
    good = np.zeros(nchunk, dtype=bool)
    for _ in range(5):
        Q = _shifted(P, d[:, None])
        Rv = sample_image(right, Q).astype(float)
        Rx = sample_image(right_gx, Q).astype(float)
        ok = np.isfinite(Lf) & np.isfinite(Rv) & np.isfinite(Rx)
        n = ok.sum(1)
        # Least squares per chunk: L = a R + b - c Rx with c = a * delta.
        A = np.stack([np.where(ok, Rv, 0), ok.astype(float), np.where(ok, -Rx, 0)], axis=2)  # (K, M, 3)
        y = np.where(ok, Lf, 0)
        At = A.transpose(0, 2, 1)  # batched BLAS products: 5x faster than einsum's loops here
        N = At @ A
        g = (At @ y[:, :, None])[..., 0]
        good = (n >= 30) & (np.abs(np.linalg.det(N)) > 1e-9) & np.isfinite(d_int)
        x = np.zeros((nchunk, 3))
        if good.any():
            x[good] = np.linalg.solve(N[good], g[good][..., None])[..., 0]
        a = np.where(good, x[:, 0], 1.0)
        good &= a > 0.2  # the face may shine differently in the two views, but not invert
        den = np.where(good, a, 1.0)
        delta = np.clip(np.where(good, x[:, 2] / den, 0.0), -1.0, 1.0)
        d = d + delta
        if np.all(np.abs(delta[good]) < 0.01):
            break
    # The standard error from the last step's residual and normal equations.
    res = y - (A @ x[:, :, None])[..., 0]
    var = (np.where(ok, res, 0) ** 2).sum(1) / np.maximum(n - 3, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        Ninv = np.linalg.inv(np.where(good[:, None, None], N, np.eye(3)))
        sigma = np.where(good, np.sqrt(var * np.abs(Ninv[:, 2, 2])) / den, np.inf)
    # Aperture term: a row offset dv between the rectified images (calibration
    # error) moves the disparity of the chunk by dv * sum(Rx Ry) / sum(Rx^2):
    # cot(t) for an edge at angle t to the rows, about 0 for a screw head.
    Q = _shifted(P, d[:, None])
    Ry = sample_image(right_gy, Q).astype(float)
    okr = ok & np.isfinite(Ry)
    sxx = np.where(okr, Rx * Rx, 0).sum(1)
    sxy = np.where(okr, Rx * Ry, 0).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        aperture = np.abs(sxy) / sxx
    sigma = np.sqrt(sigma ** 2 + (params.epipolar_sigma_px * aperture) ** 2)
    # ZNCC at the final disparity, for the record and a sanity gate (every
    # chunk at once over its samples ``ok``: sums in another order than one
    # chunk at a time, equal to ~1e-16).
    with np.errstate(invalid="ignore", divide="ignore"):
        a_ = np.where(ok, Lf - np.where(ok, Lf, 0).sum(1, keepdims=True) / n[:, None], 0.0)
        b_ = np.where(ok, Rv - np.where(ok, Rv, 0).sum(1, keepdims=True) / n[:, None], 0.0)
        den_ = np.sqrt(np.einsum("km,km->k", a_, a_) * np.einsum("km,km->k", b_, b_))
        zncc = np.where((n >= 30) & (den_ > 0), np.einsum("km,km->k", a_, b_) / den_, np.nan)
    accept = good & (sigma < params.max_sigma_px) & (zncc >= params.min_zncc) & (np.abs(d - d_int) < reach_px)
    # Where along the chunk the disparity was measured: the centroid of the
    # horizontal gradient energy (the chunk's middle for an edge, the screw
    # head where a head carries it); the disparity varies along the member.
    Sm = np.repeat(S[:, :, None], len(r), axis=2).reshape(nchunk, -1)
    wgt = np.where(okr, Rx * Rx, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        s_meas = (wgt * Sm).sum(1) / wgt.sum(1)
    s_meas = np.where(np.isfinite(s_meas), s_meas, starts + 0.5 * clen)
    uv = centre_p + s_meas[:, None] * centre_d
    return BandMatch(uv, np.where(accept, d, np.nan), zncc, coarse, coarse_z, extras={"sigma": sigma, "aperture": aperture})


def find_partner_edges(edge: EdgeLine, gx: np.ndarray, gy: np.ndarray, offset_range_px: tuple[float, float],
                       params: RobustParams = RobustParams()) -> list[EdgeLine]:
    """Edges parallel to ``edge``, of the opposite polarity, searched along its normal.

    The Hough seeds of :func:`find_edges` are the strongest lines of the whole
    image; a member's dim edge (a face of low contrast against the slab, or one
    whose edge is broken by a crossing duct) may not be among them, while its
    other edge is. Knowing where to look, its partner is found directly: the
    normal gradient is sampled on lines parallel to ``edge`` at offsets
    ``offset_range_px`` (along ``edge.n``, either sign), every offset that is
    a local gradient maximum of the partner's polarity in enough of those
    samples becomes a seed, and the seed is refined like any edge
    (:func:`refine_edge`: subpixel maxima within ``params.search_px``, a TLS
    line, its extent the longest run with gaps under ``params.merge_gap_px``).

    Parameters
    ----------
    edge : EdgeLine
        The edge found (rectified left px).
    gx, gy : ndarray, shape (H, W), float32
        Gradients of the rectified left image (the edge stage's smoothing).
    offset_range_px : (float, float)
        Signed offsets along ``edge.n`` searched, px (lo < hi); offsets within
        ``params.width_px_range[0]`` of the edge are never searched.
    params : RobustParams

    Returns
    -------
    list of EdgeLine
        Refined partner edges, at least ``0.5 * params.min_edge_px`` long,
        straighter than ``params.max_edge_residual_px`` and of contrast
        ``params.min_contrast`` or more; nearest the edge first. At most
        ``params.max_partners_per_side`` on each side.
    """
    sides = _partner_sides(_partner_seeds(edge, gx, gy, offset_range_px, params))
    while _refine_partner_sides(sides, gx, gy, params):
        pass
    return _side_partners(edge, sides)


def _partner_grid(edge: EdgeLine, offset_range_px: tuple[float, float], params: RobustParams):
    """Offsets ``r`` (px, along ``edge.n``), positions ``s`` (px, along ``edge.d``) and the maps ``(u, v)`` of
    their points (each (len(s), len(r)), float32: :func:`_grid_points`), where :func:`_partner_seeds` samples;
    None when too few."""
    lo, hi = offset_range_px
    step_r = 1.0
    r = np.arange(np.floor(lo), np.ceil(hi) + 1e-9, step_r)
    r = r[np.abs(r) >= params.width_px_range[0]]
    s = np.arange(edge.s0, edge.s1 + 1e-9, params.seed_step_px)
    if len(r) < 3 or len(s) < 10:
        return None
    return r, s, _grid_points(edge.p, edge.d, edge.n, s, r)


def _partner_seeds(edge: EdgeLine, gx: np.ndarray, gy: np.ndarray, offset_range_px: tuple[float, float],
                   params: RobustParams, sampled=None) -> list[tuple[float, float, Callable[[], EdgeLine]]]:
    """The seeds of :func:`find_partner_edges`, unrefined: (side, offset along ``edge.n`` (px), a function that
    makes the seed), each side nearest ``edge`` first (most are never refined: the seed's contrast is measured
    only when it is).

    ``sampled``: ``(r, s, Gx, Gy)``, the grid of :func:`_partner_grid` and ``gx``, ``gy`` at its points,
    when already sampled (the partner search samples the grids of several edges at once)."""
    if sampled is None:
        grid = _partner_grid(edge, offset_range_px, params)
        if grid is None:
            return []
        r, s, P = grid
        Gx, Gy = sample_image(gx, P), sample_image(gy, P)
    else:
        r, s, Gx, Gy = sampled
    # The partner's own normal is -edge.n (the face lies between the two,
    # brighter or darker than both sides).
    h = -(Gx * edge.n[0] + Gy * edge.n[1])
    h = np.where(np.isfinite(h), h, -np.inf)
    # A sample supports an offset where it is the row's local maximum within
    # +-1 px and an edge (``min_contrast``); offsets within 1 px of each
    # other pool their support (a partner 0.2 deg off parallel drifts by 1 px
    # over 300 px of edge).
    # Padded by hand: np.pad's own overhead (30 us) was a fifth of this function's time per edge.
    hp = np.full((h.shape[0], h.shape[1] + 2), -np.inf)
    hp[:, 1:-1] = h
    peak = (h >= hp[:, :-2]) & (h >= hp[:, 2:]) & (h > params.min_contrast)
    cnt = peak.sum(0).astype(float)
    support = cnt + np.concatenate([[0.0], cnt[:-1]]) + np.concatenate([cnt[1:], [0.0]])
    need = 0.5 * params.min_edge_px / params.seed_step_px
    sp = np.concatenate(([-1.0], support, [-1.0]))
    local = (support >= need) & (support >= sp[:-2]) & (support > sp[2:])

    def seed(k: int) -> EdgeLine:
        rows = peak[:, max(0, k - 1):k + 2].any(axis=1)
        contrast = float(_median(np.max(h[rows, max(0, k - 1):k + 2], axis=1)))
        return EdgeLine(edge.p + r[k] * edge.n, edge.d.copy(), -edge.n, edge.s0, edge.s1,
                        float(rows.sum() * params.seed_step_px), contrast)

    out = []
    for side in (1.0, -1.0):
        ks = [int(k) for k in np.flatnonzero(local & (np.sign(r) == side))]
        ks.sort(key=lambda k: abs(r[k]))
        out.extend((side, float(r[k]), functools.partial(seed, k)) for k in ks)
    return out


@dataclass
class _PartnerSide:
    """One side of an edge in the partner search: its seeds nearest the edge first (offset along the edge's
    normal, px, and the function that makes the seed), how many were refined (``nxt``) in how many rounds,
    and the partners taken."""

    seeds: list[tuple[float, Callable[[], EdgeLine]]]
    nxt: int = 0
    rounds: int = 0
    chosen: list[EdgeLine] = field(default_factory=list)


def _partner_sides(seeds: list[tuple[float, float, Callable[[], EdgeLine]]]) -> list[_PartnerSide]:
    """The two sides (``+edge.n``, ``-edge.n``) of :func:`_partner_seeds`' seeds."""
    return [_PartnerSide([(r, mk) for sd, r, mk in seeds if sd == side]) for side in (1.0, -1.0)]


def _side_partners(edge: EdgeLine, sides: list[_PartnerSide]) -> list[EdgeLine]:
    """The partners taken on both sides of ``edge``, nearest it first."""
    return sorted(sides[0].chosen + sides[1].chosen, key=lambda e: abs(edge.offset(e.p[None])[0]))


def _lacks(side: _PartnerSide, params: RobustParams) -> bool:
    """Whether the side may still take a partner (it lacks some and has seeds left)."""
    return len(side.chosen) < params.max_partners_per_side and side.nxt < len(side.seeds)


def _refine_partner_sides(sides: list[_PartnerSide], gx: np.ndarray, gy: np.ndarray, params: RobustParams) -> bool:
    """One round of the partner refinement of ``sides``; False when none of them had anything to refine.

    On each side the seeds are refined nearest the edge first until
    ``params.max_partners_per_side`` pass (what a loop over the seeds one by
    one does), but in rounds: a side's round ``k`` refines, in one batch with
    the other sides (:func:`refine_edges`), ``2**k`` times as many further
    seeds as it still lacks partners (a side whose seeds keep failing costs
    a few rounds, not one per seed; the seeds refined beyond those a
    one-by-one loop would reach are not used).
    """
    asked: list[tuple[_PartnerSide, Callable[[], EdgeLine]]] = []
    for sd in sides:
        if not _lacks(sd, params):
            continue
        lack = params.max_partners_per_side - len(sd.chosen)
        k = min(len(sd.seeds), sd.nxt + (lack << sd.rounds))
        asked.extend((sd, mk) for _, mk in sd.seeds[sd.nxt:k])
        sd.nxt, sd.rounds = k, sd.rounds + 1
    if not asked:
        return False
    for (sd, _), e in zip(asked, refine_edges([mk() for _, mk in asked], gx, gy, params)):
        if (len(sd.chosen) < params.max_partners_per_side and e is not None and e.length >= 0.5 * params.min_edge_px
                and e.residual_px <= params.max_edge_residual_px and e.contrast >= params.min_contrast):
            sd.chosen.append(e)
    return True


#: The lazy partner search (:class:`PartnerPairs`) searches, in each wave, what can lie within this much of the
#: nearest pair still unsearched, px: few rounds of refinement, each of a few seeds per side.
PARTNER_WAVE_PX = 24.0


def _reach_px(params: RobustParams, sc: float, c0: float, s0: float, s1: float, o_lo: float, o_hi: float) -> float:
    """Lower bound (px) on the distance of the image centre from the centre segment of a pair of an edge, or of
    a pair that repeats it (:class:`PartnerPairs`), in the edge's frame.

    The centre is at ``sc`` along the edge and ``c0`` along its normal; the
    pair's partner comes from seeds at offsets (px, along the normal) whose
    halves lie between ``o_lo`` and ``o_hi``. Across: the partner's samples
    are within ``search_px`` of its seed's line, and it is parallel to the
    edge within ``pair_angle_deg`` (else it is no pair); its line is taken
    within ``2 search_px`` of the seed's (a fitted line's ends may leave the
    strip of its samples), so the centre line is within ``search_px`` of half
    the seed's offset, plus 2 px (the bisector's construction, and to
    spare). Along: the centre segment lies within the edge's extent, but for
    the half-angle between the two directions over half the widest pair,
    plus 1.5 px. A pair that repeats it has its centre segment within 1 px
    of its centre line and its ends within a fifth of its length (at most
    the edge's) of its ends: widened along by that fifth and across by 1 px
    plus what the centre line's slope to the edge (half ``pair_angle_deg``
    at most: it bisects the two edges) makes of it.
    """
    tilt = math.tan(math.radians(0.5 * params.pair_angle_deg))
    a = 0.5 * params.width_px_range[1] * math.sin(math.radians(0.5 * params.pair_angle_deg)) + 1.5
    m = params.search_px + 2.0
    ext = 0.2 * (s1 - s0 + 2.0 * a) + 1.0
    a, m = a + ext, m + 1.0 + ext * tilt
    da = max(0.0, s0 - a - sc, sc - s1 - a)
    dc = max(0.0, o_lo - m - c0, c0 - o_hi - m)
    return math.hypot(da, dc)


def find_partner_pairs(edges: list[EdgeLine], gx: np.ndarray, gy: np.ndarray, centre: np.ndarray,
                       max_dist_px: float, known: list[Pair] | tuple = (),
                       params: RobustParams = RobustParams(), max_line_px: float | None = None) -> list[Pair]:
    """Every pair of :class:`PartnerPairs` (the whole search), nearest ``centre`` first.

    Parameters and pairs as :class:`PartnerPairs`.
    """
    return list(PartnerPairs(edges, gx, gy, centre, max_dist_px, known, params, max_line_px))


class PartnerPairs:
    """Member-like pairs of an edge near ``centre`` and a partner searched for it, nearest ``centre`` first.

    The locator's fallback when no pair of the Hough edges is verified: each
    edge that comes within ``max_dist_px + width_px_range[1] / 2`` of
    ``centre`` gets its partners (:func:`find_partner_edges`) at the offsets
    that put the pair's centre line within ``max_line_px`` of ``centre``.
    Each edge and partner must form a pair by :func:`find_pairs`, with the
    edges parallel to them, so that its "nothing between" test sees every
    long edge. A pair that repeats one of ``known`` or an earlier one (of an
    earlier edge, or nearer its edge; centre line within 1 px at both ends,
    width within 1 px, the same overlap within a fifth of its length) is
    dropped.

    An iterator, and a lazy one: the locator tries the pairs nearest first
    and stops at the first member (or after ``max_candidates``), so each pair
    is searched for only when it is asked for. An edge's partner seeds are
    sampled, and a side's seeds refined, only while a pair they can make may
    still be nearer than the pair asked for, or be one that such a pair
    repeats (a lower bound on the distance of the pairs a seed can make, from
    its offset: :func:`_reach_px`); the nearest first, in waves of
    ``PARTNER_WAVE_PX``. The pairs come out as the whole search's, in its
    order (the same partners; refined in other batches, so equal to the last
    bits of a sum).

    Parameters
    ----------
    edges : list of EdgeLine
        The edges of :func:`find_edges` (rectified left px).
    gx, gy : ndarray, shape (H, W), float32
        Their image's gradients.
    centre : ndarray, shape (2,)
        Image centre, px.
    max_dist_px : float
        Largest distance of a pair's centre segment from ``centre``, px.
    known : list of Pair
        Pairs already considered (of the Hough edges).
    params : RobustParams
    max_line_px : float, optional
        Largest distance of a pair's centre line from ``centre`` searched
        for, px (the offsets of the partners); default ``max_dist_px``.

    Yields
    ------
    Pair
        Nearest ``centre`` first, each within ``max_dist_px``.
    """

    def __init__(self, edges: list[EdgeLine], gx: np.ndarray, gy: np.ndarray, centre: np.ndarray,
                 max_dist_px: float, known: list[Pair] | tuple = (), params: RobustParams = RobustParams(),
                 max_line_px: float | None = None) -> None:
        self.edges, self.gx, self.gy, self.centre = edges, gx, gy, np.asarray(centre, float)
        self.max_dist_px, self.params = float(max_dist_px), params
        line = self.max_dist_px if max_line_px is None else float(max_line_px)
        wmax = params.width_px_range[1]
        self.cos_tol = np.cos(np.deg2rad(params.pair_angle_deg))
        # The searched edges, their offset ranges, the centre in each one's
        # frame, and the least distance any pair of theirs can have (killer's).
        self.items: list[dict] = []
        for e in edges:
            t = float(np.clip(e.along(self.centre[None])[0], e.s0, e.s1))
            if np.linalg.norm(e.p + t * e.d - self.centre) > max_dist_px + 0.5 * wmax:
                continue
            c0 = float(e.offset(self.centre[None])[0])
            lo, hi = max(-wmax, 2.0 * (c0 - line)), min(wmax, 2.0 * (c0 + line))
            if hi <= lo:
                continue
            sc = float(e.along(self.centre[None])[0])
            self.items.append(dict(e=e, rng=(lo, hi), sc=sc, c0=c0, sides=None, pairs={},
                                   reach=_reach_px(params, sc, c0, e.s0, e.s1, np.floor(lo) / 2.0, np.ceil(hi) / 2.0)))
        if edges:
            self.EP, self.ED = np.array([u.p for u in edges]), np.array([u.d for u in edges])
            self.EE = np.array([u.endpoints() for u in edges])
            self.EC = np.array([u.contrast for u in edges])
        # The known pairs' centre lines, for the repeat test of each new pair at once.
        self.known = (np.array([q.centre_p for q in known]).reshape(-1, 2),
                      np.array([q.centre_d for q in known]).reshape(-1, 2),
                      np.array([q.overlap for q in known]).reshape(-1, 2), np.array([q.width_px for q in known]))
        self.reach_of: dict[int, np.ndarray] = {}  # id(side) -> per seed, the least reach of it and those after
        self.rep_cache: dict[tuple[int, int], bool] = {}
        self.level = -np.inf  # the current wave: what can lie nearer than this is searched first
        self.emitted = 0
        self.found = 0  # batches of partners found so far (what _kept's answer depends on)
        self.kept_at: tuple = (-1, None)  # (found, _kept's answer then)

    def __iter__(self) -> PartnerPairs:
        return self

    def __next__(self) -> Pair:
        p = self.next_within(np.inf)
        if p is None:
            raise StopIteration
        return p

    def next_within(self, limit_px: float) -> Pair | None:
        """The next pair if it lies within ``limit_px`` of ``centre``, else None (and nothing emitted).

        The search goes only as far as a pair within ``limit_px`` needs (the
        locator's tries after a member is verified want only the pairs within
        ``ambiguity_px`` of it): nothing that :func:`_reach_px` puts beyond
        ``limit_px``, or beyond the pairs it may repeat, is searched for.
        """
        want = self.emitted + 1
        while True:
            lim = self._threshold(want, limit_px)
            waiting = [w for w in self._waiting() if w <= lim]
            if not waiting:
                break
            if min(waiting) > self.level:
                self.level = min(waiting) + PARTNER_WAVE_PX
            self._search(min(lim, self.level))
        kept = sorted(self._kept()[1], key=lambda pd: pd[1])  # stable: ties in the search's order
        if len(kept) < want or kept[want - 1][1] > limit_px:
            return None
        self.emitted = want
        return kept[want - 1][0]

    def _waiting(self) -> list[float]:
        """The least distances (px, killer's) of the pairs not searched for yet: of each edge not sampled and
        of each side that may still take a partner."""
        out = [it["reach"] for it in self.items if it["sides"] is None]
        out += [self._side_reach(sd) for it in self.items if it["sides"] is not None for sd in it["sides"]
                if _lacks(sd, self.params)]
        return out

    def _side_reach(self, sd: _PartnerSide) -> float:
        """Least (killer) distance of the pairs the side's unrefined seeds can still make, px."""
        return float(self.reach_of[id(sd)][sd.nxt])

    def _search(self, now: float) -> None:
        """Sample the grids of the edges whose pairs can lie within ``now`` px (in one pass: the same samples
        as one edge at a time), and refine one round of every side whose seeds can."""
        params = self.params
        fresh = [it for it in self.items if it["sides"] is None and it["reach"] <= now]
        grids = [(it, _partner_grid(it["e"], it["rng"], params)) for it in fresh]
        maps = [g[2] for _, g in grids if g is not None]
        if maps:
            cuts = np.cumsum([u.size for u, _ in maps])[:-1]
            allp = tuple(np.concatenate([m[i].reshape(-1) for m in maps]) for i in (0, 1))
            GX, GY = np.split(sample_image(self.gx, allp), cuts), np.split(sample_image(self.gy, allp), cuts)
        k = 0
        for it, g in grids:
            seeds = []
            if g is not None:
                r, s_, P = g
                sampled = (r, s_, GX[k].reshape(P[0].shape), GY[k].reshape(P[0].shape))
                seeds = _partner_seeds(it["e"], self.gx, self.gy, it["rng"], params, sampled)
                k += 1
            it["sides"] = _partner_sides(seeds)
            e = it["e"]
            for sd in it["sides"]:
                rs = [_reach_px(params, it["sc"], it["c0"], e.s0, e.s1, 0.5 * r, 0.5 * r) for r, _ in sd.seeds]
                self.reach_of[id(sd)] = np.append(np.minimum.accumulate(rs[::-1])[::-1], np.inf)
        active = [(it, sd) for it in self.items if it["sides"] is not None for sd in it["sides"]
                  if _lacks(sd, params) and self._side_reach(sd) <= now]
        before = [len(sd.chosen) for _, sd in active]
        _refine_partner_sides([sd for _, sd in active], self.gx, self.gy, params)
        new = [(it, u) for (it, sd), n in zip(active, before) for u in sd.chosen[n:]]
        if new:
            self._add_pairs(new)

    def _repeats_of(self, p: Pair, QP: np.ndarray, QD: np.ndarray, QO: np.ndarray, QW: np.ndarray) -> np.ndarray:
        """Which of the pairs (centre points ``QP`` (Q, 2), directions ``QD`` (Q, 2), overlaps ``QO`` (Q, 2),
        widths ``QW`` (Q,)) ``p`` repeats: its centre segment within 1 px of their centre line at both ends,
        its width within 1 px, its overlap within a fifth of theirs; (Q,) bool."""
        seg = p.centre_segment()
        QN = np.stack([-QD[:, 1], QD[:, 0]], axis=1)
        rel = seg[None, :, :] - QP[:, None, :]  # (Q, 2 ends, 2)
        across = np.abs(np.einsum("qej,qj->qe", rel, QN)).max(1)
        along = np.sort(np.einsum("qej,qj->qe", rel, QD), axis=1)
        return ((np.abs(p.width_px - QW) < 1.0) & (across < 1.0)
                & (np.abs(along - QO).max(1) < 0.2 * (QO[:, 1] - QO[:, 0])))

    def _repeats(self, p: Pair, qs: list[Pair]) -> list[bool]:
        """Which of the pairs ``qs`` ``p`` repeats (:meth:`_repeats_of`); remembered per two pairs, those not yet
        tested in one call."""
        cache = self.rep_cache
        miss = [q for q in qs if (id(p), id(q)) not in cache]
        if miss:
            got = self._repeats_of(p, np.array([q.centre_p for q in miss]), np.array([q.centre_d for q in miss]),
                                   np.array([q.overlap for q in miss]), np.array([q.width_px for q in miss]))
            cache.update(zip([(id(p), id(q)) for q in miss], got.tolist()))
        return [cache[(id(p), id(q))] for q in qs]

    def _add_pairs(self, new: list[tuple[dict, EdgeLine]]) -> None:
        """The pairs of each (item, new partner) and whether each passes: the "nothing between" test against
        every Hough edge, the distance, no repeat of a known pair."""
        # One find_pairs call for all, without the "between" test ([e1, its
        # new partners, e2, ...], each edge first: its rows are those of one
        # call per pair).
        group: list[EdgeLine] = []
        owner: dict[int, dict] = {}
        by_item: dict[int, list[EdgeLine]] = {}
        for it, u in new:
            by_item.setdefault(id(it), [it["e"]]).append(u)
            owner[id(u)] = it
            it["pairs"][id(u)] = None  # no pair that passes (a partner all the same: it takes its side's place)
        for grp in by_item.values():
            group += grp
        self.found += 1
        cand = [p0 for p0 in find_pairs(group, self.params, between_test=False)
                if id(p0.b) in owner and owner[id(p0.b)]["e"] is p0.a]
        if not cand:
            return
        # The edges a pair's "nothing between" test counts: the other Hough
        # edges parallel to its edge whose point is inside its band
        # (find_pairs' test of the pair among [e, partner, those edges]).
        CD, CP = np.array([p.centre_d for p in cand]), np.array([p.centre_p for p in cand])
        W = np.array([p.width_px for p in cand])
        LO, HI = np.array([p.overlap for p in cand]).T
        own = np.array([[u is p.a for u in self.edges] for p in cand])
        AD = np.array([p.a.d for p in cand])
        CN = np.stack([-CD[:, 1], CD[:, 0]], axis=1)
        weaker = np.array([min(p.a.contrast, p.b.contrast) for p in cand])
        between = (~own & (np.abs(AD @ self.ED.T) >= self.cos_tol) & _counted_between(self.EC, weaker, W, self.params)
                   & (np.abs(np.einsum("pej,pj->pe", self.EP[None, :, :] - CP[:, None, :], CN))
                      < 0.5 * W[:, None] - 1.5))
        inside = _edges_inside(CD, CP, W, LO, HI, self.ED, self.EP, self.EE, self.cos_tol, between)
        for p, n_in in zip(cand, inside):
            dist = p.distance_to(self.centre)
            ok = (n_in <= 1 and dist <= self.max_dist_px
                  and not (len(self.known[3]) and self._repeats_of(p, *self.known).any()))
            owner[id(p.b)]["pairs"][id(p.b)] = (p, dist) if ok else None

    def _kept(self) -> tuple[list[tuple[Pair, float]], list[tuple[Pair, float]]]:
        """The pairs found that pass, with their distances, in the search's order (edge by edge, each edge's
        partners nearest it first), and those of them kept: not a repeat of an earlier kept one."""
        if self.kept_at[0] == self.found:
            return self.kept_at[1]
        ordered = []
        for it in self.items:
            if it["sides"] is None:
                continue
            for u in _side_partners(it["e"], it["sides"]):
                got = it["pairs"].get(id(u))
                if got is not None:
                    ordered.append(got)
        kept: list[tuple[Pair, float]] = []
        for p, d in ordered:
            if not any(self._repeats(p, [q for q, _ in kept])):
                kept.append((p, d))
        self.kept_at = (self.found, (ordered, kept))
        return ordered, kept

    def _threshold(self, want: int, cap_px: float) -> float:
        """Distance (px) beyond which no pair the search has not made can change the ``want`` nearest kept
        ones, or those of them within ``cap_px``: the ``want``-th nearest's (inf while fewer are kept) or
        ``cap_px`` if less, or that of a passing pair that one of those (or, in turn, of these) repeats."""
        ordered, kept = self._kept()
        lim = min(sorted(d for _, d in kept)[want - 1] if len(kept) >= want else np.inf, cap_px)
        if not np.isfinite(lim):
            return np.inf
        rel = [i for i, (_, d) in enumerate(ordered) if d <= lim]
        seen = set(rel)
        while rel:
            i = rel.pop()
            js = [j for j in range(i) if j not in seen]
            for j, rep in zip(js, self._repeats(ordered[i][0], [ordered[j][0] for j in js])):
                if rep:
                    seen.add(j)
                    rel.append(j)
        return max([lim] + [ordered[i][1] for i in seen])


def _mask_heads(Lf: np.ndarray, head_radius_px: float, params: RobustParams) -> np.ndarray:
    """The face's inside without its screw heads and their halo (NaN there).

    A head (a zinc or phosphate disc 9.5 mm nearer than the face: 0.56 px
    more disparity at 1 m) is told from the face by its grey level against
    the face just before and after it along the band: the running median,
    along the band, of each offset across it, over ``4 (head_radius_px + 1)
    + 1`` px (twice a head with its blur, so the heads do not move it). The
    face's shading changes along the
    member (by a factor of 2-3 over the view under the LED of case A), so a
    test against the whole band's median (the earlier rule) missed the heads
    in the face's dimmer part; and its central strip was empty on faces
    under 10 px wide (beyond about 1.2 m). A sample more than
    ``params.head_mad`` robust standard deviations from that reference is a
    head (or a glint), and every sample within
    ``head_radius_px + params.outlier_halo_px`` of it, along and across, is
    left out (the rest of the disc and the blur of both images).

    Parameters
    ----------
    Lf : ndarray, shape (S, R)
        Grey levels of the band's inside, one row per px along it, one column
        per offset across it (0.5 px apart); NaN where not sampled.
    head_radius_px : float
        A head's radius in the image, px.
    params : RobustParams

    Returns
    -------
    ndarray, shape (S, R)
        ``Lf`` with the heads and their halo NaN.
    """
    import cv2

    fin = np.isfinite(Lf)
    if fin.sum() <= 20 or len(Lf) < 3:
        return Lf
    # Each column's median of its finite values (0 where none): NaNs sort last.
    nf = fin.sum(axis=0)
    srt = np.sort(Lf, axis=0)
    cols = np.arange(Lf.shape[1])
    lo_, hi_ = np.maximum(nf - 1, 0) // 2, np.maximum(nf, 1) // 2
    fill = np.where(nf > 0, (srt[lo_, cols] + srt[np.minimum(hi_, len(Lf) - 1), cols]) / 2.0, 0.0)
    win = 4 * int(np.ceil(head_radius_px + 1.0)) + 1
    dev = Lf - _running_median(np.where(fin, Lf, fill[None, :]), win)
    vals = dev[np.isfinite(dev)]
    if len(vals) <= 20:
        return Lf
    med = _median(vals)
    mad = 1.4826 * _median(np.abs(vals - med)) + 1.0
    with np.errstate(invalid="ignore"):
        out = np.abs(dev - med) > params.head_mad * mad
    if not out.any():
        return Lf
    k = int(np.ceil(head_radius_px + params.outlier_halo_px))
    o = cv2.dilate(out.astype(np.uint8), np.ones((2 * k + 1, 4 * k + 1), np.uint8))
    return np.where(o.astype(bool), np.nan, Lf)


def _running_median(A: np.ndarray, win: int) -> np.ndarray:
    """Median of each column of ``A`` (S, R) over ``win`` (odd) rows centred on each row, the ends repeated.

    The values of ``scipy.ndimage.median_filter(A, size=(win, 1), mode="nearest")``
    (an odd window's median is one of its elements), 3-4x faster on the
    face bands (a partition of each window instead of the rank filter).
    """
    h = win // 2
    V = np.lib.stride_tricks.sliding_window_view(np.pad(A, ((h, h), (0, 0)), mode="edge").T.copy(), win, axis=1)
    return np.partition(V, h, axis=-1)[..., h].T
