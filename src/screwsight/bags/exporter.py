"""Write a recording (and optionally a ``screwsight run`` result) as a rosbag2 MCAP bag.

Topics (frame ids in brackets; every name can be changed by argument):

==================================  ==================================  =================================
topic                               type                                content
==================================  ==================================  =================================
``/stereo/left/image_raw``          sensor_msgs/Image (rgb8 or mono8)   raw left image [left optical]
``/stereo/right/image_raw``         sensor_msgs/Image                   raw right image [right optical]
``/stereo/{left,right}/camera_info`` sensor_msgs/CameraInfo             left.yaml / right.yaml, each frame
``/tf``                             tf2_msgs/TFMessage                  ``base_link -> left optical`` per frame
``/tf_static``                      tf2_msgs/TFMessage (latched)        ``left optical -> right optical``
``/screwsight/approach_poses``      geometry_msgs/PoseArray (latched)   one pose per screw [base_link]
``/screwsight/markers``             visualization_msgs/MarkerArray      member plate, screw heads, labels
``/screwsight/ground_truth``        visualization_msgs/MarkerArray      members, screws (simulated recordings)
``/screwsight/frame_role``          std_msgs/String                     ``teach``/``pass``, per frame with a role
``/joint_states``                   sensor_msgs/JointState              ``joint_1``..., per frame with joints
==================================  ==================================  =================================

With ``compressed=True`` the images go as lossless PNG ``sensor_msgs/CompressedImage``
on ``.../image_raw/compressed`` instead. Message log times are the frames'
stamps. A frame that cannot be used (its frames.jsonl line, or one of its
images) is left out of the bag and reported (:attr:`ExportReport.skipped`, a
warning each); the export goes on. The bag is written under a temporary name beside ``out`` and renamed
when complete, so ``out`` is never a half-written bag.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ImageError, RecordingError
from ..fileio import read_json
from ..transforms import invert_transform, look_at_rotation, make_transform
from ._common import ROLE_TOPIC, BagError, s_to_ns
from .images import compressed_to_msg, image_to_msg
from .rosmsg import BagWriter, camera_info_msg, header, pose_msg, tf_message, transform_stamped

__all__ = ["export_bag", "ExportReport", "approach_poses", "result_markers", "ground_truth_markers",
           "ROLE_TOPIC", "JOINTS_TOPIC", "GT_TOPIC"]

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"

#: Joint angles of frames that have them, named ``joint_1`` ... (a recording keeps no names).
JOINTS_TOPIC = "/joint_states"
#: Markers of a simulated recording's ground truth.
GT_TOPIC = "/screwsight/ground_truth"

#: Head diameter drawn for a screw whose result gives none (the paper's screws), metres.
DEFAULT_HEAD_DIAMETER_M = 0.008


@dataclass
class ExportReport:
    """What :func:`export_bag` wrote.

    Attributes
    ----------
    out : str
    frames : int
        Frames written.
    topics : dict
        Topic -> messages written.
    warnings : list of str
        One line each, a skipped frame's included.
    skipped : list of dict
        ``{"index", "line", "reason"}`` (``line`` for a frames.jsonl line left
        out, as in a run's result) of each frame not exported.
    """

    out: str
    frames: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    skipped: list[dict[str, Any]] = field(default_factory=list)


def _approach_from_screw(s: dict[str, Any], x_hint: np.ndarray, where: str) -> tuple[np.ndarray, bool]:
    """``T_base_approach`` of one screw, and whether the result gave it.

    Accepted forms of ``s["approach"]`` (``screwsight run`` writes the first
    two together): ``{"position": [x, y, z], "axis": [ax, ay, az]}`` (axis =
    the direction the bit advances, into the ceiling; x is put along the
    member); ``{"T_base_tool": 4x4}``; a bare 4x4 matrix. Without one: at
    ``s["position"]`` with the axis straight up (+z of base: the ceiling is
    parallel to the floor, the paper's assumption), which is reported.
    """
    from ..transforms import check_rigid

    # Results round to 6 decimals in JSON; 1e-5 accepts that and still refuses a non-rotation.
    tol = 1e-5
    a = s.get("approach", s.get("approach_pose"))
    if isinstance(a, dict):
        pos = a.get("position", s.get("position"))
        axis = a.get("axis", a.get("direction"))
        if pos is not None and axis is not None:
            return _pose_along(pos, axis, x_hint, where), True
        for key in ("T_base_tool", "T_base_approach", "T", "pose"):
            if key in a and np.asarray(a[key]).shape == (4, 4):
                return check_rigid(a[key], f"{where}.approach.{key}", tol=tol), True
    elif a is not None and np.asarray(a).shape == (4, 4):
        return check_rigid(a, f"{where}.approach", tol=tol), True
    if "position" not in s:
        raise BagError(f"{where}: screw has no position")
    return _pose_along(s["position"], [0.0, 0.0, 1.0], x_hint, where), False


def _vec3(value: Any, where: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise BagError(f"{where}: not a numeric 3-vector ({value!r})") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise BagError(f"{where}: not a finite 3-vector ({value!r})")
    return v


def _pose_along(position: Any, axis: Any, x_hint: np.ndarray, where: str) -> np.ndarray:
    p, z = _vec3(position, f"{where}: position"), _vec3(axis, f"{where}: approach axis")
    if np.linalg.norm(z) == 0:
        raise BagError(f"{where}: approach axis is zero")
    hint = x_hint if abs(float(np.dot(x_hint, z)) / np.linalg.norm(z)) < 0.99 else np.array([1.0, 0.0, 0.0])
    if abs(float(np.dot(hint, z)) / np.linalg.norm(z)) >= 0.99:
        hint = np.array([0.0, 1.0, 0.0])
    return make_transform(look_at_rotation(z, hint), p)


def approach_poses(result: dict[str, Any], where: str = "result") -> tuple[list[np.ndarray], int]:
    """Every screw's approach pose ``T_base_approach`` (z = approach axis, x along the member).

    Returns
    -------
    poses : list of ndarray (4, 4)
    n_default : int
        How many had no approach pose in the result (see :func:`_approach_from_screw`).
    """
    member = result.get("member") or {}
    if not isinstance(member, dict):
        raise BagError(f"{where}: member is not an object")
    x_hint = np.asarray(member.get("direction", [1.0, 0.0, 0.0]), dtype=float).reshape(-1)
    if x_hint.shape != (3,) or not np.all(np.isfinite(x_hint)) or np.linalg.norm(x_hint) == 0:
        raise BagError(f"{where}: member.direction must be a non-zero 3-vector")
    x_hint = x_hint / np.linalg.norm(x_hint)
    poses, n_default = [], 0
    for k, s in enumerate(result.get("screws") or []):
        if not isinstance(s, dict):
            raise BagError(f"{where}: screws[{k}] is not an object")
        T, given = _approach_from_screw(s, x_hint, f"{where}: screws[{k}]")
        poses.append(T)
        n_default += 0 if given else 1
    return poses, n_default


def _marker(ts: Any, hdr: Any, ns: str, mid: int, mtype: int, T: np.ndarray, scale: tuple[float, float, float],
            rgba: tuple[float, float, float, float], text: str = "", action: int = 0) -> Any:
    """One ``visualization_msgs/Marker`` at pose ``T`` (in ``hdr.frame_id``), never expiring."""
    M = ts.types["visualization_msgs/msg/Marker"]
    C = ts.types["std_msgs/msg/ColorRGBA"]
    V3 = ts.types["geometry_msgs/msg/Vector3"]
    fields = M.__dataclass_fields__
    kw: dict[str, Any] = dict(
        header=hdr, ns=ns, id=mid, type=mtype, action=action, pose=pose_msg(ts, T),
        scale=V3(x=float(scale[0]), y=float(scale[1]), z=float(scale[2])),
        color=C(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3])),
        lifetime=ts.types["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
        points=[], colors=[], text=text, mesh_resource="", mesh_use_embedded_materials=False,
    )
    # ROS 2 Iron+ markers carry texture and mesh-file fields; ROS 1 and Humble lack some.
    if "texture_resource" in fields:
        kw.update(
            texture_resource="",
            texture=ts.types["sensor_msgs/msg/CompressedImage"](header=hdr, format="", data=np.zeros(0, np.uint8)),
            uv_coordinates=[],
        )
    if "mesh_file" in fields:
        kw["mesh_file"] = ts.types["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8))
    return M(**{k: v for k, v in kw.items() if k in fields})


def _box_along(start: np.ndarray, end: np.ndarray, thick: float) -> tuple[np.ndarray, float]:
    """Pose (x along start->end, z up-ish) of a box whose lower face holds the segment, and its length."""
    v = end - start
    length = float(np.linalg.norm(v))
    v = v / length
    up = np.array([0.0, 0.0, 1.0]) if abs(v[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    # x exactly along the member (tilted or not), z the up direction made perpendicular to it.
    z = up - v * float(up @ v)
    z /= np.linalg.norm(z)
    R = np.column_stack([v, np.cross(z, v), z])
    return make_transform(R, (start + end) / 2 + z * thick / 2), length


def ground_truth_markers(ts: Any, hdr: Any, gt: Any) -> list[Any]:
    """Markers of a recording's ``ground_truth.json``: members as boxes, visible screw heads as grey discs."""
    M = ts.types["visualization_msgs/msg/Marker"]
    out = [_marker(ts, hdr, "", 0, M.ARROW, np.eye(4), (1, 1, 1), (0, 0, 0, 0), action=M.DELETEALL)]
    for m in gt.members:
        T, length = _box_along(np.asarray(m.start, float), np.asarray(m.end, float), float(m.depth))
        out.append(_marker(ts, hdr, "gt_members", int(m.id), M.CUBE, T, (length, float(m.width), float(m.depth)),
                           (0.6, 0.6, 0.65, 0.5)))
    for sc in gt.screws:
        if not sc.visible:
            continue
        out.append(_marker(ts, hdr, "gt_screws", int(sc.id), M.CYLINDER,
                           make_transform(np.eye(3), np.asarray(sc.position, float)),
                           (float(sc.head_diameter), float(sc.head_diameter), 0.001), (0.8, 0.8, 0.8, 0.8)))
    return out


def result_markers(ts: Any, hdr: Any, result: dict[str, Any], where: str = "result") -> list[Any]:
    """``visualization_msgs/Marker`` list: a DELETEALL, the member's underside plate, screw heads, labels.

    The plate is drawn along the member's centre line over the screws' span
    (plus 0.1 m each side), or over ``member.start``/``end`` when given, or
    1 m centred on ``member.point``; it is ``width`` wide and 5 mm thick with
    its lower face on the measured underside.
    """
    M = ts.types["visualization_msgs/msg/Marker"]

    def marker(*args: Any, **kw: Any) -> Any:
        return _marker(ts, hdr, *args, **kw)

    out = [marker("", 0, M.ARROW, np.eye(4), (1, 1, 1), (0, 0, 0, 0), action=M.DELETEALL)]
    screws = result.get("screws") or []
    member = result.get("member")
    if member:
        try:
            q = np.asarray(member["point"], dtype=float).reshape(3)
            v = np.asarray(member["direction"], dtype=float).reshape(3)
            width = float(member.get("width", 0.025))
        except (AttributeError, KeyError, TypeError, ValueError):
            raise BagError(f"{where}: member needs point [x, y, z], direction [dx, dy, dz] and a width") from None
        v = v / np.linalg.norm(v)
        if "start" in member and "end" in member:
            a = float(np.dot(np.asarray(member["start"], float) - q, v))
            b = float(np.dot(np.asarray(member["end"], float) - q, v))
        elif screws:
            lam = [float(np.dot(_vec3(s["position"], f"{where}: screws[{k}].position") - q, v))
                   for k, s in enumerate(screws) if isinstance(s, dict) and "position" in s]
            a, b = (min(lam) - 0.1, max(lam) + 0.1) if lam else (-0.5, 0.5)
        else:
            a, b = -0.5, 0.5
        a, b = min(a, b), max(a, b)
        thick = 0.005
        T, length = _box_along(q + a * v, q + b * v, thick)
        out.append(marker("member", 0, M.CUBE, T, (length, width, thick), (0.85, 0.65, 0.3, 0.6)))
    for k, s in enumerate(screws):
        if "position" not in s:
            raise BagError(f"{where}: screws[{k}] has no position")
        p = _vec3(s["position"], f"{where}: screws[{k}].position")
        try:
            d = float(s.get("head_diameter", DEFAULT_HEAD_DIAMETER_M))
            score = float(s.get("score", 1.0))
        except (TypeError, ValueError):
            raise BagError(f"{where}: screws[{k}]: head_diameter and score must be numbers") from None
        # Head as a thin disc on the visible face (its centre is the screw's position).
        out.append(marker("screws", k, M.CYLINDER, make_transform(np.eye(3), p), (d, d, 0.002),
                          (1.0 - score, score, 0.1, 0.9)))
        label = f"{s.get('id', k)}: {score:.2f}" + (f" ({s['views']} views)" if "views" in s else "")
        out.append(marker("labels", k, M.TEXT_VIEW_FACING, make_transform(np.eye(3), p - [0, 0, 0.02]),
                          (0.0, 0.0, 0.01), (1, 1, 1, 1), text=label))
    return out


def export_bag(
    rec: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    result: str | os.PathLike[str] | dict[str, Any] | None = None,
    base_frame: str = "base_link",
    left_frame: str = "left_camera_optical_frame",
    right_frame: str = "right_camera_optical_frame",
    namespace: str = "/stereo",
    compressed: bool = False,
    distro: str = "jazzy",
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ExportReport:
    """Write recording ``rec`` as a rosbag2 MCAP bag ``out``.

    Parameters
    ----------
    rec : path
        Recording folder (format 1).
    out : path
        ``*.mcap``: a single MCAP file (opens in Foxglove; ``ros2 bag play
        out.mcap``); any other name: a rosbag2 folder with ``metadata.yaml``.
    result : path or dict, optional
        A ``screwsight run`` result; its screws' approach poses and markers
        are added.
    base_frame, left_frame, right_frame : str
        TF frame ids written.
    namespace : str
        Prefix of the image and camera_info topics.
    compressed : bool
        Lossless PNG ``CompressedImage`` instead of raw ``Image``.
    distro : {"humble", "jazzy"}
        Message definitions embedded.
    overwrite : bool
        Replace an existing ``out``.

    Returns
    -------
    ExportReport
    """
    from ..recording import Recording

    out = Path(out)
    if out.exists() and not overwrite:
        raise BagError(f"{out}: exists already (use --overwrite to replace it)")
    recording = Recording(rec)
    res = _load_result(result)
    report = ExportReport(out=str(out))
    report.warnings += list(recording.warnings)
    report.skipped += recording.skipped_json()
    # Errors in the result name its file (or "result" for a dict).
    where = "result" if result is None or isinstance(result, dict) else str(result)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        bagdir = tmpdir / (out.stem if out.suffix == ".mcap" else out.name)
        _write(recording, res, where, bagdir, report, base_frame, left_frame, right_frame, namespace.rstrip("/"),
               compressed, distro, progress)
        src = bagdir / f"{bagdir.name}.mcap" if out.suffix == ".mcap" else bagdir
        if overwrite and out.exists():
            if out.is_dir():
                shutil.rmtree(out)
            else:
                out.unlink()
        os.replace(src, out)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    return report


def _load_result(result: str | os.PathLike[str] | dict[str, Any] | None) -> dict[str, Any] | None:
    if result is None or isinstance(result, dict):
        return result
    p = Path(result)
    data = read_json(p, BagError)
    if not isinstance(data, dict):
        raise BagError(f"{p}: a result file holds a JSON object")
    return data


def _write(recording: Any, res: dict[str, Any] | None, where: str, bagdir: Path, report: ExportReport, base_frame: str,
           left_frame: str, right_frame: str, ns: str, compressed: bool, distro: str,
           progress: Callable[[int, int], None] | None) -> None:
    rig = recording.rig
    frames = recording.frames
    if not frames:
        raise RecordingError(f"{recording.path}: has no frames to export")
    img_type = COMPRESSED if compressed else IMAGE
    suffix = "/image_raw/compressed" if compressed else "/image_raw"
    topics = {
        "left": f"{ns}/left{suffix}", "right": f"{ns}/right{suffix}",
        "left_info": f"{ns}/left/camera_info", "right_info": f"{ns}/right/camera_info",
    }
    counts: dict[str, int] = {}
    with BagWriter(bagdir, "mcap", distro) as w:
        ts = w.typestore

        def put(topic: str, msgtype: str, t_ns: int, msg: Any, latched: bool = False) -> None:
            w.write(topic, msgtype, t_ns, msg, latched)
            counts[topic] = counts.get(topic, 0) + 1

        t0 = s_to_ns(frames[0].stamp)
        T_left_right = invert_transform(rig.T_right_left)
        put("/tf_static", TF, t0, tf_message(ts, [transform_stamped(ts, t0, left_frame, right_frame, T_left_right)]),
            latched=True)
        if res is not None:
            hdr = header(ts, t0, base_frame)
            poses, n_default = approach_poses(res, where)
            if n_default:
                report.warnings.append(
                    f"{n_default} screw(s) have no approach pose in the result: written at the screw's "
                    "position with the approach axis straight up (+z of base)"
                )
            PA = ts.types["geometry_msgs/msg/PoseArray"]
            put("/screwsight/approach_poses", POSE_ARRAY, t0, PA(header=hdr, poses=[pose_msg(ts, T) for T in poses]),
                latched=True)
            MA = ts.types["visualization_msgs/msg/MarkerArray"]
            put("/screwsight/markers", MARKER_ARRAY, t0, MA(markers=result_markers(ts, hdr, res, where)), latched=True)
        if recording.ground_truth is not None:
            MA = ts.types["visualization_msgs/msg/MarkerArray"]
            put(GT_TOPIC, MARKER_ARRAY, t0,
                MA(markers=ground_truth_markers(ts, header(ts, t0, base_frame), recording.ground_truth)), latched=True)
        String = ts.types["std_msgs/msg/String"]
        JS = ts.types["sensor_msgs/msg/JointState"]
        for n, f in enumerate(frames):
            t = s_to_ns(f.stamp)
            if t < 0:
                raise BagError(f"{recording.path}: frame {f.index} has a negative stamp {f.stamp!r}; ROS times are >= 0")
            # Both images first: a frame with an unusable image is left out whole (no TF
            # or camera_info without its images), reported, and the export goes on.
            try:
                imgs = (f.load_left(), f.load_right())
            except ImageError as exc:
                report.skipped.append({"index": f.index, "reason": str(exc)})
                report.warnings.append(f"frame {f.index} skipped: {exc}")
                if progress:
                    progress(n + 1, len(frames))
                continue
            put("/tf", TF, t, tf_message(ts, [transform_stamped(ts, t, base_frame, left_frame, f.T_base_camera)]))
            if f.role is not None:
                put(ROLE_TOPIC, "std_msgs/msg/String", t, String(data=f.role))
            if f.joints is not None:
                q = np.asarray(f.joints, dtype=np.float64)
                put(JOINTS_TOPIC, "sensor_msgs/msg/JointState", t,
                    JS(header=header(ts, t, ""), name=[f"joint_{k + 1}" for k in range(len(q))], position=q,
                       velocity=np.zeros(0), effort=np.zeros(0)))
            for side, cam, frame_id, img in (
                ("left", rig.left, left_frame, imgs[0]),
                ("right", rig.right, right_frame, imgs[1]),
            ):
                hdr = header(ts, t, frame_id)
                put(topics[f"{side}_info"], INFO, t, camera_info_msg(ts, hdr, cam))
                msg = compressed_to_msg(ts, hdr, img, "png") if compressed else image_to_msg(ts, hdr, img)
                put(topics[side], img_type, t, msg)
            report.frames += 1
            if progress:
                progress(n + 1, len(frames))
        if not report.frames:
            raise RecordingError(f"{recording.path}: no frame with usable images to export")
    report.topics = counts
