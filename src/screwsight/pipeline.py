"""The closed loop in the simulator: teach, capture, locate, plan, fly, capture along the pass.

:func:`run_closed_loop` is the whole job of the paper's section 3 on a simulated scene:

1. the PA-10 stands at a teach pose about 1 m below the LGS, looking up at a joist (the
   operator's start, a named default or any given pose; the arm's IK puts it there);
2. the stereo pair is captured there and the member located on it (our robust method,
   with the paper's horizontal-ceiling constraint by default);
3. the pass under the estimate is planned (:func:`screwsight.planning.plan_pass`);
4. the arm flies it: at every waypoint the joints are the planned ones plus the servo's
   tracking error, and the camera pose written to the recording is the arm's forward
   kinematics **of the joints as flown** (what a real robot's encoders give), never the
   plan; the image is rendered from that pose;
5. everything is saved as one recording (format 1: the teach frame and the pass frames,
   with the joints at every capture, and the scene's ground truth).

:func:`run_demo` runs it on the default scene under the morning preset, then the screw
detector and the evaluation on the recording, and writes the report folder.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .errors import ScrewsightError
from .progress import ProgressBar

__all__ = [
    "ClosedLoopResult",
    "default_teach_pose",
    "run_closed_loop",
    "run_demo",
    "TEACH_DISTANCE_M",
    "TEACH_ALONG_M",
    "PASS_SPEED_M_S",
]

#: The teach pose's camera is this far below the member's face (the paper: about 1 m).
TEACH_DISTANCE_M = 1.0
#: ... and this far along the member from the point above the robot base: straight
#: above the base the arm cannot fold its wrist close enough to the shoulder
#: (``docs/pa10.md``, "Where the arm stands").
TEACH_ALONG_M = 0.4
#: The operator's check of the teach detection: the located line's point must be this
#: close to the member aimed at (3D), m.
OPERATOR_GATE_M = 0.05
#: Camera speed along the pass, m/s (for the frames' stamps).
PASS_SPEED_M_S = 0.1
#: Joint speed of the approach from the teach pose to the first waypoint, rad/s.
APPROACH_SPEED_RAD_S = 0.5


class PipelineError(ScrewsightError):
    """The closed loop cannot start (e.g. no reachable teach pose)."""


@dataclass
class ClosedLoopResult:
    """What one closed loop did.

    Attributes
    ----------
    status : str
        ``ok``, ``not_found`` (no member located) or ``out_of_reach`` (no pass).
    reason : str or None
    recording : Path
        The recording written (teach + pass frames, joints, ground truth).
    T_base_camera_teach : ndarray (4, 4)
        Teach camera pose (FK of ``q_teach``).
    q_teach : ndarray (7,)
    locate : LocateResult
    plan : PassPlan or None
    flown_joints : list of ndarray (7,)
        Joints at each pass capture, as flown.
    flown_poses : list of ndarray (4, 4)
        FK of ``flown_joints``: the poses in the recording.
    member_id : int or None
        The true member the teach pose looked at.
    member_errors : dict
        ``angle_deg``, ``lateral_m``, ``height_m`` of the estimate (with ground truth).
    timings_s : dict
    teach_attempts : list of dict
        ``{"attempt", "status", "accepted", "reason"}`` of every look at the teach pose.
    """

    status: str
    reason: str | None
    recording: Path
    T_base_camera_teach: np.ndarray
    q_teach: np.ndarray
    locate: Any = None
    plan: Any = None
    flown_joints: list[np.ndarray] = field(default_factory=list)
    flown_poses: list[np.ndarray] = field(default_factory=list)
    member_id: int | None = None
    member_errors: dict = field(default_factory=dict)
    timings_s: dict = field(default_factory=dict)
    scene_seed: Any = None
    lighting: str = ""
    teach_attempts: list[dict] = field(default_factory=list)


def default_teach_pose(member, distance_m: float = TEACH_DISTANCE_M, along_m: float = TEACH_ALONG_M) -> np.ndarray:
    """The named default teach pose: looking straight up at ``member`` from ``distance_m`` below.

    The camera is under the member's centre line at ``along_m`` along it from the line's
    point nearest the base's z axis, the image x along the member.

    Parameters
    ----------
    member : groundtruth.Member
        ``start``, ``end`` (the operator aims at the real member).

    Returns
    -------
    T_base_camera : ndarray, shape (4, 4)
    """
    from .sim.poses import look_up_pose

    s = np.asarray(member.start, float)
    d = np.asarray(member.end, float) - s
    d = d / np.linalg.norm(d)
    t0 = -float(s[:2] @ d[:2]) / max(float(d[:2] @ d[:2]), 1e-12)
    p = s + (t0 + along_m) * d
    return look_up_pose(p - [0.0, 0.0, distance_m], d)


def _reach_teach(arm, scene, T_teach: np.ndarray | None, member_id: int | None, teach: str,
                 rng: np.random.Generator):
    """IK to the teach pose; the default one slides along the member until the arm reaches it."""
    if T_teach is not None:
        r = arm.ik(T_teach)
        if not r.ok:
            raise PipelineError(f"teach pose not reachable by the PA-10: {r.reason}")
        return r.q, member_id
    if teach == "random":
        from .sim.poses import teach_pose

        # The paper's Table 1 starts: random poses about 1 m below a joist near the
        # ceiling's centre; the operator only chooses poses the arm can take.
        for _ in range(50):
            T, mid = teach_pose(scene, rng, distance_m=TEACH_DISTANCE_M, member_id=member_id)
            r = arm.ik(T)
            if r.ok:
                return r.q, int(mid)
        raise PipelineError("no reachable random teach pose in 50 draws")
    if teach != "default":
        raise PipelineError(f"teach {teach!r}: expected 'default' or 'random'")
    member = scene.central_member() if member_id is None else scene.ground_truth.member(member_id)
    for along in (TEACH_ALONG_M, -TEACH_ALONG_M, 0.5, -0.5, 0.3, -0.3):
        r = arm.ik(default_teach_pose(member, along_m=along))
        if r.ok:
            return r.q, int(member.id)
    raise PipelineError(f"no reachable teach pose {TEACH_DISTANCE_M} m below member {member.id}")


def _operator_verdict(loc, scene, member_id: int | None) -> str:
    """Why the operator would not take this detection as the target ("" = taken).

    The paper's operator sees the current detection on a monitor and accepts it as the
    target or not; in the simulator the operator knows which joist they aimed at.
    """
    if not loc.ok:
        return str(loc.reason)
    if member_id is None:
        return ""
    from .evaluate.metrics import match_member

    got = match_member(loc.member, scene.ground_truth.members)
    if got is None or int(got.id) != int(member_id):
        return f"located member {None if got is None else got.id}, not the one aimed at ({member_id})"
    # On the member, not a phantom beside, above or below it (a bad stereo height would
    # send the pass into the ceiling or far below it).
    off = float(got.distance_to_line(np.asarray(loc.member.point, float)))
    if off > OPERATOR_GATE_M:
        return f"located line {off * 1e3:.0f} mm from the member aimed at ({member_id})"
    return ""


def run_closed_loop(
    out_rec: str | Path,
    scene: Any = "default",
    lighting: str = "morning",
    *,
    dof: int = 7,
    offset_m: float = 0.3,
    images_per_m: int = 30,
    lambda_range: tuple[float, float] | None = None,
    pass_length_m: float | None = None,
    T_base_camera_teach: np.ndarray | None = None,
    teach: str = "default",
    member_id: int | None = None,
    horizontal: bool = True,
    teach_attempts: int = 3,
    servo_error_rad: float = 1e-4,
    seed: int = 0,
    world: Any = None,
    locator: Callable[..., Any] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> ClosedLoopResult:
    """Teach, capture, locate, plan and fly one pass in the simulator; save it as a recording.

    Parameters
    ----------
    out_rec : path
        Recording folder to write (replaced if it holds a recording).
    scene : "default", int or Scene
        The ceiling (a seed for :func:`screwsight.sim.scene.generate_scene`, or a scene).
    lighting : str
        Preset name (``morning``, ``afternoon``, ``night``, ``A``, ``B``, ``C``).
    dof : {7, 4}
        The full arm or the paper's restricted arm.
    offset_m, images_per_m, lambda_range
        Passed to :func:`~screwsight.planning.plan_pass`.
    pass_length_m : float, optional
        Plan only this much of the member, centred on the teach camera's foot on the
        estimated line (a short pass for tests); default all the arm reaches.
    T_base_camera_teach : ndarray (4, 4), optional
        Teach pose; otherwise chosen by ``teach``.
    teach : {"default", "random"}
        ``default``: :func:`default_teach_pose` under ``member_id`` (the central joist by
        default); ``random``: :func:`screwsight.sim.poses.teach_pose` drawn with ``seed``
        (tilted up to 10 deg, turned, off-centre) until the arm can take it.
    horizontal : bool
        Locate with the paper's horizontal-ceiling constraint.
    teach_attempts : int
        As the paper's operator, look at the detection before accepting it: a detection
        that is not found, or (with ground truth) of another member than the one aimed
        at, is refused and the camera nudged (up to 20 mm) for another look, at most this
        many looks in all. Every look is listed in ``teach_attempts`` of the result; the
        recording holds the last one as its teach frame.
    servo_error_rad : float
        Standard deviation of each moving joint's tracking error at a capture, rad (a
        seeded, reproducible draw). The recorded pose is FK of the joints with this
        error: the camera is where the arm really is, not where the plan wanted it.
    world : World, optional
        An open simulator world of ``scene`` (reused, not closed).
    locator : callable, optional
        ``locator(left, right, rig, T_base_camera, horizontal=...) -> LocateResult``;
        default :func:`screwsight.lgs.locate.locate_member` (tests pass a stand-in to
        exercise the loop apart from the locator).
    progress : callable, optional
        ``progress(stage, done, total)`` with stage ``capture``.

    Returns
    -------
    ClosedLoopResult
    """
    from .lgs.locate import locate_member
    from .lgs.metrics import member_errors
    from .planning.ik import PA10Arm
    from .planning.trajectory import OutOfReachError, plan_pass
    from .recording import RecordingWriter
    from .sim.scene import Scene, generate_scene
    from .sim.world import World

    timings: dict[str, float] = {}
    t = time.perf_counter()
    if not isinstance(scene, Scene):
        scene = generate_scene(scene)
    own_world = world is None
    if own_world:
        world = World(scene, lighting=lighting)
    timings["scene_and_world"] = time.perf_counter() - t
    arm = PA10Arm(dof=dof)
    rng = np.random.default_rng(seed)
    moving = np.zeros(7, bool)
    moving[arm.active] = True

    def as_flown(q_cmd: np.ndarray) -> np.ndarray:
        err = rng.normal(0.0, servo_error_rad, 7) * moving if servo_error_rad > 0 else 0.0
        return arm.clip(q_cmd + err)

    try:
        q_teach_cmd, member_id = _reach_teach(arm, scene, T_base_camera_teach, member_id, teach, rng)
        T_aim = arm.fk(q_teach_cmd)
        out_rec = Path(out_rec)
        with RecordingWriter(out_rec, world.rig, overwrite=True) as writer:
            writer.write_ground_truth(scene.ground_truth)
            t = time.perf_counter()
            attempts: list[dict] = []
            for attempt in range(max(1, teach_attempts)):
                if attempt:
                    # The operator nudges the camera (up to 20 mm sideways) and looks again.
                    T_nudge = T_aim.copy()
                    T_nudge[:2, 3] += rng.uniform(-0.02, 0.02, 2)
                    r = arm.ik(T_nudge, q_seed=q_teach_cmd)
                    if r.ok:
                        q_teach_cmd = r.q
                q_teach = as_flown(q_teach_cmd)
                T_teach = arm.fk(q_teach)
                cap = world.capture(T_teach)
                loc = (locator or locate_member)(cap.left, cap.right, world.rig, T_teach, horizontal=horizontal)
                loc.frame = 0
                verdict = _operator_verdict(loc, scene, member_id)
                attempts.append({"attempt": attempt + 1, "status": loc.status, "accepted": not verdict,
                                 "reason": verdict or None})
                if not verdict:
                    break
            writer.write(cap.left, cap.right, T_teach, stamp=0.0, role="teach", joints=q_teach)
            timings["teach_and_locate"] = time.perf_counter() - t
            res = ClosedLoopResult("ok", None, out_rec, T_teach, q_teach, locate=loc, member_id=member_id,
                                   scene_seed=scene.seed, lighting=world.lighting.name, teach_attempts=attempts)
            if member_id is not None and loc.ok:
                gm = scene.ground_truth.member(member_id)
                res.member_errors = member_errors(loc.member, gm, T_teach, horizontal=horizontal)
            if verdict:
                res.status = "not_found"
                res.reason = "teach frame: " + "; ".join(f"attempt {a['attempt']}: {a['reason']}" for a in attempts)
                res.timings_s = timings
                return res
            if pass_length_m is not None:
                lam_t = float((T_teach[:3, 3] - loc.member.point) @ loc.member.direction)
                lambda_range = (lam_t - 0.5 * pass_length_m, lam_t + 0.5 * pass_length_m)
            t = time.perf_counter()
            try:
                plan = plan_pass(loc.member, arm, offset_m=offset_m, images_per_m=images_per_m,
                                 T_base_camera_start=T_teach, q_start=q_teach, lambda_range=lambda_range)
            except OutOfReachError as exc:
                res.status, res.reason = "out_of_reach", str(exc)
                res.timings_s = timings
                return res
            timings["plan"] = time.perf_counter() - t
            res.plan = plan
            t = time.perf_counter()
            approach = float(np.max(np.abs(plan.joints[0] - q_teach))) / APPROACH_SPEED_RAD_S
            n = len(plan.joints)
            for k, (q_cmd, lam) in enumerate(zip(plan.joints, plan.lambdas)):
                q = as_flown(q_cmd)
                T = arm.fk(q)  # the pose as flown, from the joints
                cap = world.capture(T)
                stamp = 1.0 + approach + (lam - plan.lambdas[0]) / PASS_SPEED_M_S
                writer.write(cap.left, cap.right, T, stamp=stamp, role="pass", joints=q)
                res.flown_joints.append(q)
                res.flown_poses.append(T)
                if progress is not None:
                    progress("capture", k + 1, n)
            timings["fly_and_capture"] = time.perf_counter() - t
        res.timings_s = timings
        return res
    finally:
        if own_world:
            world.close()


# ---------------------------------------------------------------------------- demo


def _stage(msg: str) -> None:
    print(f"- {msg}", file=sys.stderr, flush=True)


def run_demo(
    out_dir: str | Path = "screwsight-out",
    *,
    world: Any = None,
    images_per_m: int = 30,
    pass_length_m: float | None = None,
) -> int:
    """``screwsight demo``: the closed loop on the default scene, morning light; report.

    Writes ``out_dir/recording/`` (the run as a recording), ``out_dir/plan.json`` and
    ``plan.csv``, ``out_dir/result.json`` (the ``screwsight run`` result format),
    ``out_dir/report.md`` and its PNGs, and prints a short report.

    Parameters
    ----------
    out_dir : path
    world : World, optional
        An open simulator world to use instead of building the default scene (tests);
        it is not closed.
    images_per_m, pass_length_m
        As in :func:`run_closed_loop` (the demo: 30 per metre, all the arm reaches).

    Returns
    -------
    int
        0, or 3 when no member was located or it was out of reach.
    """
    from .cli import EXIT_NOT_FOUND
    from .errors import OutputError
    from .fileio import atomic_write_json, atomic_write_text
    from .recording import FRAMES_FILE, Recording
    from .sim.scene import generate_scene
    from .sim.world import World

    out = Path(out_dir)
    if (out / FRAMES_FILE).exists():
        # Its result.json / plan.json would be replaced by the demo's: a report folder is not a recording.
        raise OutputError(f"{out}: is a recording ({FRAMES_FILE}); the demo writes a report folder: "
                          "give --out a new or report folder")
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    print(f"screwsight demo: default scene, morning light, PA-10-7C, {images_per_m} images/m, 300 mm offset",
          file=sys.stderr)
    t = time.perf_counter()
    own_world = world is None
    if own_world:
        _stage("building the scene and the renderer")
        world = World(generate_scene("default"), lighting="morning")
    scene = world.scene
    t_build = time.perf_counter() - t
    bar = ProgressBar("  flying the pass", 1)
    try:
        _stage("teach pose, capture, locate the member, plan the pass")
        res = run_closed_loop(out / "recording", scene, world.lighting.name, world=world,
                              images_per_m=images_per_m, pass_length_m=pass_length_m,
                              progress=lambda stage, d, n: bar.update(d, total=n))
    finally:
        if own_world:
            world.close()
    res.timings_s["scene_and_world"] = t_build
    loc = res.locate
    report: dict[str, Any] = {"status": res.status, "reason": res.reason, "timings_s": res.timings_s}
    if res.status != "ok":
        print(f"screwsight demo: {res.status}: {res.reason}", file=sys.stderr)
        atomic_write_json(out / "result.json", {"status": "not_found", "reason": res.reason,
                                                "member": None if loc is None or loc.member is None
                                                else loc.member.to_json()})
        return EXIT_NOT_FOUND
    plan = res.plan
    atomic_write_json(out / "plan.json", {"status": "ok", **plan.to_json()})
    atomic_write_text(out / "plan.csv", plan.to_csv())

    rec = Recording(res.recording)
    gt = rec.ground_truth
    screws_result = evaluation = None
    try:
        from .screws.mapping import evaluate_pass, map_pass
    except ImportError:
        map_pass = None
    if map_pass is not None:
        _stage("detecting and mapping the screws along the pass")
        t = time.perf_counter()
        passes = rec.passes
        bar2 = ProgressBar("  detecting screws", len(passes))
        screws_result = map_pass(passes, rec.rig, loc.member, progress=bar2.update)
        res.timings_s["detect_and_map"] = time.perf_counter() - t
        evaluation = evaluate_pass(screws_result, gt, rec.rig, member_id=res.member_id)
    _stage("writing the report")
    run_doc: dict[str, Any] = {"status": "ok", "member": loc.member.to_json(), "frames": [], "screws": []}
    if screws_result is not None:
        run_doc["frames"] = [{"index": f.index, "candidates": [c.to_dict() for c in f.candidates]}
                             for f in screws_result.frames]
        run_doc["screws"] = [s.to_dict() for s in screws_result.screws]
        run_doc["coverage"] = screws_result.coverage_json()
        run_doc["skipped"] = screws_result.skipped
        run_doc["evaluation"] = evaluation
    atomic_write_json(out / "result.json", run_doc)
    figures = _figures(out, rec, res, scene, screws_result)
    summary = _summary(res, rec, scene, screws_result, evaluation, time.perf_counter() - t_all)
    atomic_write_text(out / "report.md", _markdown(summary, figures, res, evaluation))
    report.update(summary)
    atomic_write_json(out / "report.json", report)
    print(_terminal(summary))
    print(f"report: {out / 'report.md'}")
    return 0


def _summary(res: ClosedLoopResult, rec, scene, screws_result, evaluation, seconds: float) -> dict:
    plan = res.plan
    P = np.array([T[:3, 3] for T in res.flown_poses])
    gm = scene.ground_truth.member(res.member_id) if res.member_id is not None else None
    s: dict[str, Any] = {
        "lgs_angle_error_deg": res.member_errors.get("angle_deg"),
        "lgs_lateral_error_mm": None if not res.member_errors else 1e3 * res.member_errors["lateral_m"],
        "lgs_height_error_mm": None if not res.member_errors else 1e3 * res.member_errors["height_m"],
        "pass_length_m": plan.length_m,
        "pass_frames": len(res.flown_poses),
        "teach_looks": len(res.teach_attempts),
        "teach_attempts": res.teach_attempts,
        "skipped_waypoints": len(plan.skipped),
        "cut": plan.cut,
        "max_plan_vs_flown_mm": float(max(np.linalg.norm(T[:3, 3] - W[:3, 3])
                                          for T, W in zip(res.flown_poses, plan.waypoints)) * 1e3),
        "seconds": seconds,
    }
    if gm is not None and len(P):
        # Lateral offset of the flown camera from the true centre line, seen from below.
        d = gm.direction
        rel = P - gm.start
        lat = rel - np.outer(rel @ d, d)
        lat[:, 2] = 0.0
        s["camera_track_off_member_mm"] = float(np.max(np.linalg.norm(lat, axis=1)) * 1e3)
    if evaluation is not None:
        m = evaluation["map"]
        s.update({
            "screws_present": m["true_screws"],
            "screws_found": m["matched"],
            "screws_mapped": m["mapped_screws"],
            "map_recall": m["recall"],
            "map_precision": m["precision"],
            "error_median_mm": m["error_median_mm"],
            "error_p95_mm": m["error_p95_mm"],
            "per_image_hit_ratio": evaluation["per_image"]["hit_ratio"],
            "fp_per_image": evaluation["per_image"]["fp_per_image"],
        })
    return s


def _fmt(x: Any, spec: str) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _terminal(s: dict) -> str:
    lines = [
        "",
        "screwsight demo — result",
        *(f"  teach:        look {a['attempt']} refused: {a['reason']}" for a in s["teach_attempts"]
          if not a["accepted"]),
        f"  LGS member:   angle error {_fmt(s['lgs_angle_error_deg'], '.3f')} deg, lateral "
        f"{_fmt(s['lgs_lateral_error_mm'], '.1f')} mm, height {_fmt(s['lgs_height_error_mm'], '.1f')} mm",
        f"  pass:         {s['pass_length_m']:.3f} m, {s['pass_frames']} frames"
        + (f", {s['skipped_waypoints']} waypoints skipped" if s["skipped_waypoints"] else "")
        + (f"; camera within {s['camera_track_off_member_mm']:.1f} mm of the true member (seen from below)"
           if "camera_track_off_member_mm" in s else ""),
    ]
    if "screws_present" in s:
        lines.append(
            f"  screws:       {s['screws_found']} of {s['screws_present']} found "
            f"({s['screws_mapped']} mapped, precision {_fmt(s['map_precision'], '.3f')}); 3D error median "
            f"{_fmt(s['error_median_mm'], '.2f')} mm, p95 {_fmt(s['error_p95_mm'], '.2f')} mm"
        )
    else:
        lines.append("  screws:       the screw detector is not there yet: nothing detected, nothing reported")
    lines.append(f"  time:         {s['seconds']:.1f} s")
    return "\n".join(lines)


def _markdown(s: dict, figures: dict, res: ClosedLoopResult, evaluation) -> str:
    plan = res.plan
    out = [
        "# screwsight demo report",
        "",
        f"Simulated scene `{res.scene_seed}`, {res.lighting} lighting, PA-10-7C, {plan.images_per_m} images per "
        f"metre, {plan.offset_m * 1e3:.0f} mm below the member.",
        "",
        "| quantity | value |",
        "| --- | --- |",
        f"| LGS angle error | {_fmt(s['lgs_angle_error_deg'], '.3f')} deg |",
        f"| LGS lateral / height error | {_fmt(s['lgs_lateral_error_mm'], '.1f')} / "
        f"{_fmt(s['lgs_height_error_mm'], '.1f')} mm |",
        f"| pass length | {s['pass_length_m']:.3f} m (lambda {plan.lambda_range[0]:+.3f} .. "
        f"{plan.lambda_range[1]:+.3f} m) |",
        f"| pass frames | {s['pass_frames']} (+ 1 teach frame) |",
        f"| looks at the teach pose | {s['teach_looks']} |",
        f"| waypoints skipped | {s['skipped_waypoints']} |",
        f"| flown vs planned camera position (servo error) | max {s['max_plan_vs_flown_mm']:.2f} mm |",
    ]
    if "camera_track_off_member_mm" in s:
        out.append(f"| camera off the true member, seen from below | max {s['camera_track_off_member_mm']:.1f} mm |")
    if "screws_present" in s:
        out += [
            f"| screws found / present | {s['screws_found']} / {s['screws_present']} |",
            f"| screws mapped (precision) | {s['screws_mapped']} ({_fmt(s['map_precision'], '.3f')}) |",
            f"| 3D error median / p95 | {_fmt(s['error_median_mm'], '.2f')} / {_fmt(s['error_p95_mm'], '.2f')} mm |",
            f"| per-image hit ratio, FP per image | {_fmt(s['per_image_hit_ratio'], '.3f')}, "
            f"{_fmt(s['fp_per_image'], '.2f')} |",
        ]
    out.append(f"| run time | {s['seconds']:.1f} s |")
    out.append("")
    for a in res.teach_attempts:
        if not a["accepted"]:
            out.append(f"- teach look {a['attempt']} refused: {a['reason']}")
    for c in plan.cut:
        out.append(f"- pass cut at the {c['side']} (lambda {c['lambda']:+.3f} m): {c['reason']}")
    for sk in plan.skipped:
        out.append(f"- waypoint {sk['index']} skipped: {sk['reason']}")
    out.append("")
    captions = {
        "teach_overlay": "Teach frame: detected lines (blue), the chosen group (yellow), the member's segment (red).",
        "top_view": "Seen from above: true members (grey), the target (black), the estimate (red dashed), "
                    "the camera track as flown (blue), true screws (green), mapped screws (red x); "
                    "below, the camera's lateral offset from the true centre line.",
        "detections": "Pass frames: candidates (red squares), true screws projected (green circles).",
    }
    for key, name in figures.items():
        out += [f"## {key.replace('_', ' ')}", "", captions.get(key, ""), "", f"![{key}]({name})", ""]
    out += ["Files: `recording/` (the run, format 1), `plan.json`/`plan.csv`, `result.json`, `report.json`.", ""]
    return "\n".join(out)


def _figures(out: Path, rec, res: ClosedLoopResult, scene, screws_result) -> dict:
    """Write the report's PNGs; return ``{key: file name}``."""
    import cv2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .fileio import atomic_write_bytes
    from .lgs.overlay import draw_overlay

    figs: dict[str, str] = {}

    def save_rgb(name: str, rgb: np.ndarray) -> None:
        ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        if ok:
            atomic_write_bytes(out / name, buf.tobytes())

    teach = rec.teach
    save_rgb("teach_overlay.png", draw_overlay(teach.load_left(), res.locate))
    figs["teach_overlay"] = "teach_overlay.png"

    # Top view.
    gt = scene.ground_truth
    gm = gt.member(res.member_id) if res.member_id is not None else None
    P = np.array([T[:3, 3] for T in res.flown_poses])
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6.5), gridspec_kw={"height_ratios": [2.2, 1.0]})
    for m in gt.members:
        ax.plot([m.start[0], m.end[0]], [m.start[1], m.end[1]], color="0.75", lw=3 if m.kind != "carrying" else 1.5,
                zorder=1)
    if gm is not None:
        ax.plot([gm.start[0], gm.end[0]], [gm.start[1], gm.end[1]], color="k", lw=2, zorder=2, label="true member")
        scr = [s_ for s_ in gt.screws if s_.member_id == gm.id]
        if scr:
            S = np.array([s_.position for s_ in scr])
            ax.scatter(S[:, 0], S[:, 1], s=18, facecolors="none", edgecolors="g", zorder=4, label="true screws")
    est = res.locate.member
    lam = np.array([res.plan.lambda_range[0] - 0.2, res.plan.lambda_range[1] + 0.2])
    E = est.point + np.outer(lam, est.direction)
    ax.plot(E[:, 0], E[:, 1], "r--", lw=1.2, zorder=3, label="estimated member")
    ax.plot(P[:, 0], P[:, 1], ".", color="tab:blue", ms=4, zorder=3, label="camera track (as flown)")
    ax.plot(*res.T_base_camera_teach[:2, 3], "b^", ms=8, label="teach pose")
    ax.plot(0, 0, "ks", ms=8, label="robot base")
    if screws_result is not None and screws_result.screws:
        M = np.array([s_.position for s_ in screws_result.screws])
        ax.scatter(M[:, 0], M[:, 1], marker="x", c="r", s=25, zorder=5, label="mapped screws")
    # Equal scale with the x range fixed (both panels share it): the y range
    # is set from the axes' shape after layout (matplotlib's own equal aspect
    # with fixed limits warns and ignores one of them).
    cx, cy = 0.5 * (P[:, 0].min() + P[:, 0].max()), float(np.mean(P[:, 1]))
    half = 0.5 * (P[:, 0].max() - P[:, 0].min()) + 0.3
    ax.set_xlim(cx - half, cx + half)
    ax.set_xlabel("base x [m]")
    ax.set_ylabel("base y [m]")
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    ax.set_title("seen from above")
    if gm is not None:
        d = gm.direction
        rel = P - gm.start
        along = rel @ d
        lat = rel - np.outer(along, d)
        side = np.cross([0.0, 0.0, 1.0], d)
        ax2.plot(gm.start[0] + along * d[0], 1e3 * (lat @ side), ".-", color="tab:blue", ms=3)
        ax2.axhline(0, color="k", lw=0.8)
        ax2.axhspan(-1e3 * gm.width / 2, 1e3 * gm.width / 2, color="0.85", zorder=0, label="member face")
        ax2.legend(loc="upper right", fontsize=7)
        ax2.set_xlabel("base x [m]")
        ax2.set_ylabel("camera off centre line [mm]")
    fig.tight_layout()
    box = ax.get_window_extent()
    half_y = half * box.height / box.width
    ax.set_ylim(cy - half_y, cy + half_y)
    ax2.set_xlim(ax.get_xlim())
    fig.savefig(out / "top_view.png", dpi=110)
    plt.close(fig)
    figs["top_view"] = "top_view.png"

    # Detections on a few frames.
    if screws_result is not None and screws_result.frames:
        from .evaluate.metrics import project_screws

        frames = screws_result.frames
        picks = [frames[i] for i in sorted({len(frames) // 5, len(frames) // 2, (4 * len(frames)) // 5})]
        tiles = []
        cam = rec.rig.left
        S = np.array([s_.position for s_ in gt.screws]).reshape(-1, 3)
        D = np.array([s_.head_diameter for s_ in gt.screws])
        for fd in picks:
            fr = rec.by_index(fd.index)
            img = fr.load_left()
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if img.ndim == 2 else img.copy()
            uv, dpx, inv = project_screws(S, D, cam, fr.T_base_camera)
            for (u, v), r, ok in zip(uv, dpx, inv):
                if ok:
                    cv2.circle(img, (int(round(u)), int(round(v))), int(max(r, 4)), (0, 220, 0), 1, cv2.LINE_AA)
            for c in fd.candidates:
                cv2.rectangle(img, (int(c.u) - 8, int(c.v) - 8), (int(c.u) + 8, int(c.v) + 8), (255, 40, 40), 1)
            cv2.putText(img, f"frame {fd.index}: {len(fd.candidates)} candidates", (8, 22),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 0), 1, cv2.LINE_AA)
            tiles.append(img)
        save_rgb("detections.png", np.concatenate(tiles, axis=0) if tiles else np.zeros((10, 10, 3), np.uint8))
        figs["detections"] = "detections.png"
    return figs
