"""Read a ROS 1 or ROS 2 bag of a stereo camera on an arm into recording format 1.

What is read (``docs/ros.md``):

- the left and right image topics (``sensor_msgs/Image`` in the encodings of
  :data:`screwsight.bags.images.SUPPORTED_ENCODINGS`, or
  ``sensor_msgs/CompressedImage``);
- the two ``sensor_msgs/CameraInfo`` topics (by default the image topic's
  sibling ``camera_info``), or a calibration folder instead;
- every ``tf2_msgs/TFMessage`` on ``/tf`` and ``/tf_static``, from which the
  pose of the left camera's optical frame in the base frame is looked up at
  each left image's header stamp (:class:`screwsight.bags.tf.TFBuffer`).

Left and right images are paired by header stamp: each left image takes the
right image nearest in time if that one is within the tolerance and has no
nearer left image. A pair's stamp is the left image's stamp.

Problems that affect single images (no partner, no TF at that time, a
duplicate stamp, an image that does not decode) skip that image and are
reported by stamp; everything else is imported. Problems that affect the
whole bag (missing bag or topic, unsupported encoding, bad calibration, TF
frames unknown or not connected) raise :class:`BagError` before anything is
written.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CalibrationError, ScrewsightError
from ..transforms import make_transform
from ._common import ROLE_TOPIC, BagError, fmt_stamp, is_ros1_path, ns_to_s, stamp_ns, typestore_for
from .images import check_encoding, image_from_msg
from .tf import R_BODY_OPTICAL, TFBuffer, is_optical_frame_name

#: The largest ``time_offset_s``: 2**62 ns, so that stamps plus offset stay int64 nanoseconds.
MAX_TIME_OFFSET_S = 2.0**62 / 1e9

__all__ = ["import_bag", "ImportReport", "open_bag", "pair_stamps", "describe_bag", "CAMERA_AXES"]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
TF_TYPE = "tf2_msgs/msg/TFMessage"
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
JOINTS_TYPE = "sensor_msgs/msg/JointState"
#: How the camera frame's axes are taken: ``auto`` (by REP 103 name, else its
#: optical child frame), ``optical`` (z forward, as given), ``body`` (x forward:
#: converted with :data:`screwsight.bags.tf.R_BODY_OPTICAL`).
CAMERA_AXES = ("auto", "optical", "body")


@dataclass
class ImportReport:
    """What an import did, and every image it could not use, by stamp.

    Attributes
    ----------
    frames : int
        Stereo pairs written.
    base_frame, camera_frame : str
        The TF frames of ``T_base_camera``.
    unpaired : list of (str, int)
        ``(side, stamp_ns)`` of images without a partner within the tolerance.
    no_pose : list of (int, str)
        ``(stamp_ns, reason)`` of pairs skipped for want of TF at their stamp.
    duplicates : list of (str, int)
        ``(side, stamp_ns)`` of images whose stamp repeats one already seen.
    unreadable : list of (int, str)
        ``(stamp_ns, reason)`` of pairs skipped because an image did not decode.
    warnings : list of str
        Everything else worth knowing (TF oddities, camera_info changes, ...).
    """

    bag: str
    out: str
    frames: int = 0
    base_frame: str = ""
    camera_frame: str = ""
    max_pair_dt_s: float = 0.0
    joint_names: list[str] = field(default_factory=list)
    unpaired: list[tuple[str, int]] = field(default_factory=list)
    no_pose: list[tuple[int, str]] = field(default_factory=list)
    duplicates: list[tuple[str, int]] = field(default_factory=list)
    unreadable: list[tuple[int, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def problems(self) -> list[str]:
        """One line per skipped image or pair, and the warnings."""
        lines = [f"{side} image at {fmt_stamp(s)}: no {'right' if side == 'left' else 'left'} image within "
                 f"the pairing tolerance; skipped" for side, s in self.unpaired]
        lines += [f"{side} image at {fmt_stamp(s)}: duplicate stamp; skipped" for side, s in self.duplicates]
        lines += [f"pair at {fmt_stamp(s)}: {why.replace(f'no TF at {fmt_stamp(s)}', 'no TF')}; skipped"
                  for s, why in self.no_pose]
        lines += [f"pair at {fmt_stamp(s)}: {why}; skipped" for s, why in self.unreadable]
        return lines + list(self.warnings)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (stamps in seconds)."""
        return {
            "bag": self.bag,
            "out": self.out,
            "frames": self.frames,
            "base_frame": self.base_frame,
            "camera_frame": self.camera_frame,
            "max_pair_dt_s": self.max_pair_dt_s,
            "joint_names": list(self.joint_names),
            "unpaired": [{"side": side, "stamp": ns_to_s(s)} for side, s in self.unpaired],
            "duplicates": [{"side": side, "stamp": ns_to_s(s)} for side, s in self.duplicates],
            "no_pose": [{"stamp": ns_to_s(s), "reason": r} for s, r in self.no_pose],
            "unreadable": [{"stamp": ns_to_s(s), "reason": r} for s, r in self.unreadable],
            "warnings": list(self.warnings),
        }


# ------------------------------------------------------------------ reading


BagPath = str | os.PathLike[str]


def _bag_paths(bag: BagPath | Sequence[BagPath]) -> list[Path]:
    paths = [Path(bag)] if isinstance(bag, (str, os.PathLike)) else [Path(b) for b in bag]
    if not paths:
        raise BagError("no bag given")
    if len(paths) > 1 and not all(is_ros1_path(p) for p in paths):
        raise BagError(f"{paths[0]}: several bags can only be ROS 1 .bag files (a split recording)")
    return paths


def _bag_name(paths: list[Path]) -> str:
    return str(paths[0]) if len(paths) == 1 else f"{paths[0]} (+{len(paths) - 1} more)"


@contextmanager
def open_bag(bag: BagPath | Sequence[BagPath], notes: list[str] | None = None) -> Iterator[Any]:
    """A bag opened with ``rosbags.highlevel.AnyReader`` for the time of a ``with`` block.

    ``bag`` is a ROS 1 ``.bag`` file (or several: a split recording), a
    rosbag2 folder (MCAP or SQLite3, with ``metadata.yaml``), or a bare
    ``.mcap`` / ``.db3`` file. Bags carry their message definitions; for those
    that do not (old SQLite3 bags) the reader falls back to ROS 1 Noetic's or
    ROS 2 Humble's standard messages. A bare ``.mcap`` file that ends before
    its footer (the recorder stopped before closing it) is read from a
    recovered copy of its complete records (:mod:`screwsight.bags.recover`),
    and a line saying so is appended to ``notes``.

    Raises
    ------
    BagError
        No such path, or not a bag rosbags can read.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError

    from .recover import readable_bag_paths

    paths = _bag_paths(bag)
    for path in paths:
        if not path.exists():
            raise BagError(f"{path}: no such bag (a .bag file, a rosbag2 folder, or a .mcap/.db3 file)")
    kind = "ros1" if is_ros1_path(paths[0]) else "humble"
    name = _bag_name(paths)
    with readable_bag_paths(paths) as (read_paths, recovered):
        if notes is not None:
            notes.extend(recovered)
        try:
            reader = AnyReader(read_paths, default_typestore=typestore_for(kind))
            reader.open()
        except (AnyReaderError, FileNotFoundError) as exc:
            why = " ".join(str(a) for a in exc.args) or type(exc).__name__
            raise BagError(f"{name}: cannot read bag: {why}{_hint(why)}") from None
        except Exception as exc:  # rosbags raises plain errors on corrupt files
            raise BagError(f"{name}: cannot read bag: {type(exc).__name__}: {exc}".splitlines()[0]) from None
        try:
            yield reader
        finally:
            reader.close()


def _messages(reader: Any, name: object, connections: list) -> Iterator[tuple[Any, int, bytes]]:
    """``reader.messages(connections)``, a reader error (a corrupt chunk, unordered messages) as a BagError."""
    try:
        yield from reader.messages(connections=connections)
    except Exception as exc:  # rosbags raises plain and its own errors on corrupt data
        why = f"{exc}".splitlines()[0] if str(exc) else type(exc).__name__
        raise BagError(f"{name}: cannot read its messages: {why}{_hint(why)}") from None


def _hint(why: str) -> str:
    """What to do about a reader error that has a known remedy."""
    if "end magic is invalid" in why:  # an MCAP cut short inside a rosbag2 folder (bare files are recovered)
        return " (the file ends before its footer: give the .mcap file itself, whose complete records are then read)"
    if "not in timestamp order" in why:  # rosbags reads an MCAP without index (a recovered one) only in order
        return " (an MCAP without index, e.g. one cut short, is read only if its messages were written in time order)"
    if "not indexed" in why.lower() or "index looks damaged" in why:  # ROS 1: the recorder stopped before its index
        return " (a ROS 1 bag cut short: `rosbag reindex` rebuilds its index from its complete chunks)"
    return ""


def describe_bag(bag: BagPath | Sequence[BagPath]) -> str:
    """What a bag holds, to choose the import's topics and frames: topics and the TF tree.

    Returns
    -------
    str
        One line per topic (type, message count) and per TF edge (static, or
        the sample count, time range and mean rate of a dynamic edge).
    """
    paths = _bag_paths(bag)
    notes: list[str] = []
    with open_bag(paths, notes) as reader:
        lines = [f"bag {_bag_name(paths)}: {reader.message_count} messages over {reader.duration / 1e9:.3f} s"]
        lines += [f"  note: {n}" for n in notes]
        lines.append("topics:")
        for name, info in sorted(reader.topics.items()):
            lines.append(f"  {name}  {info.msgtype}  ({info.msgcount} messages)")
        tf_topics = {n: n.rstrip("/").endswith("tf_static") for n, i in reader.topics.items() if i.msgtype == TF_TYPE}
        tf = TFBuffer()
        conns = [c for c in reader.connections if c.topic in tf_topics]
        for conn, _t, raw in _messages(reader, _bag_name(paths), conns):
            tf.add_message(reader.deserialize(raw, conn.msgtype), static=tf_topics[conn.topic])
        lines.append("TF tree (parent -> child):")
        for child, e in sorted(tf.edges.items(), key=lambda kv: (kv[1].parent, kv[0])):
            if e.static:
                lines.append(f"  {e.parent} -> {child}  static")
            else:
                a, b = e.time_range_ns
                rate = (len(e.stamps_ns) - 1) / ((b - a) / 1e9) if b > a else 0.0
                lines.append(f"  {e.parent} -> {child}  {len(e.stamps_ns)} samples, {fmt_stamp(a)} .. {fmt_stamp(b)}"
                             f" ({rate:.1f} Hz)")
        for child, why in sorted(tf.conflicts.items()):
            lines.append(f"  {child}: {why}")
        if not tf.edges and not tf.conflicts:
            lines.append("  (no TF)")
        return "\n".join(lines)


def _topic_list(reader: Any) -> str:
    return ", ".join(f"{name} ({info.msgtype})" for name, info in sorted(reader.topics.items())) or "(none)"


def _require_topic(reader: Any, bag: Path, topic: str, types: tuple[str, ...], what: str) -> None:
    topics = reader.topics
    if topic not in topics:
        raise BagError(f"{bag}: no {what} topic {topic!r}; topics in the bag: {_topic_list(reader)}")
    t = topics[topic].msgtype
    if t not in types:
        raise BagError(f"{bag}: topic {topic!r} is {t}, expected {' or '.join(types)}")


def default_info_topic(image_topic: str) -> str:
    """The ``camera_info`` beside an image topic (image_transport's layout).

    ``/stereo/left/image_raw`` and ``/stereo/left/image_raw/compressed`` both
    give ``/stereo/left/camera_info``.
    """
    parts = image_topic.rstrip("/").split("/")
    if parts and parts[-1] in ("compressed", "theora", "zstd"):
        parts = parts[:-1]
    return "/".join(parts[:-1] + ["camera_info"])


def pair_stamps(left_ns: np.ndarray, right_ns: np.ndarray, tol_ns: int) -> list[tuple[int, int]]:
    """Pair left and right stamps: mutual nearest neighbours within ``tol_ns``.

    Parameters
    ----------
    left_ns, right_ns : (n,), (m,) int
        Sorted, unique stamps, nanoseconds.
    tol_ns : int
        Largest accepted ``|t_left - t_right|``.

    Returns
    -------
    list of (i, j)
        Index pairs, in increasing ``i``.
    """
    left_ns = np.asarray(left_ns, dtype=np.int64)
    right_ns = np.asarray(right_ns, dtype=np.int64)
    if len(left_ns) == 0 or len(right_ns) == 0:
        return []

    def nearest(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(dst, src), 1, len(dst) - 1) if len(dst) > 1 else np.zeros(len(src), int)
        if len(dst) == 1:
            return k
        prev_closer = np.abs(src - dst[k - 1]) <= np.abs(dst[k] - src)
        return np.where(prev_closer, k - 1, k)

    j_of_i = nearest(left_ns, right_ns)
    i_of_j = nearest(right_ns, left_ns)
    return [
        (i, int(j))
        for i, j in enumerate(j_of_i)
        if i_of_j[j] == i and abs(int(left_ns[i]) - int(right_ns[j])) <= tol_ns
    ]


def _info_field(msg: Any, name: str) -> Any:
    # ROS 1 CameraInfo spells D, K, R, P; ROS 2 d, k, r, p.
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.lower())


def camera_from_info(msg: Any, topic: str) -> Any:
    """A :class:`screwsight.camera.PinholeCamera` from a ``sensor_msgs/CameraInfo``.

    The camera's name is the message's ``header.frame_id``. An empty D means
    no distortion (``plumb_bob`` with zeros, as ROS reads it).
    """
    from ..camera import PinholeCamera

    K = np.asarray(_info_field(msg, "K"), dtype=float)
    D = np.asarray(_info_field(msg, "D"), dtype=float)
    if K.size == 9 and not np.any(K):
        raise BagError(f"{topic}: camera_info K is all zero (an uncalibrated camera); calibrate "
                       "(screwsight calibrate) and pass --calibration DIR")
    bx, by = int(getattr(msg, "binning_x", 0)), int(getattr(msg, "binning_y", 0))
    if bx > 1 or by > 1:
        raise BagError(f"{topic}: camera_info binning {bx}x{by} is not supported; record unbinned images "
                       "or pass --calibration DIR for the binned size")
    roi = getattr(msg, "roi", None)
    if roi is not None and (int(roi.width) or int(roi.height)) and (
        int(roi.width), int(roi.height)) != (int(msg.width), int(msg.height)):
        raise BagError(f"{topic}: camera_info region of interest {roi.width}x{roi.height} at "
                       f"({roi.x_offset}, {roi.y_offset}) is not supported; pass --calibration DIR")
    model = str(msg.distortion_model) or "plumb_bob"
    if D.size == 0:
        D = np.zeros(5)
    try:
        return PinholeCamera(
            int(msg.width), int(msg.height), K.reshape(3, 3), D,
            np.asarray(_info_field(msg, "R"), dtype=float).reshape(3, 3),
            np.asarray(_info_field(msg, "P"), dtype=float).reshape(3, 4),
            name=str(msg.header.frame_id).lstrip("/") or topic.strip("/").replace("/", "_"),
            distortion_model=model,
        )
    except (CalibrationError, ValueError) as exc:
        raise BagError(f"{topic}: camera_info: {exc}") from None


def _checked_rig(left: Any, right: Any, where: str) -> Any:
    """The rig, validated exactly as a recording's reader will validate its files."""
    from ..camera import StereoRig
    from ..camera.calibfile import load_stereo, write_camera_info

    try:
        StereoRig.from_cameras(left, right)
        with tempfile.TemporaryDirectory(prefix="screwsight-calib-") as tmp:
            write_camera_info(Path(tmp) / "left.yaml", left)
            write_camera_info(Path(tmp) / "right.yaml", right)
            return load_stereo(Path(tmp) / "left.yaml", Path(tmp) / "right.yaml")
    except CalibrationError as exc:
        raise BagError(f"{where}: {exc}") from None


@dataclass
class _Side:
    topic: str
    msgtype: str = ""
    stamps: list[int] = field(default_factory=list)
    frame_id: str = ""
    size: tuple[int, int] | None = None  # (width, height) of the first raw Image
    info: Any = None
    info_changed: int = 0


def import_bag(
    bag: BagPath | Sequence[BagPath],
    out: str | os.PathLike[str],
    *,
    left_topic: str,
    right_topic: str,
    left_info_topic: str | None = None,
    right_info_topic: str | None = None,
    calibration: str | os.PathLike[str] | None = None,
    base_frame: str = "base_link",
    camera_frame: str | None = None,
    camera_axes: str = "auto",
    pair_tolerance_s: float = 0.005,
    time_offset_s: float = 0.0,
    joints_topic: str | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Import a stereo bag into a recording folder.

    Parameters
    ----------
    bag : path or sequence of paths
        ROS 1 ``.bag`` (several for a split recording), rosbag2 folder, or
        ``.mcap`` / ``.db3`` file.
    out : path
        The recording folder to write (format 1).
    left_topic, right_topic : str
        Image topics (``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage``).
    left_info_topic, right_info_topic : str, optional
        ``sensor_msgs/CameraInfo`` topics; default: the image topics' sibling
        ``camera_info`` (see :func:`default_info_topic`). Ignored with ``calibration``.
    calibration : path, optional
        A folder with ``left.yaml`` and ``right.yaml`` to use instead of camera_info.
    base_frame : str
        TF frame of the robot base; ``T_base_camera`` is expressed in it.
    camera_frame : str, optional
        TF frame of the left camera; default: the left images' ``header.frame_id``.
    camera_axes : {"auto", "optical", "body"}
        See :data:`CAMERA_AXES` and ``docs/ros.md``.
    pair_tolerance_s : float
        Largest left/right stamp difference of a stereo pair, seconds.
    time_offset_s : float
        Added to the image stamps to get the robot's time of the exposure
        (a camera clock or stamp that lags the robot's by ``-time_offset_s``):
        the TF and joints are looked up there, and the frame's stamp is it.
    joints_topic : str, optional
        ``sensor_msgs/JointState`` topic; each frame gets the joint angles
        interpolated linearly at its stamp (none where the stamp is outside
        a joint's samples), in the order the names first appear.
    overwrite : bool
        Replace an existing recording in ``out``.
    progress : callable(done, total), optional
        Called after each pair written.

    Returns
    -------
    ImportReport

    Raises
    ------
    BagError
        Problems of the whole bag (one line naming the bag, topic or frame).
    """
    from ..recording import ROLES, RecordingWriter

    paths = _bag_paths(bag)
    bag = _bag_name(paths)  # for messages
    if camera_axes not in CAMERA_AXES:
        raise BagError(f"camera axes {camera_axes!r}: expected one of {', '.join(CAMERA_AXES)}")
    # Finite and within int64 nanoseconds (a clock offset may be decades: boot time against epoch).
    if not (pair_tolerance_s >= 0 and math.isfinite(pair_tolerance_s)):
        raise BagError(f"pair tolerance {pair_tolerance_s!r} s: must be a finite number >= 0")
    if not abs(time_offset_s) <= MAX_TIME_OFFSET_S:
        raise BagError(f"time offset {time_offset_s!r} s: must be a finite number within +-{MAX_TIME_OFFSET_S:g} s")
    report = ImportReport(bag=str(bag), out=str(out), base_frame=base_frame.lstrip("/"))
    with open_bag(paths, report.warnings) as reader:
        if left_topic == right_topic:
            raise BagError(f"{bag}: the left and right image topics are the same ({left_topic!r})")
        if left_info_topic is not None and left_info_topic == right_info_topic:
            raise BagError(f"{bag}: the left and right camera_info topics are the same ({left_info_topic!r})")
        sides = {"left": _Side(left_topic), "right": _Side(right_topic)}
        for name, s in sides.items():
            _require_topic(reader, bag, s.topic, IMAGE_TYPES, f"{name} image")
            s.msgtype = reader.topics[s.topic].msgtype
        info_topics: dict[str, str] = {}
        if calibration is None:
            for name, given in (("left", left_info_topic), ("right", right_info_topic)):
                topic = given or default_info_topic(sides[name].topic)
                if given is None and topic not in reader.topics:
                    raise BagError(
                        f"{bag}: no {name} camera_info topic {topic!r} beside {sides[name].topic!r}; pass "
                        f"--{name}-info-topic or --calibration DIR; topics in the bag: {_topic_list(reader)}"
                    )
                _require_topic(reader, bag, topic, (INFO_TYPE,), f"{name} camera_info")
                info_topics[topic] = name
        tf_topics = {n: n.rstrip("/").endswith("tf_static") for n, i in reader.topics.items() if i.msgtype == TF_TYPE}
        if joints_topic is not None:
            _require_topic(reader, bag, joints_topic, (JOINTS_TYPE,), "joint state")
        joint_samples: dict[str, list[tuple[int, float]]] = {}
        # Roles travel in screwsight's own bags (export-bag); other bags have none.
        roles_topic = ROLE_TOPIC if reader.topics.get(ROLE_TOPIC, None) is not None and \
            reader.topics[ROLE_TOPIC].msgtype == "std_msgs/msg/String" else None
        roles_at: dict[int, str] = {}

        # ---- pass 1: TF, camera_info, image stamps and encodings ----------
        tf = TFBuffer()
        side_of = {s.topic: name for name, s in sides.items()}
        conns = [c for c in reader.connections
                 if c.topic in side_of or c.topic in info_topics or c.topic in tf_topics
                 or c.topic in (joints_topic, roles_topic)]
        seen: dict[str, set[int]] = {"left": set(), "right": set()}
        for conn, _t, raw in _messages(reader, bag, conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise BagError(f"{bag}: topic {conn.topic!r}: message does not deserialize: {exc}") from None
            if conn.topic in tf_topics:
                tf.add_message(msg, static=tf_topics[conn.topic])
            elif conn.topic == roles_topic:
                roles_at[int(_t)] = str(msg.data)  # String has no header: its log time is the frame's stamp
            elif conn.topic == joints_topic:
                st = stamp_ns(msg.header)
                for jn, q in zip(msg.name, np.asarray(msg.position, dtype=float)):
                    joint_samples.setdefault(str(jn), []).append((st, float(q)))
            elif conn.topic in info_topics:
                s = sides[info_topics[conn.topic]]
                if s.info is None:
                    s.info = msg
                elif any(
                    not np.array_equal(np.asarray(_info_field(msg, k)), np.asarray(_info_field(s.info, k)))
                    for k in "KDRP"
                ):
                    s.info_changed += 1
            else:
                name = side_of[conn.topic]
                s = sides[name]
                st = stamp_ns(msg.header)
                if conn.msgtype == "sensor_msgs/msg/Image":
                    check_encoding(str(msg.encoding), f"{conn.topic} at {fmt_stamp(st)}")
                    if s.size is None:
                        s.size = (int(msg.width), int(msg.height))
                if not s.frame_id:
                    s.frame_id = str(msg.header.frame_id).lstrip("/")
                if st in seen[name]:
                    report.duplicates.append((name, st))
                    continue
                seen[name].add(st)
                s.stamps.append(st)

        # ---- calibration ---------------------------------------------------
        if calibration is not None:
            from ..camera.calibfile import load_stereo

            cdir = Path(calibration)
            rig = load_stereo(cdir / "left.yaml", cdir / "right.yaml")
        else:
            cams = {}
            for topic, name in info_topics.items():
                if sides[name].info is None:
                    raise BagError(f"{bag}: {name} camera_info topic {topic!r} has no messages")
                cams[name] = camera_from_info(sides[name].info, topic)
                if sides[name].info_changed:
                    report.warnings.append(
                        f"{topic}: calibration changes in {sides[name].info_changed} later message(s); "
                        "the first one is used"
                    )
            rig = _checked_rig(cams["left"], cams["right"], f"{bag}: camera_info {' / '.join(info_topics)}")

        for name, cam in (("left", rig.left), ("right", rig.right)):
            size = sides[name].size
            if size is not None and size != (int(cam.width), int(cam.height)):
                raise BagError(
                    f"{bag}: {name} images on {sides[name].topic!r} are {size[0]}x{size[1]}, "
                    f"the calibration is for {cam.width}x{cam.height}"
                )

        # ---- pairing ---------------------------------------------------------
        for name in sides:
            if not sides[name].stamps:
                raise BagError(f"{bag}: {name} image topic {sides[name].topic!r} has no messages")
        L = np.array(sorted(sides["left"].stamps), dtype=np.int64)
        R = np.array(sorted(sides["right"].stamps), dtype=np.int64)
        pairs = pair_stamps(L, R, int(round(pair_tolerance_s * 1e9)))
        used_l = {i for i, _ in pairs}
        used_r = {j for _, j in pairs}
        report.unpaired += [("left", int(L[i])) for i in range(len(L)) if i not in used_l]
        report.unpaired += [("right", int(R[j])) for j in range(len(R)) if j not in used_r]
        report.unpaired.sort(key=lambda x: x[1])
        if pairs:
            report.max_pair_dt_s = max(abs(int(L[i]) - int(R[j])) for i, j in pairs) / 1e9

        # ---- poses -----------------------------------------------------------
        for w in tf.warnings:
            report.warnings.append(w)
        if not tf_topics:
            raise BagError(f"{bag}: no /tf or /tf_static topic (tf2_msgs/TFMessage); topics: {_topic_list(reader)}")
        cam_frame = _resolve_camera_frame(tf, camera_frame, sides["left"].frame_id, camera_axes, report)
        report.camera_frame = cam_frame
        offset_ns = int(round(time_offset_s * 1e9))
        stamps = [int(L[i]) for i, _ in pairs]  # image stamps: problems are reported by them
        T_all, ok, why = tf.lookup(report.base_frame, cam_frame, [t + offset_ns for t in stamps])
        if camera_axes == "body":
            T_all = T_all @ make_transform(R_BODY_OPTICAL, np.zeros(3))
        for k in np.flatnonzero(~ok):
            report.no_pose.append((stamps[k], str(why[k])))
        good = [(int(L[i]), int(R[j]), T_all[k]) for k, (i, j) in enumerate(pairs) if ok[k]]
        _check_looks_up(good, report)
        _check_stereo_tf(tf, cam_frame, sides["right"].frame_id, camera_axes, rig, good, offset_ns, report)
        joints = _joints_at(joint_samples, [g[0] + offset_ns for g in good], report)
        if not good:
            raise BagError(
                f"{bag}: no stereo pair has both images and a TF pose; "
                + "; ".join(report.problems()[:3])
            )

        # ---- pass 2: decode and write, in stamp order ------------------------
        want = {("left", lt): k for k, (lt, _, _) in enumerate(good)} | {
            ("right", rt): k for k, (_, rt, _) in enumerate(good)
        }
        pending: dict[int, dict[str, np.ndarray]] = {}
        failed: set[int] = set()
        nxt = 0
        img_conns = [c for c in reader.connections if c.topic in side_of]
        with RecordingWriter(out, rig, overwrite=overwrite) as writer:

            def flush() -> None:
                nonlocal nxt
                while nxt < len(good) and (nxt in failed or len(pending.get(nxt, {})) == 2):
                    if nxt not in failed:
                        imgs = pending.pop(nxt)
                        lt, _, T = good[nxt]
                        try:
                            role = roles_at.get(lt)
                            writer.write(imgs["left"], imgs["right"], T, stamp=ns_to_s(lt + offset_ns), joints=joints[nxt],
                                         role=role if role in ROLES else None)
                            report.frames += 1
                        except ScrewsightError as exc:  # a frame that cannot be used is skipped, the rest goes on
                            report.unreadable.append((lt, str(exc)))
                        if progress:
                            progress(nxt + 1, len(good))
                    nxt += 1

            for conn, _t, raw in _messages(reader, bag, img_conns):
                msg = reader.deserialize(raw, conn.msgtype)
                name = side_of[conn.topic]
                st = stamp_ns(msg.header)
                k = want.pop((name, st), None)
                if k is None or k in failed:
                    continue
                try:
                    pending.setdefault(k, {})[name] = image_from_msg(msg, conn.msgtype, f"{conn.topic} at {fmt_stamp(st)}")
                except BagError as exc:
                    report.unreadable.append((good[k][0], str(exc)))
                    failed.add(k)
                    pending.pop(k, None)
                flush()
            for k in range(nxt, len(good)):  # pragma: no cover - pass 1 saw every wanted image
                if k not in failed and len(pending.get(k, {})) < 2:
                    report.unreadable.append((good[k][0], "image missing on the second read"))
                    failed.add(k)
            flush()
        report.unreadable.sort()
        if report.frames == 0:
            raise BagError(f"{bag}: no stereo pair could be imported; " + "; ".join(report.problems()[:3]))
    return report


def _resolve_camera_frame(tf: TFBuffer, given: str | None, header_frame: str, axes: str, report: ImportReport) -> str:
    """The TF frame whose pose is ``T_base_camera``, by the rule of ``docs/ros.md``."""
    frame = (given or header_frame).lstrip("/")
    if not frame:
        raise BagError("the left images have an empty header.frame_id; pass --camera-frame")
    if axes != "auto" or is_optical_frame_name(frame):
        return frame
    frames = tf.frames
    optical_children = [c for c in tf.children(frame) if is_optical_frame_name(c)] if frame in frames else []
    if len(optical_children) == 1:
        report.warnings.append(
            f"camera frame {frame!r} is not an optical frame (REP 103: x forward); "
            f"using its child {optical_children[0]!r} (z forward) instead"
        )
        return optical_children[0]
    hint = f" (its optical children: {', '.join(optical_children)})" if optical_children else ""
    raise BagError(
        f"camera frame {frame!r} is not named as an optical frame (REP 103: '*_optical_frame', z forward){hint}; "
        "pass --camera-frame OPTICAL_FRAME, or --camera-axes optical if it is z-forward, "
        "or --camera-axes body to convert from x-forward"
    )


def _check_looks_up(good: list[tuple[int, int, np.ndarray]], report: ImportReport) -> None:
    """Warn when the camera looks down: screwsight's camera faces a ceiling (base z up)."""
    if not good:
        return
    z_up = np.array([T[2, 2] for _, _, T in good])
    if np.median(z_up) < 0.0:
        report.warnings.append(
            f"the camera's viewing direction (optical z) points down in {int(np.sum(z_up < 0))} of {len(z_up)} "
            "pairs: is the camera frame an optical frame, and is the base frame z-up (REP 103)?"
        )


def _joints_at(samples: dict[str, list[tuple[int, float]]], stamps: list[int],
               report: ImportReport) -> list[list[float] | None]:
    """Joint angles at each stamp, linearly interpolated; ``None`` outside any joint's samples."""
    if not samples:
        return [None] * len(stamps)
    names = list(samples)  # dicts keep first-seen order
    report.joint_names = names
    out: list[list[float] | None] = []
    series = []
    for jn in names:
        arr = np.array(sorted(dict(samples[jn]).items()), dtype=float)  # unique stamps, sorted
        series.append((arr[:, 0].astype(np.int64), arr[:, 1]))
    missing = 0
    for st in stamps:
        if all(t[0] <= st <= t[-1] for t, _ in series):
            # np.interp on offsets from the first sample keeps nanosecond resolution in float64.
            out.append([float(np.interp(st - t[0], t - t[0], q)) for t, q in series])
        else:
            out.append(None)
            missing += 1
    if missing:
        report.warnings.append(f"{missing} frame(s) lie outside the joint states' time range: written without joints")
    return out


def _check_stereo_tf(tf: TFBuffer, left_frame: str, right_frame: str, axes: str, rig: Any,
                     good: list[tuple[int, int, np.ndarray]], offset_ns: int, report: ImportReport) -> None:
    """Warn when TF's left -> right camera transform disagrees with the calibration's.

    Only when the right images name another optical frame that TF connects to
    the left one; 2 mm and 0.5 deg are well above a stereo calibration's own
    uncertainty and well below a mix-up of frames.
    """
    from scipy.spatial.transform import Rotation

    from ..transforms import invert_transform

    right_frame = right_frame.lstrip("/")
    if not good or not right_frame or right_frame == left_frame or axes == "body":
        return
    if right_frame not in tf.frames or not is_optical_frame_name(right_frame):
        return
    if tf.chain_to_root(right_frame)[-1] != tf.chain_to_root(left_frame)[-1]:
        return
    T, ok, _ = tf.lookup(left_frame, right_frame, [good[0][0] + offset_ns])
    if not ok[0]:
        return
    T_cal = invert_transform(rig.T_right_left)
    dt = float(np.linalg.norm(T[0][:3, 3] - T_cal[:3, 3]))
    dr = float(Rotation.from_matrix(T[0][:3, :3].T @ T_cal[:3, :3]).magnitude())
    if dt > 0.002 or dr > np.radians(0.5):
        report.warnings.append(
            f"TF {left_frame} -> {right_frame} differs from the stereo calibration by {dt * 1e3:.1f} mm and "
            f"{np.degrees(dr):.2f} deg (TF baseline {np.linalg.norm(T[0][:3, 3]) * 1e3:.1f} mm, calibration "
            f"{rig.baseline_m * 1e3:.1f} mm); the calibration is used"
        )
