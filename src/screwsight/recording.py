"""Recording format 1: reader and writer (``docs/recording.md``).

A recording is a folder::

    REC/
      left.yaml, right.yaml   stereo calibration (ROS camera_info YAML)
      frames.jsonl            one JSON object per stereo pair, in capture order
      left/000000.png         raw (distorted, unrectified) 8-bit mono or RGB
      right/000000.png
      ground_truth.json       optional

:class:`Recording` reads one: the calibration and ``frames.jsonl`` are read and
validated when it is opened, the images only when a frame's
:meth:`Frame.load_left` / :meth:`Frame.load_right` is called (a pass may hold
thousands of images). :class:`RecordingWriter` writes one so that a recorder
killed at any moment leaves a readable recording that lacks at most the frame
it was writing: each image is written in full under a temporary name and
renamed, and only then is the frame's line appended to ``frames.jsonl``,
flushed and fsynced.

Choices written down here because the spec leaves them open:

- Image paths in ``frames.jsonl`` must be relative and stay inside the
  recording (no ``..``), so that a recording can be copied as a folder.
- Blank lines in ``frames.jsonl`` are skipped. A last line without its newline
  that does not parse is a recorder cut off mid-write: it is dropped with a
  warning. A last line without newline that *does* parse is a complete frame.
- Frames are kept in file order; indices must be unique integers >= 0 and a
  decrease is only a warning.
- A line that cannot be used (not JSON, not an object, a missing or bad key,
  a pose that is not rigid, a duplicate index) is skipped by default: it is
  listed in :attr:`Recording.skipped_frames` with a warning, and the other
  frames are read ("a frame that cannot be used is skipped and reported").
  ``skip_bad_frames=False`` raises instead (a caller checking a recording it
  wrote). A truncated last line is listed there too.
- Roles: when no frame has a role, frame 0 (the first line) is the teach
  frame and the rest are the pass; if that line was skipped there is no
  teach frame (the pass does not move up by one). When some frames have
  roles, the first ``teach`` frame is the teach frame (``None`` if there is
  none: a pass-only recording), the ``pass`` frames are the pass, and frames
  without a role are neither (a warning says so).
- Unknown keys of a frame line are kept in :attr:`Frame.extra` and written
  back by :meth:`Frame.to_dict`.
- Images are returned in RGB channel order (OpenCV decodes BGR; converted).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import time
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any, overload

import cv2
import numpy as np

from .errors import ImageError, RecordingError, TransformError
from .fileio import atomic_write_bytes, read_bytes
from .groundtruth import GROUND_TRUTH_FILE, GroundTruth
from .transforms import check_rigid

if TYPE_CHECKING:
    from .camera import PinholeCamera, StereoRig

__all__ = [
    "Frame",
    "Recording",
    "RecordingWriter",
    "read_image",
    "FRAMES_FILE",
    "LEFT_CALIB_FILE",
    "RIGHT_CALIB_FILE",
    "ROLES",
    "REQUIRED_KEYS",
]

FRAMES_FILE = "frames.jsonl"
LEFT_CALIB_FILE = "left.yaml"
RIGHT_CALIB_FILE = "right.yaml"
#: Values allowed for a frame's ``role``.
ROLES = ("teach", "pass")
#: Keys every line of frames.jsonl must have.
REQUIRED_KEYS = ("index", "stamp", "left", "right", "T_base_camera")
_KNOWN_KEYS = set(REQUIRED_KEYS) | {"role", "joints"}


# ---------------------------------------------------------------- frames


@dataclass(eq=False)
class Frame:
    """One stereo pair of a recording and the pose of the camera when it was taken.

    Attributes
    ----------
    index : int
        Capture index (0, 1, 2, ...).
    stamp : float
        Capture time, seconds.
    left, right : str
        Image paths relative to the recording folder (``left/000003.png``).
    T_base_camera : ndarray, shape (4, 4)
        Pose of the LEFT camera's raw optical frame in ``base``
        (``p_base = T_base_camera @ p_camera``), metres.
    role : {"teach", "pass"} or None
        As written in frames.jsonl (``None`` when the line has no role).
    joints : list of float or None
        The arm's joint angles at capture, radians.
    extra : dict
        Keys of the line that this class does not interpret, kept verbatim.
    """

    index: int
    stamp: float
    left: str
    right: str
    T_base_camera: np.ndarray
    role: str | None = None
    joints: list[float] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    # Where and against what the images are read; set by Recording / RecordingWriter.
    _root: Path | None = field(default=None, repr=False)
    _cameras: tuple[PinholeCamera, PinholeCamera] | None = field(default=None, repr=False)
    # 1-based line of frames.jsonl it was read from (None when not read from a file).
    _line: int | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.T_base_camera = np.asarray(self.T_base_camera, dtype=float)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Frame):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    @property
    def camera_centre(self) -> np.ndarray:
        """Position (3,) of the left camera's optical centre in ``base``, metres."""
        return self.T_base_camera[:3, 3].copy()

    def to_dict(self) -> dict[str, Any]:
        """The frame's line of frames.jsonl as plain JSON types."""
        d: dict[str, Any] = {
            "index": int(self.index),
            "stamp": float(self.stamp),
            "left": self.left,
            "right": self.right,
            "T_base_camera": self.T_base_camera.tolist(),
        }
        if self.role is not None:
            d["role"] = self.role
        if self.joints is not None:
            d["joints"] = [float(q) for q in self.joints]
        for k, v in self.extra.items():
            d.setdefault(k, v)
        return d

    def load_left(self) -> np.ndarray:
        """Read the left image: uint8 (H, W) mono or (H, W, 3) RGB.

        Raises
        ------
        ImageError
            Missing or corrupt file, not 8-bit mono/RGB, or a size other than
            the left calibration's; the message names the file.
        """
        return self._load(self.left, 0)

    def load_right(self) -> np.ndarray:
        """Read the right image: uint8 (H, W) mono or (H, W, 3) RGB (see :meth:`load_left`)."""
        return self._load(self.right, 1)

    def _load(self, rel: str, side: int) -> np.ndarray:
        if self._root is None:
            raise RecordingError(f"frame {self.index}: not attached to a recording folder, cannot read {rel}")
        cam = self._cameras[side] if self._cameras is not None else None
        size = (int(cam.width), int(cam.height)) if cam is not None else None
        return read_image(self._root / rel, size)


def read_image(path: str | os.PathLike[str], size: tuple[int, int] | None = None) -> np.ndarray:
    """Read an 8-bit mono or RGB image (RGB channel order) and check its size.

    Parameters
    ----------
    path : str or PathLike
        Image file.
    size : (width, height) or None
        Expected size in pixels (from the calibration); ``None`` skips the check.

    Returns
    -------
    ndarray, uint8, shape (H, W) or (H, W, 3)

    Raises
    ------
    ImageError
        One line naming ``path``.
    """
    path = Path(path)
    data = read_bytes(path, ImageError)
    problem = _png_problem(data)
    if problem:
        raise ImageError(f"{path}: corrupt PNG ({problem})")
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ImageError(f"{path}: corrupt PNG (OpenCV cannot decode it)")
    if img.dtype != np.uint8:
        raise ImageError(f"{path}: {img.dtype} pixels, expected 8-bit")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3:
        if img.shape[2] != 3:
            raise ImageError(f"{path}: {img.shape[2]} channels, expected mono or RGB")
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    h, w = img.shape[:2]
    if size is not None and (w, h) != tuple(size):
        raise ImageError(f"{path}: is {w}x{h}, expected {size[0]}x{size[1]} (the calibration's size)")
    return img


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_problem(data: bytes) -> str | None:
    """Why ``data`` is not a structurally sound PNG, or ``None`` if it is.

    libpng reports a damaged file by printing to the process's stderr before
    OpenCV returns ``None``; walking the chunks and their CRCs first (zlib's
    C crc32, well under a millisecond for a 640x480 image) turns a truncated
    or damaged file into the one-line error the CLI promises, naming the byte.
    """
    if not data.startswith(_PNG_SIGNATURE):
        return "no PNG signature" if data else "empty file"
    pos, n, mv = len(_PNG_SIGNATURE), len(data), memoryview(data)
    while True:
        if pos + 8 > n:
            return f"truncated at byte {n}, no IEND chunk"
        length, ctype = struct.unpack(">I4s", data[pos : pos + 8])
        end = pos + 8 + length + 4
        if end > n:
            return f"truncated at byte {n} inside the {ctype.decode('latin-1')!r} chunk at byte {pos}"
        (crc,) = struct.unpack(">I", data[end - 4 : end])
        if zlib.crc32(mv[pos + 4 : end - 4]) != crc:
            return f"CRC mismatch in the {ctype.decode('latin-1')!r} chunk at byte {pos}"
        if ctype == b"IEND":
            return None
        pos = end


# ---------------------------------------------------------------- frames.jsonl parsing


def _type_name(v: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(v), type(v).__name__
    )


def _describe(v: Any) -> str:
    """``v`` for a message: its type and value (``a string 'x'``), or just ``null``."""
    return "null" if v is None else f"{_type_name(v)} {v!r}"


def _valid_index(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _parse_frame_line(d: Any, where: str) -> Frame:
    """Validate one decoded line; ``where`` is ``"FILE line N"``."""
    if not isinstance(d, dict):
        raise RecordingError(f"{where}: expected a JSON object, got {_type_name(d)}")
    if "index" in d:
        index = d["index"]
        if not _valid_index(index):
            raise RecordingError(f"{where}: index is {_describe(index)}, expected an integer >= 0")
        # Every later message names the frame too.
        where = f"{where} (frame {index})"
    for key in REQUIRED_KEYS:
        if key not in d:
            raise RecordingError(f"{where}: missing key '{key}'")
    index = d["index"]
    stamp = d["stamp"]
    if not _is_number(stamp):
        raise RecordingError(f"{where}: stamp is {_describe(stamp)}, expected a finite number")
    paths = []
    for key in ("left", "right"):
        p = d[key]
        if not isinstance(p, str) or not p:
            raise RecordingError(f"{where}: {key} is {_describe(p)}, expected a relative image path")
        pp = PurePosixPath(p)
        if pp.is_absolute() or ".." in pp.parts:
            raise RecordingError(f"{where}: {key} path {p!r} must be relative to the recording, without '..'")
        paths.append(p)
    T = d["T_base_camera"]
    if not (
        isinstance(T, list)
        and len(T) == 4
        and all(isinstance(r, list) and len(r) == 4 and all(_is_number(x) for x in r) for r in T)
    ):
        raise RecordingError(f"{where}: T_base_camera is not a 4x4 nested list of finite numbers")
    try:
        T_arr = check_rigid(T, f"{where}: T_base_camera")
    except TransformError as exc:
        raise RecordingError(str(exc)) from None
    role = d.get("role")
    if role is not None and role not in ROLES:
        raise RecordingError(f"{where}: unknown role {role!r}, expected one of {', '.join(ROLES)}")
    joints = d.get("joints")
    if joints is not None:
        if not isinstance(joints, list) or not all(_is_number(q) for q in joints):
            raise RecordingError(f"{where}: joints is not a list of finite numbers")
        joints = [float(q) for q in joints]
    extra = {k: v for k, v in d.items() if k not in _KNOWN_KEYS}
    return Frame(int(index), float(stamp), paths[0], paths[1], T_arr, role, joints, extra)


#: One line of frames.jsonl left out: (1-based line, frame index or None, reason).
Skipped = tuple[int, "int | None", str]


def _read_frames(jsonl: Path, strict: bool = False
                 ) -> tuple[list[Frame], list[str], list[Skipped], dict[int, str | None]]:
    """Parse frames.jsonl.

    Parameters
    ----------
    jsonl : Path
    strict : bool
        Raise :class:`RecordingError` for the first line that cannot be used
        instead of skipping it.

    Returns
    -------
    frames : list of Frame
    warnings : list of str
        One per skipped line, and other problems that did not stop reading.
    skipped : list of (int, int or None, str)
        ``(line, index, reason)`` of each line left out (index ``None`` when
        the line has no valid one), the truncated last line included.
    skipped_roles : dict
        Line number -> the ``role`` a skipped line gives (``None`` if none),
        so that a skipped teach frame is not mistaken for a missing one.
    """
    data = read_bytes(jsonl, RecordingError)
    warnings: list[str] = []
    frames: list[Frame] = []
    skipped: list[Skipped] = []
    skipped_roles: dict[int, str | None] = {}
    seen: dict[int, int] = {}
    lines = data.split(b"\n")
    # After the last newline: b"" for a complete file, else a possibly truncated line.
    last_unterminated = len(lines) - 1 if lines[-1] else None
    for n, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        where = f"{jsonl} line {n}"
        d: Any = None
        try:
            try:
                d = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                if n - 1 == last_unterminated:
                    reason = (f"{where}: last line is truncated (no newline, not JSON: recorder cut off?); "
                              f"ignored, {len(frames)} frames read")
                    warnings.append(reason)
                    skipped.append((n, None, reason))
                    skipped_roles[n] = None
                    break
                msg = exc.msg if isinstance(exc, json.JSONDecodeError) else "not UTF-8"
                raise RecordingError(f"{where}: not JSON ({msg})") from None
            frame = _parse_frame_line(d, where)
            if frame.index in seen:
                raise RecordingError(f"{where} (frame {frame.index}): index {frame.index} duplicates "
                                     f"line {seen[frame.index]}")
        except RecordingError as exc:
            if strict:
                raise
            idx = d.get("index") if isinstance(d, dict) else None
            skipped.append((n, idx if _valid_index(idx) else None, str(exc)))
            skipped_roles[n] = d.get("role") if isinstance(d, dict) else None
            warnings.append(f"{exc}; frame skipped")
            continue
        if frames and frame.index < frames[-1].index:
            warnings.append(f"{where}: index {frame.index} after {frames[-1].index}; frames kept in file order")
        seen[frame.index] = n
        frame._line = n
        frames.append(frame)
    return frames, warnings, skipped, skipped_roles


# ---------------------------------------------------------------- reader


class Recording:
    """A recording folder in format 1, opened for reading.

    Parameters
    ----------
    path : str or PathLike
        The recording folder.
    skip_bad_frames : bool
        Default True (what every command uses): a frames.jsonl line that
        cannot be used (not JSON, not an object, missing or bad key, pose not
        rigid, duplicate index) is left out, listed in :attr:`skipped_frames`
        and :attr:`warnings`, and reading goes on. False: such a line raises
        :class:`RecordingError` (for a caller checking what it wrote).

    Attributes
    ----------
    path : Path
    rig : StereoRig
        From ``left.yaml`` and ``right.yaml``.
    frames : list of Frame
        In file (capture) order; images are read only on demand.
    ground_truth : GroundTruth or None
        From ``ground_truth.json`` when present.
    warnings : list of str
        Problems that did not stop reading (truncated last line, ...).
    skipped_frames : list of (int, int or None, str)
        ``(line, index, reason)`` of each line left out (1-based line number;
        index None when the line has no valid one), a truncated last line
        included.

    Raises
    ------
    RecordingError, CalibrationError
        Missing folder or file, malformed frames.jsonl, calibration or ground
        truth; one line naming the file (and line, frame or field).
    """

    def __init__(self, path: str | os.PathLike[str], skip_bad_frames: bool = True) -> None:
        from .camera.calibfile import load_stereo

        self.path = Path(path)
        if not self.path.exists():
            raise RecordingError(f"{self.path}: no such recording folder")
        if not self.path.is_dir():
            raise RecordingError(f"{self.path}: not a folder (a recording is a folder with {FRAMES_FILE})")
        for name in (LEFT_CALIB_FILE, RIGHT_CALIB_FILE, FRAMES_FILE):
            if not (self.path / name).is_file():
                raise RecordingError(f"{self.path / name}: no such file (every recording has it)")
        self.rig: StereoRig = load_stereo(self.path / LEFT_CALIB_FILE, self.path / RIGHT_CALIB_FILE)
        self.frames, self.warnings, self.skipped_frames, self._skipped_roles = _read_frames(
            self.path / FRAMES_FILE, strict=not skip_bad_frames)
        cams = (self.rig.left, self.rig.right)
        for f in self.frames:
            f._root, f._cameras = self.path, cams
        gt_path = self.path / GROUND_TRUTH_FILE
        self.ground_truth: GroundTruth | None = GroundTruth.load(gt_path) if gt_path.exists() else None
        self._assign_roles()

    def _assign_roles(self) -> None:
        # Why there is no teach frame (None while there is one); see teach_problem.
        self._teach_problem: str | None = None
        if not self.frames:
            self.warnings.append(f"{self.path / FRAMES_FILE}: no frames")
        if not any(f.role is not None for f in self.frames) and not any(self._skipped_roles.values()):
            first_skip = self.skipped_frames[0] if self.skipped_frames else None  # in line order
            if self.frames and (first_skip is None or first_skip[0] > (self.frames[0]._line or 0)):
                self._teach, self._passes = self.frames[0], self.frames[1:]
            else:
                # Frame 0 is the teach frame: if its line was skipped, the next frame is a pass
                # frame still, not a teach frame taken from somewhere else along the pass.
                self._teach, self._passes = None, list(self.frames)
                self._teach_problem = ("frames.jsonl has no frames" if first_skip is None
                                       else self._skipped_text(first_skip))
            return
        teach = [f for f in self.frames if f.role == "teach"]
        self._teach = teach[0] if teach else None
        if self._teach is None:
            lost = [s for s in self.skipped_frames if self._skipped_roles.get(s[0]) == "teach"]
            self._teach_problem = (self._skipped_text(lost[0]) if lost
                                   else "frames.jsonl has no frame with role 'teach'")
        if len(teach) > 1:
            self.warnings.append(
                f"{self.path / FRAMES_FILE}: {len(teach)} teach frames ({', '.join(str(f.index) for f in teach)}); "
                f"frame {teach[0].index} is the teach frame"
            )
        self._passes = [f for f in self.frames if f.role == "pass"]
        unroled = [f.index for f in self.frames if f.role is None]
        if unroled:
            self.warnings.append(
                f"{self.path / FRAMES_FILE}: {len(unroled)} frames without a role in a recording with roles "
                f"(first: frame {unroled[0]}); they are neither teach nor pass"
            )

    # -- sequence protocol
    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self) -> Iterator[Frame]:
        return iter(self.frames)

    @overload
    def __getitem__(self, i: int) -> Frame: ...
    @overload
    def __getitem__(self, i: slice) -> list[Frame]: ...
    def __getitem__(self, i: int | slice) -> Frame | list[Frame]:
        """The i-th frame in file order (not the frame whose ``index`` is i; see :meth:`by_index`)."""
        return self.frames[i]

    def __repr__(self) -> str:
        return f"Recording({str(self.path)!r}, frames={len(self.frames)})"

    def by_index(self, index: int) -> Frame:
        """The frame whose ``index`` field is ``index``.

        Raises
        ------
        RecordingError
            No such frame (message names the recording and the index).
        """
        for f in self.frames:
            if f.index == index:
                return f
        for line, idx, reason in self.skipped_frames:
            if idx == index:
                raise RecordingError(f"{self.path / FRAMES_FILE}: frame {index} (line {line}) was skipped: {reason}")
        raise RecordingError(f"{self.path / FRAMES_FILE}: no frame with index {index}")

    def _skipped_text(self, s: Skipped) -> str:
        """``frame 0 skipped: REASON``, the reason without its ``FILE line N (frame I):`` prefix."""
        line, idx, reason = s
        prefix = f"{self.path / FRAMES_FILE} line {line}"
        if reason.startswith(prefix):
            reason = reason[len(prefix):]
            if idx is not None:
                reason = reason.removeprefix(f" (frame {idx})")
            reason = reason.removeprefix(": ")
        return f"{f'line {line}' if idx is None else f'frame {idx}'} skipped: {reason}"

    def skipped_json(self) -> list[dict[str, Any]]:
        """:attr:`skipped_frames` as result-file entries ``{"index", "line", "reason"}``."""
        return [{"index": idx, "line": line, "reason": reason} for line, idx, reason in self.skipped_frames]

    # -- roles
    @property
    def teach(self) -> Frame | None:
        """The teach frame (see the module docstring for the rule); ``None`` if there is none."""
        return self._teach

    @property
    def teach_problem(self) -> str | None:
        """Why there is no teach frame (``"frame 0 skipped: REASON"``, ...); ``None`` when there is one."""
        return self._teach_problem

    def require_teach(self) -> Frame:
        """The teach frame.

        Raises
        ------
        RecordingError
            There is none (a recording without a usable teach frame is bad
            input); the message names frames.jsonl and says why.
        """
        if self._teach is None:
            raise RecordingError(f"{self.path / FRAMES_FILE}: no teach frame ({self._teach_problem})")
        return self._teach

    @property
    def passes(self) -> list[Frame]:
        """The frames taken along the pass, in file order."""
        return list(self._passes)

    # -- geometry
    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels of the raw images, from the left calibration."""
        return int(self.rig.left.width), int(self.rig.left.height)

    def camera_centres(self) -> np.ndarray:
        """Left camera centres in ``base``, shape (N, 3), metres, in file order."""
        return np.array([f.T_base_camera[:3, 3] for f in self.frames]).reshape(-1, 3)

    def path_length_m(self) -> float:
        """Length of the camera's path: the sum of the steps between consecutive frames' centres, metres."""
        c = self.camera_centres()
        return float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum()) if len(c) > 1 else 0.0

    def summary(self, read_first_image: bool = True) -> dict[str, Any]:
        """Facts about the recording, as printed by ``screwsight info``.

        Parameters
        ----------
        read_first_image : bool
            Read the first frame's left image to tell mono from RGB (raises
            :class:`ImageError` if it is unreadable); without it ``color`` is
            ``None``.

        Returns
        -------
        dict
            Plain JSON types; lengths in metres except ``baseline_mm``.
        """
        roles = {"teach": 0, "pass": 0, "none": 0}
        for f in self.frames:
            roles[f.role or "none"] += 1
        color = None
        if read_first_image and self.frames:
            color = "rgb" if self.frames[0].load_left().ndim == 3 else "mono"
        stamps = [f.stamp for f in self.frames]
        n_joints = sorted({len(f.joints) for f in self.frames if f.joints is not None})
        gt = self.ground_truth
        return {
            "path": str(self.path),
            "frames": len(self.frames),
            "teach_index": self.teach.index if self.teach is not None else None,
            "passes": len(self._passes),
            "roles": roles,
            "image_size": list(self.image_size),
            "color": color,
            "calibration": {
                "left": _camera_summary(self.rig.left),
                "right": _camera_summary(self.rig.right),
                "f_rect_px": float(self.rig.f_rect_px),
                "baseline_mm": float(self.rig.baseline_m) * 1000.0,
            },
            "path_length_m": self.path_length_m(),
            "stamps": {
                "first": min(stamps) if stamps else None,
                "last": max(stamps) if stamps else None,
                "span_s": (max(stamps) - min(stamps)) if stamps else None,
            },
            "joints": {
                "frames_with_joints": sum(f.joints is not None for f in self.frames),
                "dof": n_joints,
            },
            "ground_truth": None
            if gt is None
            else {
                "screws": len(gt.screws),
                "visible_screws": sum(s.visible for s in gt.screws),
                "members": len(gt.members),
                "scene": {k: v for k, v in gt.scene.items() if isinstance(v, (str, int, float, bool)) or v is None},
            },
            "skipped": self.skipped_json(),
            "warnings": list(self.warnings),
        }


def _camera_summary(cam: PinholeCamera) -> dict[str, Any]:
    K = np.asarray(cam.K, dtype=float)
    return {
        "name": getattr(cam, "name", None),
        "fx": float(K[0, 0]),
        "fy": float(K[1, 1]),
        "cx": float(K[0, 2]),
        "cy": float(K[1, 2]),
        "distortion_model": getattr(cam, "distortion_model", None),
        "D": np.asarray(cam.D, dtype=float).ravel().tolist(),
    }


# ---------------------------------------------------------------- writer


class RecordingWriter:
    """Write a recording in format 1, frame by frame, safe against being killed.

    Parameters
    ----------
    path : str or PathLike
        The recording folder; created if missing.
    rig : StereoRig
        Calibration, written at once to ``left.yaml`` / ``right.yaml``.
    overwrite : bool
        Replace the recording files in a non-empty folder (``left.yaml``,
        ``right.yaml``, ``frames.jsonl``, ``ground_truth.json``, ``left/``,
        ``right/``; anything else there is left alone). Without it a non-empty
        folder is refused.
    png_compression : int or None
        zlib level 0-9 for the PNGs; ``None`` (default) keeps OpenCV's own
        PNG settings, which on camera-like images are both faster and
        smaller than any explicit level (``benchmarks/bench_recording.py``).

    Raises
    ------
    RecordingError
        The folder is not empty (and ``overwrite`` is false) or is a file.

    Examples
    --------
    >>> with RecordingWriter("REC", rig) as w:          # doctest: +SKIP
    ...     w.write(left_rgb, right_rgb, T_base_camera, stamp=0.0, role="teach")
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        rig: StereoRig,
        overwrite: bool = False,
        png_compression: int | None = None,
    ) -> None:
        from .camera.calibfile import save_stereo

        self.path = Path(path)
        self.rig = rig
        self._png_params = [] if png_compression is None else [int(cv2.IMWRITE_PNG_COMPRESSION), int(png_compression)]
        if self.path.exists() and not self.path.is_dir():
            raise RecordingError(f"{self.path}: exists and is not a folder")
        if self.path.is_dir() and any(self.path.iterdir()):
            if not overwrite:
                raise RecordingError(f"{self.path}: folder is not empty (use --overwrite to replace the recording)")
            for name in (FRAMES_FILE, LEFT_CALIB_FILE, RIGHT_CALIB_FILE, GROUND_TRUTH_FILE):
                (self.path / name).unlink(missing_ok=True)
            for name in ("left", "right"):
                if (self.path / name).is_dir():
                    shutil.rmtree(self.path / name)
        (self.path / "left").mkdir(parents=True, exist_ok=True)
        (self.path / "right").mkdir(exist_ok=True)
        save_stereo(self.path, rig)
        self._cams = (rig.left, rig.right)
        self.frames: list[Frame] = []
        self._file = open(self.path / FRAMES_FILE, "wb")  # noqa: SIM115 - kept open across writes
        self._sync()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def closed(self) -> bool:
        return self._file.closed

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def _encode(self, img: np.ndarray, side: int, index: int) -> bytes:
        name = ("left", "right")[side]
        img = np.asarray(img)
        if img.dtype != np.uint8:
            raise ImageError(f"frame {index} {name} image: {img.dtype} pixels, expected uint8")
        if img.ndim == 3 and img.shape[2] == 1:
            img = img[:, :, 0]
        if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
            raise ImageError(f"frame {index} {name} image: shape {img.shape}, expected (H, W) or (H, W, 3)")
        cam = self._cams[side]
        h, w = img.shape[:2]
        if (w, h) != (int(cam.width), int(cam.height)):
            raise ImageError(f"frame {index} {name} image: {w}x{h}, calibration says {cam.width}x{cam.height}")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        ok, buf = cv2.imencode(".png", img, self._png_params)
        if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
            raise ImageError(f"frame {index} {name} image: PNG encoding failed")
        return buf.tobytes()

    def write(
        self,
        left: np.ndarray,
        right: np.ndarray,
        T_base_camera: np.ndarray,
        stamp: float | None = None,
        role: str | None = None,
        joints: Sequence[float] | None = None,
    ) -> Frame:
        """Append one stereo pair.

        Parameters
        ----------
        left, right : ndarray, uint8, shape (H, W) or (H, W, 3)
            Raw images, RGB channel order, of the calibration's size.
        T_base_camera : ndarray, shape (4, 4)
            Pose of the left camera's optical frame in ``base``; must be rigid.
        stamp : float, optional
            Capture time in seconds; the wall clock (``time.time()``) if omitted.
        role : {"teach", "pass"}, optional
        joints : sequence of float, optional
            Joint angles at capture, radians.

        Returns
        -------
        Frame
            The frame as written (it can read its images back).
        """
        if self._file.closed:
            raise ValueError(f"{self.path}: RecordingWriter is closed")
        index = len(self.frames)
        T = check_rigid(T_base_camera, f"frame {index}: T_base_camera")
        stamp = time.time() if stamp is None else float(stamp)
        if not math.isfinite(stamp):
            raise RecordingError(f"frame {index}: stamp {stamp!r} is not finite")
        if role is not None and role not in ROLES:
            raise RecordingError(f"frame {index}: unknown role {role!r}, expected one of {', '.join(ROLES)}")
        if joints is not None:
            joints = [float(q) for q in joints]
            if not all(math.isfinite(q) for q in joints):
                raise RecordingError(f"frame {index}: joints contain non-finite values")
        # Encode both before writing either, so a bad right image leaves no orphan left PNG.
        png_l = self._encode(left, 0, index)
        png_r = self._encode(right, 1, index)
        rel_l, rel_r = f"left/{index:06d}.png", f"right/{index:06d}.png"
        atomic_write_bytes(self.path / rel_l, png_l)
        atomic_write_bytes(self.path / rel_r, png_r)
        frame = Frame(index, stamp, rel_l, rel_r, T, role, joints, _root=self.path, _cameras=self._cams)
        # The line goes out in one write after both images exist: a kill leaves
        # either no line for this frame or (at worst) a truncated last line.
        self._file.write((json.dumps(frame.to_dict()) + "\n").encode("utf-8"))
        self._sync()
        self.frames.append(frame)
        return frame

    def write_ground_truth(self, gt: GroundTruth) -> Path:
        """Write ``ground_truth.json`` atomically."""
        return gt.save(self.path / GROUND_TRUTH_FILE)

    def close(self) -> None:
        """Flush and close ``frames.jsonl`` (idempotent)."""
        if not self._file.closed:
            self._sync()
            self._file.close()

