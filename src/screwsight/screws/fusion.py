"""Multi-image integration: per-image candidates -> one 3D screw map (the paper's future work).

Each candidate already carries a 3D point (triangulated with the right image,
or its ray meeting the screw-head plane). :class:`ScrewTracker` follows the
screws along the pass:

1. *predict*: every screw seen so far is projected, through the camera model
   and the frame's pose, into the new image (where a screw seen in image k
   appears in image k+1) from its position on the head plane measured so
   far (:meth:`ScrewTracker.running_plane_offset`); a prediction inside the
   image counts as one *expected* view;
2. *associate*: predictions and the new candidates are matched one to one
   (Hungarian, ``scipy.optimize.linear_sum_assignment``) on pixel distance,
   within ``gate_px``; an unmatched candidate starts a new track;
3. *cluster*: after the pass, tracks whose 3D positions are closer than
   ``merge_m`` are merged (a screw lost and found again);
4. *look back* (``map_pass``): after the pass every frame is searched again
   for the screws first detected in a later frame
   (:meth:`ScrewTracker.look_back_targets`, :meth:`ScrewTracker.add_look_back`),
   and a one-view track with one weak match of its pair is searched in the other
   frames' right images (:meth:`ScrewTracker.right_view_targets`,
   :meth:`ScrewTracker.add_right_views`); last, the right images seed the
   pass-end heads whole in one left image that the left seeds missed
   (:meth:`ScrewTracker.add_seeded`);
5. *score*: ``confidence = (views / expected views) * mean NCC``: a real screw
   is found in most of the images that see it, a glint or a distractor in
   one or two of many. The map keeps screws with ``confidence >=
   min_confidence`` and either at least ``min_views`` views confirmed by
   stereo or motion parallax, or one view whose stereo pair alone places it
   on the head plane (:meth:`ScrewTracker._accept_single`).

The position of a screw: the rays of its views meet the head plane; the
plane's height is the nominal one (locator's face minus the board) corrected
by stereo -- the median over the mapped screws of their median triangulated
height (:meth:`ScrewTracker._plane_offset`); the views' points within 1.5 mm
of their median are averaged. Why not each screw's own triangulation: on a
dark phosphate head the match locks partly onto the cross recess, whose
parallax is that of a point a few mm deeper (3 mm on the simulator's heads),
while all the heads of one member share one plane (one board thickness). The approach pose for the screwdriver has
its z axis along the screw axis, taken as the member face normal pointing
into the ceiling (the direction the bit advances), x along the member.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..member import MemberEstimate
from ..transforms import invert_transform, make_transform, transform_points
from .detect import INITIAL_HEIGHT_GATE_M, THRESHOLD, Candidate, FrameDetections
from .strip import BOARD_THICKNESS_M

__all__ = ["Observation", "Track", "MappedScrew", "ScrewTracker"]


def _usable(cands: list[Candidate]) -> list[Candidate]:
    """The candidates with a finite head-plane point (the ones fusion can place)."""
    return [c for c in cands if c.p_base is not None and np.all(np.isfinite(c.p_base))]


def _left_only_rejects(dets: FrameDetections, min_ncc: float) -> list[Candidate]:
    """Our detector's left-only matches below its left-only threshold, at NCC >= ``min_ncc``: weak views.

    The right camera could not check them (``right_score`` is None: mostly
    the pass's first ~120 mm, behind the right camera's view) and they are
    below ``ScrewDetector.mono_threshold`` (0.68, 0.66 predicted), so they
    are not detections (they stay in ``dets.outside``, out of the per-image
    counts). In the fusion each is one more view of a track
    (:meth:`ScrewTracker.update`), whose motion parallax must still put it
    on the head plane (:meth:`ScrewTracker._accept`). A candidate the right
    image rejected has a right score; the paper's ``outside`` lie outside
    its strip.
    """
    if dets.method != "ours":
        return []
    return [c for c in dets.outside if c.right_score is None and c.score >= min_ncc]


@dataclass
class Observation:
    """One candidate assigned to a track, with the pose of its frame."""

    frame: int
    candidate: Candidate
    T_base_camera: np.ndarray | None = None
    #: A left-only match below the detector's left-only threshold (:func:`_left_only_rejects`):
    #: it counts as a view, but is not a detection (no prediction or look-back starts from it).
    weak: bool = False
    _ray: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)

    def ray(self, camera: object) -> tuple[np.ndarray, np.ndarray]:
        """The candidate's viewing ray in ``base``: camera centre (3,) and direction (3,) (computed once)."""
        if self._ray is None:
            _set_rays([self], camera)
        return self._ray


def _set_rays(obs: list[Observation], camera: object) -> None:
    """:meth:`Observation.ray` of several views at once (one lens inversion for all: it dominates the fusion)."""
    if not obs:
        return
    d = camera.backproject(np.array([[o.candidate.u, o.candidate.v] for o in obs]), distorted=True)
    for o, d_cam in zip(obs, d):
        T = np.asarray(o.T_base_camera, dtype=float)
        o._ray = (T[:3, 3].copy(), T[:3, :3] @ d_cam)


def _on_plane(obs: list[Observation], camera: object, origin: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(N, 3) where the views' rays meet a plane, ``base``; rows parallel to it or meeting it behind are dropped."""
    if not obs:
        return np.zeros((0, 3))
    _set_rays([o for o in obs if o._ray is None], camera)
    c, r = (np.array(a) for a in zip(*(o.ray(camera) for o in obs)))
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = ((origin - c) @ normal) / (r @ normal)
    return (c + lam[:, None] * r)[lam > 0]


@dataclass
class Track:
    """A screw followed across frames."""

    id: int
    observations: list[Observation] = field(default_factory=list)
    expected: int = 0
    position: np.ndarray | None = None
    look_back_misses: int = 0
    #: (frame, NCC, camera centre, a point on the ray) of other frames' right images that found a
    #: one-view track where its stereo pair placed it (:meth:`ScrewTracker.add_right_views`), ``base``.
    right_views: list[tuple[int, float, np.ndarray, np.ndarray]] = field(default_factory=list)
    #: ((views, plane offset, camera), point) of the last :meth:`ScrewTracker._plane_positions`:
    #: observations are only ever added, so the point holds until the next one.
    _plane_memo: tuple | None = field(default=None, repr=False, compare=False)

    def update_position(self) -> None:
        """Running position (for the predictions): median of the head-plane points."""
        pts = np.array([o.candidate.p_base for o in self.observations if o.candidate.p_base is not None]).reshape(-1, 3)
        if len(pts):
            self.position = np.median(pts, axis=0)

    def stereo_height(self, origin: np.ndarray, normal: np.ndarray) -> float | None:
        """Median height of the triangulated views above the nominal head plane, metres."""
        h = [float((o.candidate.p_stereo - origin) @ normal) for o in self.observations
             if o.candidate.p_stereo is not None]
        return float(np.median(h)) if h else None

    @property
    def views(self) -> int:
        return len({o.frame for o in self.observations})

    @property
    def detected_views(self) -> int:
        """Views that are the detector's detections (not :attr:`Observation.weak`)."""
        return len({o.frame for o in self.observations if not o.weak})

    @property
    def stereo_views(self) -> int:
        return sum(1 for o in self.observations if o.candidate.stereo)

    @property
    def mean_score(self) -> float:
        return float(np.mean([o.candidate.score for o in self.observations])) if self.observations else 0.0

    @property
    def confidence(self) -> float:
        return min(1.0, self.views / max(self.expected, 1)) * max(self.mean_score, 0.0)


@dataclass
class MappedScrew:
    """One screw of the 3D map.

    Attributes
    ----------
    id : int
        Index along the member (sorted by position along it).
    position : ndarray (3,)
        Centre of the head's visible face, ``base``, metres.
    views : int
        Images it was seen in: detected, or a weak view (:attr:`Observation.weak`).
    expected : int
        Images it projected into.
    stereo_views : int
        Views confirmed and triangulated in the right image.
    score : float
        Mean correlation of its views.
    confidence : float
        ``views / expected * score``, in [0, 1].
    axis : ndarray (3,)
        Unit screw axis, pointing into the ceiling (the bit's advance), ``base``.
    T_base_tool : ndarray (4, 4)
        Approach pose: origin at ``position``, z along ``axis``, x along the member.
    evidence : str
        What placed it in 3D: ``stereo+motion`` (several views, some
        triangulated), ``motion`` (several left-only views, motion parallax)
        or ``stereo, one view`` (one frame's pair: a screw at a pass end that
        a second look would confirm).
    """

    id: int
    position: np.ndarray
    views: int
    expected: int
    stereo_views: int
    score: float
    confidence: float
    axis: np.ndarray
    T_base_tool: np.ndarray
    evidence: str = "stereo+motion"

    def to_dict(self) -> dict:
        return {
            "id": self.id,
            "position": [round(float(x), 6) for x in self.position],
            "views": self.views,
            "expected_views": self.expected,
            "stereo_views": self.stereo_views,
            # The result file's "score" is the screw's confidence; the mean NCC beside it.
            "score": round(self.confidence, 4),
            "mean_ncc": round(self.score, 4),
            "evidence": self.evidence,
            "approach": {
                "position": [round(float(x), 6) for x in self.position],
                "axis": [round(float(x), 6) for x in self.axis],
                "T_base_tool": [[round(float(x), 6) for x in row] for row in self.T_base_tool],
            },
        }


class ScrewTracker:
    """Associates per-frame candidates into screws (see the module docstring).

    Parameters
    ----------
    member : member-like
        The member the pass follows.
    gate_px : float
        Largest distance between a prediction and a candidate, px (at 300 mm,
        8 px is 5 mm: well inside the 110 mm spacing of the screws).
    merge_m : float
        Tracks closer than this in 3D are one screw.
    min_views : int
        Views a screw needs to enter the map.
    min_confidence : float
        Confidence a screw needs to enter the map.
    min_mono_views, min_mono_confidence, mono_height_gate_m : int, float, float
        What a screw never confirmed in the right image needs instead: views,
        confidence, and a motion-parallax height within the gate of the
        head plane (:meth:`motion_height`). Two views: a screw at the pass's
        start is often detected in two of its three images; on the
        simulator's 21 passes, 3 -> 2 took the 10/m recall from 0.85-0.93 to
        0.93-0.97 and the 30/m one to 0.988, with no false screw (the
        two-view parallax height is noisier, about 4 mm at 33 mm of travel,
        but the face is 9.5 mm up and the left-only NCC threshold stays).
    edge_margin_px : float
        A prediction counts as an expected view only this far inside the image.
    board_thickness_m : float
        Nominal head plane: the member face moved this far toward the camera.
    min_plane_screws : int
        Stereo-confirmed screws needed to correct the head plane's height.
    min_predict_views : int
        Views a track needs before its position is predicted into the next
        frames (searched there with the detector's lower threshold). 1: at
        10 images per metre a screw is in view 2-3 times, and at the pass's
        end a screw seen once must be looked for again in the last frame
        (the LED's glare at the image centre weakens its match there); on
        the simulator's 21 passes this took the 10/m recall from 0.75-0.87
        to 0.85-0.93 with no false screw.
    stereo_height_gate_m : float
        A screw with stereo views must have its median triangulated height
        this close to the measured head plane.
    single_min_ncc, single_min_right_ncc, single_height_gate_m : float, float, float
        A screw seen in one image only (a pass end) enters the map on its
        stereo pair alone: left and right NCC at least these, triangulated
        within the gate of the measured head plane
        (:meth:`_accept_single`). On the simulator's passes of scenes 1-6
        the true one-view screws had 0.72-0.85 / 0.70-0.87 / <= 1.17 mm,
        the false single stereo tracks near the plane NCC <= 0.63. One of
        the two below its threshold needs another frame's right image
        (:meth:`_weak_sides`).
    look_back_min_right_ncc : float
        Right-image NCC a view found by the look-back
        (:meth:`add_look_back`) needs.
    look_back_max_misses : int
        The look-back stops following a track after this many frames in a
        row without it (most look-back targets are the face's left-only
        texture, which the right image never confirms; each look is one
        more detection of the frame).
    min_mono_travel_m : float
        Travel along the member the views of a left-only track must span
        for its motion-parallax height (:meth:`motion_height`): at 20 mm
        the height of a true head scatters by 1.2 mm (SD; worst 4.1 mm on
        the simulator's passes) against the face 9.5 mm above; 19 mm
        admits the two pass-start images of 50 images per metre.
    right_view_gate_px : float
        Largest distance, px, between a one-view track's projection into
        another frame's right image and the detector's candidate there for
        it to count as a right view (:meth:`add_right_views`). One frame's
        stereo pair places a head to ~0.4 mm (0.7 px at 290 mm); on scenes
        1-6 the true one-view screws were found within 0.7 px.
    initial_height_gate_m : float
        The detector's stereo gate around the nominal plane before the plane
        is measured (``ScrewDetector.initial_height_gate_m``): how far from
        the nominal plane the heads may lie (:meth:`gate_plane_offset`).
    weak_min_ncc : float
        The least NCC of a weak view (:meth:`update`): the detector's
        unpredicted ``threshold``. A left-only match down to it but below the
        detector's left-only threshold is a view of the track it joins or
        opens, not a detection. Why: the left-only threshold keeps the
        per-image detections clean where the right camera cannot check, but
        the face's texture matches as well as the heads there (left-only
        matches >= 2 head diameters from every screw on the arm's flights of
        scenes 1-9, 10 and 30/m: median NCC 0.66-0.69, 862 of 1538 at >=
        0.68), so the NCC does not tell them apart and the motion parallax
        does (the face 9.5 mm above the heads). With weak views, on the
        arm's and the straight flights of those passes, the left-only
        tracks of >= 2 views had motion heights within 1.5 mm of the plane
        and confidence >= 0.54 (52 true), against 858 false ones (the face's
        texture) 5.7 mm or more from it but for three of the straight
        flights' at 1.1-3.1 mm with confidence 0.22-0.26 (two views of five
        or six: ``min_mono_confidence`` rejects them). The true heads at the
        pass's start at night, at the image border, matched at 0.640-0.674
        in one of their two or three images (scenes 3, 4, 7, 8 of the arm's
        flights, scene 6 flown straight: unmapped before). Not lower than
        ``threshold``: below it the bank accepts only at a predicted place,
        where the best of the 3 x 3 around the prediction follows the
        prediction, so its position is no evidence of the parallax (down to
        the predicted 0.45, twelve false tracks came within 1.1-3.6 mm of
        the plane, with confidence up to 0.44).

    Attributes
    ----------
    plane_offset_m : float
        After :meth:`screws`: the head plane's height correction from stereo.
    """

    def __init__(self, member: object, *, gate_px: float = 8.0, merge_m: float = 0.004, min_views: int = 2,
                 min_confidence: float = 0.3, min_mono_views: int = 2, min_mono_confidence: float = 0.5,
                 mono_height_gate_m: float = 0.004,
                 edge_margin_px: float = 12.0, board_thickness_m: float = BOARD_THICKNESS_M,
                 min_plane_screws: int = 2, min_predict_views: int = 1,
                 stereo_height_gate_m: float = 0.002, single_min_ncc: float = 0.7,
                 single_min_right_ncc: float = 0.7, single_height_gate_m: float = 0.0015,
                 look_back_min_right_ncc: float = 0.7, look_back_max_misses: int = 2,
                 min_mono_travel_m: float = 0.019, right_view_gate_px: float = 2.0,
                 initial_height_gate_m: float = INITIAL_HEIGHT_GATE_M, weak_min_ncc: float = THRESHOLD) -> None:
        self.member = MemberEstimate.from_any(member)
        self.R = self.member.R_base_member()
        self.gate_px = float(gate_px)
        self.merge_m = float(merge_m)
        self.min_views = int(min_views)
        self.min_confidence = float(min_confidence)
        self.min_mono_views = int(min_mono_views)
        self.min_mono_confidence = float(min_mono_confidence)
        self.mono_height_gate_m = float(mono_height_gate_m)
        self.edge_margin_px = float(edge_margin_px)
        self.tracks: list[Track] = []
        self._next = 0
        self._camera = None
        self._plane_offset_memo: tuple | None = None
        self.board_thickness_m = float(board_thickness_m)
        self.head_origin = self.member.point - self.board_thickness_m * self.R[:, 2]
        self.min_plane_screws = int(min_plane_screws)
        self.min_predict_views = int(min_predict_views)
        self.stereo_height_gate_m = float(stereo_height_gate_m)
        self.plane_offset_m = 0.0
        self.single_min_ncc = float(single_min_ncc)
        self.single_min_right_ncc = float(single_min_right_ncc)
        self.single_height_gate_m = float(single_height_gate_m)
        self.look_back_min_right_ncc = float(look_back_min_right_ncc)
        self.min_mono_travel_m = float(min_mono_travel_m)
        self.look_back_max_misses = int(look_back_max_misses)
        self.right_view_gate_px = float(right_view_gate_px)
        self.initial_height_gate_m = float(initial_height_gate_m)
        self.weak_min_ncc = float(weak_min_ncc)

    def predicted_points(self, camera: object, T_base_camera: np.ndarray) -> np.ndarray:
        """(P, 3) where the tracks (>= ``min_predict_views`` views) meet the nominal head plane seen from a frame, ``base``.

        The detector's strip samples the nominal head plane; a head on the
        measured plane (``running_plane_offset`` away, up to 7 mm with the
        locator's height error) appears there where its ray from this
        frame's camera meets the nominal plane (:meth:`detector_points`).
        """
        self._camera = camera
        tracks = [t for t in self.tracks if t.position is not None and t.detected_views >= self.min_predict_views]
        return self.detector_points(tracks, T_base_camera)

    def detector_points(self, tracks: list[Track], T_base_camera: np.ndarray) -> np.ndarray:
        """(P, 3) the tracks' heads where the detector's strip (the nominal head plane) shows them from a camera, ``base``.

        Each track's expected head (:meth:`_predicted_positions`), moved
        along its viewing ray from ``T_base_camera``'s centre to the nominal
        plane.
        """
        pts = self._predicted_positions(tracks)
        if not len(pts):
            return pts
        # Where each point's viewing ray (camera centre -> point: the pixel it
        # images, through any lens) meets the nominal plane.
        c = np.asarray(T_base_camera, float)[:3, 3]
        n = self.R[:, 2]
        d = pts - c
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = ((self.head_origin - c) @ n) / (d @ n)
        q = c + lam[:, None] * d
        return np.where((lam > 0)[:, None] & np.isfinite(q), q, pts)

    def _predicted_positions(self, tracks: list[Track]) -> np.ndarray:
        """(N, 3) where the tracks' heads are expected, ``base`` (the predictions into other frames).

        On the measured head plane (:meth:`_plane_positions`) once the pass
        has a level it trusts (:meth:`gate_plane_offset`). Before that, or
        while the level may be the face's: a track's own triangulated point
        (the median of its stereo views: the head's height to ~0.4 mm) where
        it has one, else its nominal-plane position. The nominal plane
        carries the locator's height error, and the level that may be the
        face's is a board above the heads if it is: a head predicted on
        either lands a few px off in the next frame, outside the bank's
        +-1 px search around a predicted seed (scene 2 at night, flown by the
        arm, locator 6.3 mm high: a head seen in frame 0 was predicted 4 px
        off in frame 1 and 11 px off in frame 2, and the face's texture 15
        px beside it was found instead; at the pass start of scene 4 at
        night a left-only head predicted on the face's level was found
        unpredicted at NCC 0.663, below the left-only 0.68).
        """
        level = self.gate_plane_offset()
        if level is not None:
            return self._plane_positions(tracks, level)
        out = []
        for t in tracks:
            st = [o.candidate.p_stereo for o in t.observations if o.candidate.p_stereo is not None]
            out.append(np.median(np.asarray(st, float).reshape(-1, 3), axis=0) if st else t.position)
        return np.array(out, dtype=float).reshape(-1, 3)

    def _plane_positions(self, tracks: list[Track], offset_m: float | None) -> np.ndarray:
        """(N, 3) tracks' positions on the head plane ``offset_m`` above the nominal one (nominal if None).

        Each the median of its views' rays meeting that plane: on the wrong
        plane the views of one head spread with the viewing angle (a 7 mm
        plane error moves a view 200 mm off-centre by ~5 mm).
        """
        if offset_m is None or self._camera is None:
            return np.array([t.position for t in tracks], dtype=float).reshape(-1, 3)
        origin = self.head_origin + offset_m * self.R[:, 2]
        _set_rays([o for t in tracks for o in t.observations if o._ray is None], self._camera)
        out = []
        for t in tracks:
            key = (len(t.observations), offset_m, id(self._camera))
            if t._plane_memo is None or t._plane_memo[0] != key:
                p = _on_plane(t.observations, self._camera, origin, self.R[:, 2])
                t._plane_memo = (key, np.median(p, axis=0) if len(p) else t.position)
            out.append(t._plane_memo[1])
        return np.array(out, dtype=float).reshape(-1, 3)

    def update(self, dets: FrameDetections, camera: object, T_base_camera: np.ndarray) -> None:
        """Add one frame's candidates, and its weak left-only matches as weak views.

        A weak view (:func:`_left_only_rejects`, :attr:`Observation.weak`)
        is associated like a candidate and counts as a view of its track;
        only a track's detected views predict it into the next frames and
        make it a look-back target (a weak view found at a prediction would
        otherwise confirm its own track).

        Parameters
        ----------
        dets : FrameDetections
            The frame's kept candidates (raw left pixels and 3D points) and
            rejected ones (``outside``).
        camera : PinholeCamera
            Raw left camera.
        T_base_camera : ndarray (4, 4)
            The frame's camera pose.
        """
        self._camera = camera
        cands = _usable(dets.candidates)
        n_det = len(cands)
        cands += _usable(_left_only_rejects(dets, self.weak_min_ncc))
        live = [t for t in self.tracks if t.position is not None]
        pred, inside = self._project(live, camera, T_base_camera)
        for t, ok in zip(live, inside):
            if ok:
                t.expected += 1
        assigned = self._associate(cands, pred)
        for k, c in enumerate(cands):
            if assigned[k] >= 0:
                t = live[assigned[k]]
            else:
                t = Track(self._next, expected=1)
                self._next += 1
                self.tracks.append(t)
            t.observations.append(Observation(dets.index, c, np.asarray(T_base_camera, dtype=float), k >= n_det))
            t.update_position()

    def _project(self, tracks: list[Track], camera: object,
                 T_base_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw pixels (N, 2) of the tracks' positions in a frame, and whether each is an expected view.

        Expected: in front of the camera and ``edge_margin_px`` inside the image.
        """
        if not tracks:
            return np.zeros((0, 2)), np.zeros(0, dtype=bool)
        p_cam = transform_points(invert_transform(np.asarray(T_base_camera, float)),
                                 self._predicted_positions(tracks))
        pred = camera.project(p_cam, distort=True)
        e = self.edge_margin_px
        with np.errstate(invalid="ignore"):
            inside = (p_cam[:, 2] > 0) & (pred[:, 0] >= e) & (pred[:, 0] <= camera.width - 1 - e) \
                & (pred[:, 1] >= e) & (pred[:, 1] <= camera.height - 1 - e)
        return pred, inside

    def _associate(self, cands: list[Candidate], pred: np.ndarray) -> np.ndarray:
        """One-to-one matches of candidates to predicted pixels within ``gate_px``: (M,) track index or -1."""
        from scipy.optimize import linear_sum_assignment

        assigned = np.full(len(cands), -1)
        if len(pred) and cands:
            uv = np.array([[c.u, c.v] for c in cands])
            d = np.linalg.norm(uv[:, None, :] - pred[None, :, :], axis=2)
            d = np.where(np.isfinite(d), d, 1e9)
            ri, ci = linear_sum_assignment(np.where(d <= self.gate_px, d, 1e6))
            for r, c in zip(ri, ci):
                if d[r, c] <= self.gate_px:
                    assigned[r] = c
        return assigned

    def _unclaimed(self, cands: list[Candidate], frame: int) -> list[Candidate]:
        """The candidates farther than ``gate_px`` from every view the tracks already have in ``frame``.

        Those views belong to other tracks: a later sweep must not hand them out again.
        """
        used = np.array([[o.candidate.u, o.candidate.v] for t in self.tracks for o in t.observations
                         if o.frame == frame]).reshape(-1, 2)
        if not len(used):
            return list(cands)
        return [c for c in cands if np.min(np.hypot(*(used - [c.u, c.v]).T)) > self.gate_px]

    def look_back_targets(self, frame: int, camera: object, T_base_camera: np.ndarray) -> list[Track]:
        """Tracks first seen after ``frame`` that project into it: never searched there.

        The forward pass predicts a screw only into the frames after its
        first detection; a head missed by the seeds in the images before
        (the LED's glare, the galvanised texture taking the seeds) is looked
        for there afterwards (:meth:`add_look_back`).
        """
        later = [t for t in self.tracks if t.position is not None and t.look_back_misses < self.look_back_max_misses
                 and t.detected_views and min(o.frame for o in t.observations) > frame]
        _, inside = self._project(later, camera, T_base_camera)
        return [t for t, ok in zip(later, inside) if ok]

    def add_look_back(self, dets: FrameDetections, camera: object, T_base_camera: np.ndarray,
                      targets: list[Track]) -> list[Candidate]:
        """Add the views a look-back detection found of ``targets`` in an earlier frame.

        Parameters
        ----------
        dets : FrameDetections
            The frame detected again with the targets' positions predicted.
        camera : PinholeCamera
            Raw left camera.
        T_base_camera : ndarray (4, 4)
            The frame's pose.
        targets : list of Track
            From :meth:`look_back_targets` for this frame; each gains one
            expected view.

        Returns
        -------
        list of Candidate
            The candidates added (to append to the frame's detections).
        """
        pred, _ = self._project(targets, camera, T_base_camera)
        for t in targets:
            t.expected += 1
        # Only views the right image confirms strongly: the search sits where a
        # track (perhaps a false one) predicts a head, at the lower predicted
        # threshold, so the right image must carry the evidence.
        cands = [c for c in self._unclaimed(_usable(dets.candidates), dets.index)
                 if c.stereo and (c.right_score or -1.0) >= self.look_back_min_right_ncc]
        added = []
        found = set()
        for k, j in enumerate(self._associate(cands, pred)):
            if j >= 0:
                targets[j].observations.append(Observation(dets.index, cands[k], np.asarray(T_base_camera, float)))
                targets[j].update_position()
                added.append(cands[k])
                found.add(int(j))
        for j, t in enumerate(targets):
            t.look_back_misses = 0 if j in found else t.look_back_misses + 1
        return added

    def right_view_targets(self, frame: int, camera_right: object, T_base_right: np.ndarray) -> list[Track]:
        """One-view tracks that another frame's right image may confirm (:meth:`add_right_views`).

        A track seen in one left image, confirmed there by the right image,
        one of whose pair's two matches is weak (:meth:`_weak_sides`: a left
        match below ``single_min_ncc`` or a right one below
        ``single_min_right_ncc``, not both), not yet found in another right
        image, first seen in a frame other than ``frame``, whose position on
        the measured head plane projects ``edge_margin_px`` inside the right
        image of ``frame`` (pose ``T_base_right``).
        """
        todo = []
        for t in self.tracks:
            if t.position is None or t.views != 1 or t.right_views or t.observations[0].frame == frame:
                continue
            c = t.observations[0].candidate
            if c.stereo and self._weak_sides(c) == 1:
                todo.append(t)
        _, inside = self._project(todo, camera_right, T_base_right)
        return [t for t, ok in zip(todo, inside) if ok]

    def add_right_views(self, dets: FrameDetections, camera_right: object, T_base_right: np.ndarray,
                        targets: list[Track]) -> None:
        """Record, for each target, a detection in another frame's right image at its predicted place.

        Parameters
        ----------
        dets : FrameDetections
            The right image of frame ``dets.index`` detected as a camera of
            its own (no stereo check: the left-only thresholds), with the
            targets' positions predicted (pixels of ``camera_right``).
        camera_right : PinholeCamera
            Raw right camera.
        T_base_right : ndarray (4, 4)
            The right camera's pose at that frame.
        targets : list of Track
            From :meth:`right_view_targets` for this frame.
        """
        pred, _ = self._project(targets, camera_right, T_base_right)
        cands = _usable(dets.candidates)
        if not cands:
            return
        uv = np.array([[c.u, c.v] for c in cands])
        for t, p in zip(targets, pred):
            d = np.hypot(*(uv - p).T)
            k = int(np.argmin(d))
            if d[k] <= self.right_view_gate_px:
                t.right_views.append((int(dets.index), float(cands[k].score),
                                      np.asarray(T_base_right, float)[:3, 3].copy(), np.asarray(cands[k].p_base, float)))

    def add_seeded(self, dets: FrameDetections, camera: object, T_base_camera: np.ndarray,
                   points_base: np.ndarray,
                   right_views: list[list[tuple[int, float, np.ndarray, np.ndarray]]]) -> list[Candidate]:
        """Open tracks for heads other frames' right images found, at their predicted places in one left image.

        Parameters
        ----------
        dets : FrameDetections
            The left image detected again with ``points_base`` predicted
            (the stereo check on).
        camera : PinholeCamera
            Raw left camera.
        T_base_camera : ndarray (4, 4)
            The frame's pose.
        points_base : ndarray (P, 3)
            The heads on the measured head plane, ``base``.
        right_views : list of list of (int, float, ndarray, ndarray)
            For each point, the right images that found it: (frame, NCC,
            the right camera's centre, a point on the match's ray), ``base``.

        Returns
        -------
        list of Candidate
            The candidates that opened a track (to append to the frame's detections).
        """
        p_cam = transform_points(invert_transform(np.asarray(T_base_camera, float)), np.asarray(points_base, float))
        pred = camera.project(p_cam, distort=True)
        cands = self._unclaimed(_usable(dets.candidates), dets.index)
        added = []
        for k, j in enumerate(self._associate(cands, pred)):
            if j >= 0:
                t = Track(self._next, expected=1, right_views=list(right_views[j]))
                self._next += 1
                t.observations.append(Observation(dets.index, cands[k], np.asarray(T_base_camera, float)))
                t.update_position()
                self.tracks.append(t)
                added.append(cands[k])
        return added

    def running_plane_offset(self) -> float | None:
        """The head plane's height above the nominal one from the stereo views so far, or None.

        Median over the tracks with at least two views of their median
        triangulated height; None until three such tracks exist.
        """
        # Tracks and their observations are only ever added: the same counts, the same answer
        # (it is asked several times per frame).
        key = (len(self.tracks), sum(len(t.observations) for t in self.tracks))
        if self._plane_offset_memo is not None and self._plane_offset_memo[0] == key:
            return self._plane_offset_memo[1]
        hs = [h for t in self.tracks if t.views >= 2
              and (h := t.stereo_height(self.head_origin, self.R[:, 2])) is not None]
        level = None if len(hs) < 3 else self._head_level(hs)
        # A level more than half a board above the nominal plane is ambiguous: the
        # face's texture under a locator a few mm high (scene 4 afternoon: +7.4 mm,
        # the heads at -2.5), or the heads under a locator several mm low. Keep the
        # detector's wide gate around the nominal plane so heads below it stay in
        # view; the map's plane (screws()) decides at the end with both levels seen.
        if level is not None and level > 0.5 * self.board_thickness_m:
            level = None
        self._plane_offset_memo = (key, level)
        return level

    def gate_plane_offset(self) -> float | None:
        """The head level to centre the detector's stereo gate on (its ``plane_offset_m``), or None.

        :meth:`running_plane_offset`, except a level that may be the member
        face's texture: one at least ``board_thickness_m -
        initial_height_gate_m`` (1 mm) above the nominal plane. Were it the
        face, the heads would lie one board thickness below it, still inside
        the detector's initial gate, where the measured plane's narrow gate
        (5 mm below it) would reject every one of them: the evidence that
        tells the two levels apart (:meth:`_head_level`: two tracks one
        board below) could then never come. So the gate stays the wide one
        around the nominal plane, which holds both levels, until the heads'
        level is found below it. (The arm's flight of scene 4 at night, 10
        images per metre, locator 4.8 mm high: after frame 1 the tracks were
        one head at -5.1 mm and two face tracks at +4.3 and +4.7; the level
        +4.5 mm, below the half-board veto, narrowed the gate onto the face,
        no head was stereo-confirmed again and the pass mapped 15 screws on
        the face, none true. Flown straight, frame 1 happened to give two
        heads first.) A level below 1 mm is the heads' (were it the face,
        the heads would be beyond the initial gate, lost anyway), and the
        narrow gate then keeps the face, a board above, out.
        """
        level = self.running_plane_offset()
        if level is not None and level >= self.board_thickness_m - self.initial_height_gate_m:
            return None
        return level

    def _head_level(self, hs: list[float]) -> float:
        """The heads' level among per-track stereo heights (m above the nominal plane).

        The member face's texture is a real 3D pattern the right image
        confirms at the face's height, ``board_thickness_m`` above the
        heads. When the locator's line is a few mm high the face comes
        within the detector's initial gate, and a plain median can lock onto
        the face (scene 3, afternoon: the pass then mapped 18 screws on the
        face, none true). So: the densest level of the tracks (the height
        with the most tracks within 3 mm of it; the lower one of a tie),
        which is the heads' or the face's; if at least two tracks lie one
        board thickness below it (+-3 mm), the heads are there; the level is
        the median of that cluster (else of the tracks within 3 mm of the
        densest level).
        """
        h = np.sort(np.asarray(hs, dtype=float))
        # The densest level, not a median: with heads and face tracks evenly
        # split the plain median fell in the 9.5 mm gap between the two levels
        # (scene 5 night, 10/m: 9 and 9 tracks, plane +1.2 mm, every head
        # rejected), and the lower median lands on a stray track between them
        # (the arm's flight of scene 4 at night, 10/m: 8 heads near -5 mm, 2
        # stray tracks at -1.2 and 0.0, 9 face tracks near +4.5: the level
        # -0.6 mm, every head rejected). The 3 mm windows are wide against a
        # head's stereo scatter (~0.4 mm) and short of the board.
        support = np.sum(np.abs(h[:, None] - h[None, :]) <= 0.003, axis=1)
        m = float(h[int(np.argmax(support))])
        low = h[np.abs(h - (m - self.board_thickness_m)) <= 0.003]
        level = low if len(low) >= 2 else h[np.abs(h - m) <= 0.003]
        return float(np.clip(np.median(level), -0.01, 0.01))

    def _plane_offset(self, tracks: list[Track]) -> float:
        """Height of the real head plane above the nominal one, from stereo (0 without).

        The median over screws of each screw's median triangulated height:
        robust to a screw matched on its recess (a few mm deep) and to the
        locator's height error, which it removes.
        """
        hs = [h for t in tracks if (h := t.stereo_height(self.head_origin, self.R[:, 2])) is not None]
        if len(hs) < self.min_plane_screws:
            return 0.0
        return self._head_level(hs)

    def _accept(self, t: Track, plane_offset_m: float = 0.0) -> bool:
        if t.confidence < self.min_confidence:
            return False
        if t.views < self.min_views:
            return self._accept_single(t, plane_offset_m)
        if t.stereo_views:
            # On the measured head plane: the triangulated height of a head is good
            # to about 0.4 mm at 300 mm (0.25 px disparity); on the simulator's
            # passes the mapped true screws are within 0.93 mm of the plane,
            # a stray glare match 3.75 mm off it (scene 4 night).
            h = t.stereo_height(self.head_origin, self.R[:, 2])
            if h is not None and abs(h - plane_offset_m) > self.stereo_height_gate_m:
                return False
            # Views the right image did not confirm: their motion parallax must
            # not put the track on the face (one lucky stereo match of the face's
            # texture, then mono views of it).
            if t.stereo_views < t.views:
                hm = self.motion_height(t)
                if hm is not None and abs(hm - plane_offset_m) > 0.5 * self.board_thickness_m:
                    return False
            return True
        # Never confirmed in the right image (the pass's start, beyond the right
        # camera's view): the motion must confirm it instead -- enough views,
        # and motion parallax putting it on the head plane.
        if t.views < self.min_mono_views or t.confidence < self.min_mono_confidence:
            return False
        # Its height is against the nominal plane: compare with the measured one.
        h = self.motion_height(t)
        return h is not None and abs(h - plane_offset_m) <= self.mono_height_gate_m

    def _accept_single(self, t: Track, plane_offset_m: float) -> bool:
        """A screw seen in one image: the stereo pair alone must place it on the head plane.

        The pair is a 120 mm baseline at ~290 mm (disparity ~200 px): one
        frame's triangulated height is good to ~0.4 mm (0.25 px of
        disparity), the member face is 9.5 mm above the heads. Accepted: a
        strong match in both images (NCC >= ``single_min_ncc`` left,
        ``single_min_right_ncc`` right) triangulated within
        ``single_height_gate_m`` of the measured head plane. A pair with one
        weaker match (:meth:`_weak_sides`: left below ``single_min_ncc`` or
        right below ``single_min_right_ncc``, still above the detector's
        thresholds) is accepted when another frame's right image found the
        head where the pair placed it (``Track.right_views``): at the pass's
        end the right camera, 120 mm ahead, sees a head in the frames before
        the one its left camera first sees it in. A pair whose point is off
        the plane is accepted when its right match and those right views
        agree on a point within the gate (:meth:`_right_point`): then the
        left match lies off the head along the baseline, the right ones on it.
        """
        if t.views != 1 or not t.stereo_views:
            return False
        c = next(o.candidate for o in t.observations if o.candidate.stereo)
        weak = self._weak_sides(c)
        if weak == 2 or (weak and not t.right_views):
            return False
        h = t.stereo_height(self.head_origin, self.R[:, 2])
        if h is not None and abs(h - plane_offset_m) <= self.single_height_gate_m:
            return True
        return self._right_placement(t, plane_offset_m) is not None

    def _weak_sides(self, c: Candidate) -> int:
        """How many of a stereo candidate's two matches are weak (left < ``single_min_ncc``, right < ``single_min_right_ncc``).

        A one-view track with one weak side needs another image, another
        frame's right one (``Track.right_views``), to stand in for it
        (:meth:`_accept_single`); with both weak it stays out. The false
        one-view stereo tracks near the head plane are weak on both sides
        (left 0.60-0.63, right 0.57-0.69 on scenes 1-6). A right match is
        weaker than its left one where the right check scores only the cross
        (inside 0.9 head radii) while the left bank scores the whole head on
        its ground: the pass-end head of scene 12 (afternoon and night, 10
        images per metre) matched left 0.89 / 0.88, right 0.68 / 0.70.
        """
        return int(c.score < self.single_min_ncc) + int((c.right_score or -1.0) < self.single_min_right_ncc)

    def _right_placement(self, t: Track, plane_offset_m: float) -> np.ndarray | None:
        """A one-view track's position from its right rays on the head plane, when they place it and its pair does not.

        None unless its pair's point is off the plane (beyond
        ``single_height_gate_m``) and its right rays meet within the gate
        (:meth:`_right_point`); else the mean of those rays' points on the
        plane (the left match is off the head: :meth:`screws` takes this
        position instead of the left ray's).
        """
        h = t.stereo_height(self.head_origin, self.R[:, 2])
        if t.views != 1 or h is None or abs(h - plane_offset_m) <= self.single_height_gate_m:
            return None
        if self._right_point(t, plane_offset_m) is None:
            return None
        n = self.R[:, 2]
        origin = self.head_origin + plane_offset_m * n
        return np.mean([cr + float((origin - cr) @ n) / float(d @ n) * d for cr, d in self._right_rays(t)], axis=0)

    def _right_rays(self, t: Track) -> list[tuple[np.ndarray, np.ndarray]]:
        """A one-view track's right-camera rays, ``base`` (centre, unit direction): its pair's right match, its right views."""
        c = next((o.candidate for o in t.observations if o.candidate.stereo and o.candidate.right_ray is not None), None)
        rays = [] if c is None else [c.right_ray]
        rays += [(np.asarray(cr, float), np.asarray(p, float)) for _, _, cr, p in t.right_views]
        return [(cr, (p - cr) / np.linalg.norm(p - cr)) for cr, p in rays]

    def _right_point(self, t: Track, plane_offset_m: float) -> np.ndarray | None:
        """Where a one-view track's right rays meet, if within ``single_height_gate_m`` of the head plane, else None.

        A dark phosphate head under the LED images as a bright disc with a
        black crescent shadow beside it, and the left match can slide onto
        the shadow along the baseline while the right match sits on the
        head (scene 5, morning, 10/m, a pass-end head: its left match 1.7 px
        off, its right match 0.03 px, the pair's point 3.45 mm off the
        plane). The right camera's own views of the head -- its pair's right
        match and another frame's right image (100 mm of travel at 10 images
        per metre, the pair's 120 mm baseline) -- triangulate it without the
        left match: the least-squares point of those rays (two or more).
        """
        rays = self._right_rays(t)
        if len(rays) < 2:
            return None
        # Least squares: sum over rays of (I - d d^T)(x - c) = 0.
        A = np.zeros((3, 3))
        b = np.zeros(3)
        for cr, d in rays:
            P = np.eye(3) - np.outer(d, d)
            A += P
            b += P @ cr
        if np.linalg.cond(A) > 1e8:
            return None
        x = np.linalg.solve(A, b)
        h = float((x - self.head_origin) @ self.R[:, 2])
        return x if abs(h - plane_offset_m) <= self.single_height_gate_m else None

    def motion_height(self, t: Track) -> float | None:
        """Height above the head plane of a track, from its motion parallax, metres (None if too few views).

        A point at height h above the plane, seen from camera centres moving
        by ds along the member at distance Z, back-projects onto the plane
        at points drifting by about ``ds h / (Z - h)``: the slope of the plane
        points against the camera positions gives h. The member face's
        texture (9.5 mm above the heads) drifts 1 mm per 33 mm of travel.
        """
        obs = [o for o in t.observations if o.candidate.p_base is not None and o.T_base_camera is not None]
        if len(obs) < max(2, min(3, self.min_mono_views)):
            return None
        x = self.R[:, 0]
        cs = np.array([float(o.T_base_camera[:3, 3] @ x) for o in obs])
        ps = np.array([float(o.candidate.p_base @ x) for o in obs])
        if np.ptp(cs) < self.min_mono_travel_m:
            return None
        slope = np.polyfit(cs, ps, 1)[0]
        Z = float(np.median([abs(float((o.T_base_camera[:3, 3] - self.head_origin) @ self.R[:, 2])) for o in obs]))
        # drift = slope * ds with slope = h / (Z - h)  =>  h = slope Z / (1 + slope)
        return float(slope * Z / (1.0 + slope))

    def _merged(self) -> list[Track]:
        tracks = sorted((t for t in self.tracks if t.position is not None), key=lambda t: -t.views)
        out: list[Track] = []
        for t in tracks:
            for o in out:
                if np.linalg.norm(o.position - t.position) < self.merge_m:
                    o.observations.extend(t.observations)
                    o.right_views.extend(t.right_views)
                    o.expected = max(o.expected, t.expected)
                    o.update_position()
                    break
            else:
                out.append(Track(t.id, list(t.observations), t.expected, t.position.copy(),
                                 right_views=list(t.right_views)))
        return out

    def screws(self, all_tracks: bool = False) -> list[MappedScrew]:
        """The 3D screw map, sorted along the member.

        Parameters
        ----------
        all_tracks : bool
            Also return the tracks below the map's thresholds (for diagnosis).
        """
        axis = self.R[:, 2]
        merged = self._merged()
        # The plane from the tracks that could be screws (stereo views, enough
        # views), then the acceptance against it.
        self.plane_offset_m = self._plane_offset(
            [t for t in merged if t.views >= self.min_views and t.stereo_views and t.confidence >= self.min_confidence])
        tracks = [t for t in merged if all_tracks or self._accept(t, self.plane_offset_m)]
        origin = self.head_origin + self.plane_offset_m * axis
        out = []
        for t in tracks:
            pos = t.position
            right = self._right_placement(t, self.plane_offset_m)
            if right is not None:
                pos = right
            elif self._camera is not None:
                p = _on_plane(t.observations, self._camera, origin, axis)
                if len(p):
                    med = np.median(p, axis=0)
                    near = np.linalg.norm(p - med, axis=1) <= 0.0015
                    pos = p[near].mean(axis=0) if near.any() else med
            T_tool = make_transform(np.column_stack([self.R[:, 0], np.cross(axis, self.R[:, 0]), axis]), pos)
            evidence = "stereo, one view" if t.views < 2 else ("stereo+motion" if t.stereo_views else "motion")
            out.append(MappedScrew(0, pos, t.views, t.expected, t.stereo_views, t.mean_score,
                                   t.confidence, axis.copy(), T_tool, evidence))
        if not all_tracks:
            # Tracks merge on their nominal-plane positions, which a locator height
            # error spreads with the viewing angle; on the measured plane two
            # tracks of one screw fall together: keep the more confident one.
            kept: list[MappedScrew] = []
            for m in sorted(out, key=lambda m: -m.confidence):
                if all(np.linalg.norm(m.position - k.position) >= self.merge_m for k in kept):
                    kept.append(m)
            out = kept
        out.sort(key=lambda s: float((s.position - self.member.point) @ self.R[:, 0]))
        for i, s in enumerate(out):
            s.id = i
        return out
