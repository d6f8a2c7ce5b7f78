"""A whole pass: detect in every frame, fuse, evaluate against ground truth.

:func:`map_pass` is what ``screwsight run`` and the Fig. 6-8 experiments call.
Frames are anything with ``index``, ``T_base_camera``, ``load_left()`` and
``load_right()`` (a :class:`screwsight.recording.Frame`, or a simulator
capture wrapped the same way). A frame whose image cannot be read or is
saturated (:data:`MAX_SATURATED_FRAC`), or whose pose is missing or not
finite, is skipped and listed; the pass goes on, and the skipped frame does
not count toward the pass's coverage.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ScrewsightError
from ..lgs.locate import saturated_fraction
from ..member import MemberEstimate
from ..transforms import invert_transform, transform_points
from .detect import METHODS, FrameDetections, ScrewDetector, backproject_to_plane, detect_paper, to_gray
from .fusion import MappedScrew, ScrewTracker

__all__ = ["PassResult", "map_pass", "evaluate_pass", "mappable", "pass_coverage", "views_of_points",
           "MAX_SATURATED_FRAC"]

#: Fraction of saturated (>= 250) left-image pixels from which a pass frame is skipped. The simulator's
#: pass frames under every lighting preset have at most 2.6 % (the member's specular highlight), an
#: over-exposed frame close to 100 %; 90 % keeps a wide margin on both sides (a glare frame with a dark
#: corner is still skipped). Such a frame yields no candidates, so counting it would claim coverage
#: where nothing was seen. (The locator's 95 % counts black pixels too.)
MAX_SATURATED_FRAC = 0.90


@dataclass
class PassResult:
    """What one pass gave.

    Attributes
    ----------
    method : str
    member : MemberEstimate
        The member line used (the locator's estimate, or the truth).
    frames : list of FrameDetections
        One per frame processed.
    poses : dict
        Frame index -> ``T_base_camera`` of the processed frames.
    skipped : list of dict
        ``{"index", "reason"}`` of the frames that could not be used.
    screws : list of MappedScrew
        The fused 3D map.
    tracker : ScrewTracker
        The fusion state (all tracks, for diagnosis).
    look_back_seconds : float
        Time of the look-back sweep (ours), seconds; not in the frames' ``seconds``.
    right_search_seconds : float
        Time of the right views and right seeds (ours, after the look-back),
        seconds; not in the frames' ``seconds``.
    stereo_frames : set of int
        Indices of the frames with a usable right image (the recording's; ours
        reads it, the paper's detector does not).
    coverage_m : list of (float, float)
        Along-member intervals (m from ``member.point`` along its direction)
        that the pass saw well enough to map (:func:`pass_coverage`): the map
        claims every screw there; screws outside belong to a neighbouring pass.
    """

    method: str
    member: MemberEstimate
    frames: list[FrameDetections] = field(default_factory=list)
    poses: dict[int, np.ndarray] = field(default_factory=dict)
    skipped: list[dict] = field(default_factory=list)
    screws: list[MappedScrew] = field(default_factory=list)
    tracker: ScrewTracker | None = None
    look_back_seconds: float = 0.0
    right_search_seconds: float = 0.0
    stereo_frames: set[int] = field(default_factory=set)
    coverage_m: list[tuple[float, float]] = field(default_factory=list)

    def coverage_json(self) -> list[dict]:
        """``coverage_m`` with the intervals' end points on the member line, ``base``."""
        p, d = self.member.point, self.member.direction
        return [{"from_m": round(a, 4), "to_m": round(b, 4), "start": [round(float(x), 6) for x in p + a * d],
                 "end": [round(float(x), 6) for x in p + b * d]} for a, b in self.coverage_m]

    @property
    def detect_seconds(self) -> np.ndarray:
        return np.array([f.seconds for f in self.frames])


def map_pass(
    frames: Iterable,
    rig: object,
    member: object,
    *,
    method: str = "ours",
    detector: ScrewDetector | None = None,
    tracker: ScrewTracker | None = None,
    use_prediction: bool = True,
    look_back: bool = True,
    head_diameter_m: float = 0.008,
    progress: Callable[[int], None] | None = None,
) -> PassResult:
    """Detect the screws of a pass and fuse them into a 3D map.

    Parameters
    ----------
    frames : iterable of Frame-like
        The pass frames, in capture order.
    rig : StereoRig
        The recording's calibration (left camera = the poses' camera).
    member : member-like
        The member's line (the locator's estimate).
    method : {"ours", "paper"}
        Detector; both are fused by the same tracker (the paper's candidates
        through the head plane, ours triangulated).
    detector : ScrewDetector, optional
        Our detector with non-default settings.
    tracker : ScrewTracker, optional
        Fusion with non-default settings.
    use_prediction : bool
        Ours: search the predicted positions of screws already mapped with
        the lower threshold (the paper's "project image 22's candidates into
        image 23").
    look_back : bool
        Ours, with ``use_prediction``: after the pass, search every frame
        again for the screws first detected in a later frame
        (:func:`_look_back`).
    progress : callable, optional
        Called with the number of frames done.
    """
    if method not in METHODS:
        raise ValueError(f"method {method!r}: expected one of {', '.join(METHODS)}")
    m = MemberEstimate.from_any(member)
    det = detector or ScrewDetector(head_diameter_m=head_diameter_m)
    # The tracker's rule for a level that may be the face's needs the detector's initial gate: one value.
    trk = tracker or ScrewTracker(m, initial_height_gate_m=det.initial_height_gate_m)
    res = PassResult(method, m, tracker=trk)
    used = []  # (frame, pose, its FrameDetections, right image readable) for the look-back
    sweeps = method == "ours" and use_prediction and look_back
    kept_bytes = 0  # grey images kept for the sweeps (_KeptFrame), up to _KEEP_IMAGES_BYTES
    for k, f in enumerate(frames):
        idx = int(getattr(f, "index", k))
        T = getattr(f, "T_base_camera", None)
        if T is None or np.asarray(T).shape != (4, 4) or not np.all(np.isfinite(T)):
            res.skipped.append({"index": idx, "reason": "pose T_base_camera missing or not finite"})
            continue
        T = np.asarray(T, dtype=float)
        try:
            left = to_gray(f.load_left())
        except (ScrewsightError, OSError, ValueError) as exc:
            res.skipped.append({"index": idx, "reason": f"left image: {exc}"})
            continue
        saturated = saturated_fraction(left)  # one pass over the image: ~40 us of a ~2 ms frame
        if saturated >= MAX_SATURATED_FRAC:
            res.skipped.append({"index": idx, "reason": f"left image saturated ({saturated * 100:.0f} % of the "
                                                        f"pixels >= 250, limit {MAX_SATURATED_FRAC * 100:.0f} %)"})
            continue
        right = None
        if method == "paper":
            fd = detect_paper(left, rig.left, T, m, head_diameter_m=head_diameter_m, index=idx)
        else:
            try:
                right = to_gray(f.load_right())
            except (ScrewsightError, OSError, ValueError) as exc:
                # Still usable, without the stereo check.
                res.skipped.append({"index": idx, "reason": f"right image: {exc}; left used alone",
                                    "used": True})
            pred = trk.predicted_points(rig.left, T) if use_prediction else None
            fd = det.detect(left, rig.left, T, m, right_gray=right, rig=rig, predicted_base=pred,
                            plane_offset_m=trk.gate_plane_offset(), index=idx)
        trk.update(fd, rig.left, T)
        res.frames.append(fd)
        res.poses[idx] = T
        # The pass's coverage is the recorded images' geometry, the same for both methods:
        # the paper's detector does not read the right image, but the recording has it.
        if method == "paper" or right is not None:
            res.stereo_frames.add(idx)
        size = left.nbytes + (0 if right is None else right.nbytes)
        if sweeps and kept_bytes + size <= _KEEP_IMAGES_BYTES:
            kept_bytes += size
            f = _KeptFrame(f, left, right)
        used.append((f, T, fd, right is not None))
        if progress is not None:
            progress(k + 1)
    if sweeps:
        t0 = time.perf_counter()
        _look_back(used, rig, m, det, trk)
        res.look_back_seconds = time.perf_counter() - t0
        t0 = time.perf_counter()
        _right_views(used, rig, m, det, trk)
        _right_seeds(used, rig, m, det, trk, head_diameter_m)
        res.right_search_seconds = time.perf_counter() - t0
    res.screws = trk.screws()
    plane = trk.running_plane_offset()
    head_line = MemberEstimate(trk.head_origin + (plane or 0.0) * trk.R[:, 2], m.direction, m.width_m)
    res.coverage_m = pass_coverage(res.poses, res.stereo_frames, rig, head_line, head_diameter_m)
    return res


def views_of_points(points_base: np.ndarray, head_diameters_m: np.ndarray, poses: dict[int, np.ndarray],
                    stereo_frames: set[int], rig: object) -> tuple[np.ndarray, np.ndarray]:
    """How many of a pass's images see each head whole.

    Parameters
    ----------
    points_base : ndarray, shape (N, 3)
        Head-face centres, ``base``.
    head_diameters_m : ndarray, shape (N,)
    poses : dict
        Frame index -> ``T_base_camera`` (left camera) of the frames used.
    stereo_frames : set of int
        The frames whose right image was used too.
    rig : StereoRig
        Raw cameras and ``T_right_left``.

    Returns
    -------
    in_left, in_right : ndarray, shape (N,), int
        Number of left / right images with the whole head inside.
    """
    from ..evaluate.metrics import project_screws

    pts = np.asarray(points_base, dtype=float).reshape(-1, 3)
    dia = np.asarray(head_diameters_m, dtype=float).reshape(-1)
    T_left_right = invert_transform(rig.T_right_left)
    in_left = np.zeros(len(pts), dtype=int)
    in_right = np.zeros(len(pts), dtype=int)
    for idx, T in poses.items():
        in_left += project_screws(pts, dia, rig.left, T)[2]
        if idx in stereo_frames:
            in_right += project_screws(pts, dia, rig.right, T @ T_left_right)[2]
    return in_left, in_right


def mappable(in_left: np.ndarray, in_right: np.ndarray) -> np.ndarray:
    """A head can be mapped: in at least one left image (the detector's) and two images in all.

    One image gives a ray, not a point; two views (one frame's pair, or two
    frames' left images) place it in 3D without a prior.
    """
    return (np.asarray(in_left) >= 1) & (np.asarray(in_left) + np.asarray(in_right) >= 2)


def pass_coverage(poses: dict[int, np.ndarray], stereo_frames: set[int], rig: object, head_line: MemberEstimate,
                  head_diameter_m: float, step_m: float = 0.001) -> list[tuple[float, float]]:
    """Along-member intervals of a pass where a head would be :func:`mappable`.

    Computed from the camera poses and the rig only (no detection): the robot
    declares which part of the member its map is complete for, so the next
    pass (or the mobile base's next stop) can start where this one ends.

    Parameters
    ----------
    poses, stereo_frames : as for :func:`views_of_points`
    head_line : MemberEstimate
        The line of head centres (the member line on the head plane).
    head_diameter_m : float
    step_m : float
        Sampling step along the member, m.

    Returns
    -------
    list of (float, float)
        ``(from_m, to_m)`` from ``head_line.point`` along its direction, sorted.
    """
    if not poses:
        return []
    p, d = head_line.point, head_line.direction
    s_cam = np.array([float((T[:3, 3] - p) @ d) for T in poses.values()])
    s = np.arange(s_cam.min() - 1.0, s_cam.max() + 1.0 + step_m / 2, step_m)
    in_l, in_r = views_of_points(p + s[:, None] * d, np.full(len(s), head_diameter_m), poses, stereo_frames, rig)
    ok = np.concatenate([[False], mappable(in_l, in_r), [False]])
    edges = np.flatnonzero(np.diff(ok.astype(int)))
    return [(float(s[a]), float(s[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


#: Grey images a pass keeps for its sweeps (look-back, right views, right seeds)
#: instead of reading them again: 256 MiB, the images of ~430 frames at
#: 640 x 480 (a 2 m pass at 50 images per metre takes 100). Decoding a PNG
#: is ~6 ms, three times a frame's detection; past the budget the frames
#: are read again.
_KEEP_IMAGES_BYTES = 256 << 20


class _KeptFrame:
    """A pass frame with the grey images the forward pass read (the sweeps' :func:`_reread` takes them)."""

    __slots__ = ("frame", "_left", "_right")

    def __init__(self, frame: object, left: np.ndarray, right: np.ndarray | None) -> None:
        self.frame, self._left, self._right = frame, left, right

    def load_left(self) -> np.ndarray:
        return self._left

    def load_right(self) -> np.ndarray:
        # (The sweeps read a right image only where the forward pass could: has_right.)
        return self.frame.load_right() if self._right is None else self._right


def _reread(frame: object, left: bool, right: bool) -> tuple | None:
    """A pass frame's grey images again for a later sweep, ``(left or None, right or None)``.

    Kept ones (:class:`_KeptFrame`) as they are; else read again, and None
    when a file read once already has vanished or broken since: that frame
    loses only this look.
    """
    try:
        return (to_gray(frame.load_left()) if left else None, to_gray(frame.load_right()) if right else None)
    except (ScrewsightError, OSError, ValueError):
        return None


def _look_back(used: list, rig: object, member: MemberEstimate, det: ScrewDetector, trk: ScrewTracker) -> None:
    """Search each frame again, last to first, for the screws first detected after it.

    The forward pass predicts a screw only into the frames after its first
    detection; a head the seeds missed in the frames before (2-3 images see
    a screw at 10 images per metre) is looked for there with the predicted
    threshold and the stereo check. Going backward, a view found in frame k
    refines the position predicted into frame k - 1. The found views are
    added to their frame's detections.
    """
    plane = trk.gate_plane_offset()
    for f, T, fd, has_right in reversed(used):
        targets = trk.look_back_targets(fd.index, rig.left, T)
        if not targets:
            continue
        images = _reread(f, True, has_right)
        if images is None:
            continue
        left, right = images
        again = det.detect(left, rig.left, T, member, right_gray=right, rig=rig,
                           predicted_base=trk.detector_points(targets, T), plane_offset_m=plane,
                           index=fd.index)
        fd.candidates.extend(trk.add_look_back(again, rig.left, T, targets))


def _right_views(used: list, rig: object, member: MemberEstimate, det: ScrewDetector, trk: ScrewTracker) -> None:
    """Search the other frames' right images for the one-view tracks with one weak match (left or right).

    At the pass's end a head enters the left view in the last frame only,
    while the right camera (120 mm ahead) has seen it in the frames before.
    Each such right image is detected as a camera of its own, with the
    track's position predicted (the left-only thresholds apply: no stereo
    check); a candidate at the predicted place is one more image of the head
    (:meth:`ScrewTracker.add_right_views`), which lets the one-view rule take
    a pair whose left or right match is below its NCC threshold.
    """
    plane = trk.gate_plane_offset()
    T_left_right = invert_transform(rig.T_right_left)
    for f, T, fd, has_right in reversed(used):
        if not has_right:
            continue
        T_base_right = T @ T_left_right
        targets = trk.right_view_targets(fd.index, rig.right, T_base_right)
        if not targets:
            continue
        images = _reread(f, False, True)
        if images is None:
            continue
        dets = det.detect(images[1], rig.right, T_base_right, member,
                          predicted_base=trk.detector_points(targets, T_base_right), plane_offset_m=plane,
                          index=fd.index)
        trk.add_right_views(dets, rig.right, T_base_right, targets)


def _right_seeds(used: list, rig: object, member: MemberEstimate, det: ScrewDetector, trk: ScrewTracker,
                 head_diameter_m: float) -> None:
    """Seed the pass-end heads that one left image sees from the right images of the other frames.

    A head whole in one left image only (the pass's end) and missed there by
    the seeds has no track, so nothing predicts it. The right camera (120 mm
    ahead) sees it in the frames before: each right image that sees part of
    that band of the head line is detected as a camera of its own
    (left-only thresholds); a candidate more than 10 mm from every
    track whose point on the measured head plane is whole in exactly one
    left image of another frame is searched there, predicted, with the
    stereo check (:meth:`ScrewTracker.add_seeded`). The track it opens has
    one view and its right views: the one-view rule decides.
    """
    plane = trk.running_plane_offset()
    if plane is None:
        return
    n = trk.R[:, 2]
    origin = trk.head_origin + plane * n
    poses = {fd.index: T for _, T, fd, _ in used}
    known = np.array([t.position for t in trk.tracks if t.position is not None]).reshape(-1, 3)
    # The head line where exactly one left image sees a head whole, and the
    # right images that see some of it (the other frames': the pass's end).
    # Only those are detected.
    s_cam = np.array([float((T[:3, 3] - origin) @ trk.R[:, 0]) for T in poses.values()])
    line = origin + np.arange(s_cam.min() - 0.5, s_cam.max() + 0.5, 0.002)[:, None] * trk.R[:, 0]
    dia = np.full(len(line), head_diameter_m)
    once = line[views_of_points(line, dia, poses, set(), rig)[0] == 1]
    seeds: dict[int, list[tuple[np.ndarray, int, float, np.ndarray]]] = {}  # (point, frame, NCC, right centre)
    T_left_right = invert_transform(rig.T_right_left)
    for f, T, fd, has_right in used:
        if not has_right or not len(once):
            continue
        own = views_of_points(once, dia[: len(once)], {fd.index: T}, {fd.index}, rig)
        if not np.any((own[1] > 0) & (own[0] == 0)):
            continue
        T_base_right = T @ T_left_right
        images = _reread(f, False, True)
        if images is None:
            continue
        dets = det.detect(images[1], rig.right, T_base_right, member, plane_offset_m=plane, index=fd.index)
        for c in dets.candidates:
            d = T_base_right[:3, :3] @ rig.right.backproject(np.array([[c.u, c.v]]), distorted=True)[0]
            c0 = T_base_right[:3, 3].copy()
            lam = float((origin - c0) @ n) / float(d @ n)
            p = c0 + lam * d
            # Near a track: the forward pass, look-back and right views had their chance (and its
            # nominal-plane position may lie a few mm off with the locator's height error).
            if lam <= 0 or (len(known) and np.min(np.linalg.norm(known - p, axis=1)) < 0.01):
                continue
            sees = [j for j, Tj in poses.items()
                    if views_of_points(p[None], np.array([head_diameter_m]), {j: Tj}, set(), rig)[0][0]]
            if len(sees) == 1 and sees[0] != fd.index:
                seeds.setdefault(sees[0], []).append((p, fd.index, float(c.score), c0))
    for f, T, fd, has_right in used:
        if fd.index not in seeds:
            continue
        pts: list[np.ndarray] = []
        views: list[list[tuple[int, float, np.ndarray, np.ndarray]]] = []
        for p, k, sc, c0 in seeds[fd.index]:  # one point per head: the right images of several frames
            near = [i for i, q in enumerate(pts) if np.linalg.norm(q - p) < trk.merge_m]
            if near:
                views[near[0]].append((k, sc, c0, p))
            else:
                pts.append(p)
                views.append([(k, sc, c0, p)])
        images = _reread(f, True, has_right)
        if images is None:
            continue
        left, right = images
        P = np.array(pts)
        uv = rig.left.project(transform_points(invert_transform(T), P), distort=True)
        q = backproject_to_plane(rig.left, T, uv, trk.head_origin, n)
        again = det.detect(left, rig.left, T, member, right_gray=right, rig=rig,
                           predicted_base=np.where(np.isfinite(q), q, P), plane_offset_m=plane, index=fd.index)
        fd.candidates.extend(trk.add_seeded(again, rig.left, T, P, views))


def evaluate_pass(result: PassResult, ground_truth: object, rig: object, *,
                  member_id: int | None = None) -> dict:
    """Per-image protocol, detections per screw and the 3D map against the truth.

    The map's recall is over the member's visible screws in the pass's
    coverage: the same geometric rule as :func:`pass_coverage`, applied at
    the true positions (:func:`mappable`: the whole head in at least one left
    image and in at least two of the pass's images, left or right). A screw
    in one image only (behind the pass start, where only the left camera
    reaches) is outside it and belongs to the neighbouring pass; the recall
    over every screw in at least one left image is reported beside
    (``in_one_left_image``), so what the rule leaves out stays visible.

    Parameters
    ----------
    result : PassResult
    ground_truth : groundtruth.GroundTruth
    rig : StereoRig
        The raw stereo rig; the per-image protocol uses its left camera.
    member_id : int, optional
        The true member of the pass; by default the one the member line is of
        (:func:`screwsight.evaluate.metrics.match_member`).

    Returns
    -------
    dict
        ``member_id``, ``per_image`` (:class:`PassScore` as a dict) and ``map``
        (:class:`MapScore` as a dict plus ``scope``, ``in_one_left_image``,
        ``screws_in_one_image_only`` and ``errors_mm``).
    """
    from ..evaluate.metrics import match_member, score_map, score_pass

    if member_id is None:
        gm = match_member(result.member, ground_truth.members)
        member_id = None if gm is None else int(gm.id)
    t0 = time.perf_counter()
    camera = rig.left
    per_image = score_pass(result.frames, result.poses, camera, ground_truth.screws, member_id)
    vis = [s for s in ground_truth.screws if s.visible]
    mine = [s for s in vis if member_id is None or s.member_id == member_id]
    pos = np.array([s.position for s in mine], dtype=float).reshape(-1, 3)
    dia = np.array([s.head_diameter for s in mine], dtype=float)
    in_left, in_right = views_of_points(pos, dia, result.poses, result.stereo_frames, rig)
    mapped = np.array([s.position for s in result.screws], dtype=float).reshape(-1, 3)

    def score(in_scope: np.ndarray):
        scope = [s for s, k in zip(mine, in_scope) if k]
        others = [s for s in vis if s not in scope]
        return scope, score_map(mapped, np.array([s.position for s in scope]).reshape(-1, 3),
                                [int(s.id) for s in scope],
                                true_other=np.array([s.position for s in others]).reshape(-1, 3))

    scope, ms = score(mappable(in_left, in_right))
    _, ms1 = score(in_left >= 1)
    mp = ms.to_dict()
    mp["scope"] = (f"visible screws of member {member_id} with the whole head in >= 1 left and >= 2 pass images "
                   "(the pass's coverage)")
    mp["screws_in_one_image_only"] = int(np.sum(in_left + in_right == 1))
    mp["in_one_left_image"] = {"true_screws": ms1.n_true, "matched": len(ms1.matched), "recall": ms1.recall}
    mp["errors_mm"] = {str(scope[c].id): round(e * 1e3, 3) for _, c, e in ms.matched}
    return {"member_id": member_id, "per_image": per_image.to_dict(), "map": mp,
            "seconds": time.perf_counter() - t0}
