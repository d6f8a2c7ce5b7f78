"""Camera poses for the simulator: the operator's teach view and straight passes.

Image orientation of a pass (:func:`pass_poses`): the camera looks straight
up (optical z = base +z), its x axis (image u, to the right) points along the
member's direction ``end - start`` projected on the horizontal, so **the
member runs across the image along u, through the image centre**, and the
camera moves toward +u. Image v (down in the image) is then base
``z x d`` (to the left of the direction of travel, seen from below).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ScrewsightError, TransformError
from ..groundtruth import Member
from ..transforms import check_rigid, look_at_rotation, make_transform, rotation_about
from .scene import Scene

__all__ = ["teach_pose", "pass_poses", "look_up_pose", "load_poses", "PosesError"]


class PosesError(ScrewsightError):
    """A poses file that cannot be used."""


def _horizontal(d: np.ndarray) -> np.ndarray:
    h = np.array([d[0], d[1], 0.0])
    n = np.linalg.norm(h)
    if n < 1e-9:
        raise ValueError("member is vertical: no horizontal direction")
    return h / n


def look_up_pose(point_base: np.ndarray, x_dir: np.ndarray) -> np.ndarray:
    """Camera at ``point_base`` looking straight up (+z) with image u along ``x_dir``.

    Returns
    -------
    T_base_camera : ndarray, shape (4, 4)
    """
    R = look_at_rotation([0.0, 0.0, 1.0], _horizontal(np.asarray(x_dir, float)))
    return make_transform(R, point_base)


def teach_pose(scene: Scene, rng: np.random.Generator | None = None, distance_m: float = 1.0,
               member_id: int | None = None) -> tuple[np.ndarray, int]:
    """The operator's starting view: about ``distance_m`` below a joist, looking up at it.

    Parameters
    ----------
    scene : Scene
    rng : numpy Generator, optional
        None: the nominal pose -- straight up, under the middle of the member,
        the member along image u. With a generator (the paper's Table 1
        runs, "a different location of its workspace"): a point in the middle
        60 % of the member, the viewing direction tilted up to 10 deg from
        vertical, any rotation of the image about the optical axis, the aim
        point up to 40 mm beside the member (so the member is *near*, not at,
        the image centre) and the distance within +-10 %.
    distance_m : float
        Camera centre to the member face, metres (along the optical axis).
    member_id : int, optional
        Which joist; default the central joist (rng None) or a random joist
        among the three nearest the ceiling's centre.

    Returns
    -------
    T_base_camera : ndarray, shape (4, 4)
    member_id : int
    """
    joists = scene.joists()
    if member_id is None:
        if rng is None:
            member = scene.central_member()
        else:
            c = scene.T_base_ceiling[:3, 3]
            near = sorted(joists, key=lambda m: float(m.distance_to_line(c)))[:3]
            member = near[int(rng.integers(0, len(near)))]
    else:
        member = scene.ground_truth.member(int(member_id))
    d = member.direction
    h = _horizontal(d)
    if rng is None:
        p = member.point_at(0.5 * member.length)
        return look_up_pose(p - [0.0, 0.0, distance_m], h), member.id
    s = float(rng.uniform(0.2, 0.8))
    p = member.start + s * (member.end - member.start)
    side = np.cross([0.0, 0.0, 1.0], h)
    aim = p + side * float(rng.uniform(-0.04, 0.04))
    tilt = math.radians(float(rng.uniform(0.0, 10.0)))
    az = float(rng.uniform(0.0, 2.0 * math.pi))
    view = rotation_about([math.cos(az), math.sin(az), 0.0], tilt) @ np.array([0.0, 0.0, 1.0])
    dist = distance_m * float(rng.uniform(0.9, 1.1))
    centre = aim - view * dist
    roll = float(rng.uniform(-math.pi, math.pi))
    x_hint = rotation_about(view, roll) @ h
    R = look_at_rotation(view, x_hint)
    return make_transform(R, centre), member.id


def pass_poses(member: Member, images_per_m: float = 30.0, offset_m: float = 0.3,
               length_m: float | None = None, margin_m: float = 0.15) -> list[np.ndarray]:
    """A straight pass under ``member``, camera looking straight up.

    Parameters
    ----------
    member : Member
        The (ground-truth or estimated) member; its ``start``/``end`` are on
        the centre line of the underside face.
    images_per_m : float
        Waypoints per metre (the paper's parameter, 10-50).
    offset_m : float
        Camera centre below the member face, metres (the paper: 0.3).
    length_m : float, optional
        Pass length, centred on the member's middle; default the member's
        length minus ``margin_m`` at each end.
    margin_m : float

    Returns
    -------
    list of ndarray, shape (4, 4)
        ``T_base_camera`` at spacing ``1 / images_per_m`` along the member;
        the member runs along image u (see the module docstring).

    Raises
    ------
    PosesError
        ``images_per_m``, ``offset_m`` or the pass length not a positive
        finite number.
    """
    # `not x > 0` also refuses NaN; infinities would ask for endless passes.
    if not (images_per_m > 0 and math.isfinite(images_per_m)):
        raise PosesError(f"images_per_m {images_per_m!r}: must be a positive number")
    if not (offset_m > 0 and math.isfinite(offset_m)):
        raise PosesError(f"offset_m {offset_m!r}: must be a positive number of metres")
    d = member.direction
    h = _horizontal(d)
    L = member.length
    run = L - 2 * margin_m if length_m is None else float(length_m)
    if not (run > 0 and math.isfinite(run)):
        raise PosesError(f"pass length {run:.3f} m: nothing to pass")
    n = int(math.floor(run * images_per_m + 1e-9)) + 1
    s0 = (L - run) / 2
    poses = []
    for k in range(n):
        p = member.start + d * (s0 + k / images_per_m)
        poses.append(look_up_pose(p - [0.0, 0.0, offset_m], h))
    return poses


def load_poses(path) -> tuple[list[np.ndarray], list[str | None], list[list[float] | None]]:
    """Read camera poses from a JSON file.

    Accepted forms: a list of 4x4 ``T_base_camera`` matrices; or an object
    ``{"poses": [...]}`` (also ``"waypoints"`` or ``"frames"``) whose items
    are 4x4 matrices or objects with ``T_base_camera`` (and optionally
    ``role`` and ``joints``).

    Returns
    -------
    poses : list of ndarray, shape (4, 4)
    roles : list of str or None
    joints : list of list of float or None

    Raises
    ------
    PosesError
        Unreadable file, bad JSON, no poses, or a pose that is not a rigid 4x4
        (the message names the file and the item).
    """
    from pathlib import Path

    from ..fileio import read_json

    p = Path(path)
    data = read_json(p, PosesError)
    items = data
    if isinstance(data, dict):
        for key in ("poses", "waypoints", "frames"):
            if key in data:
                items = data[key]
                break
        else:
            raise PosesError(f"{p}: no 'poses' list")
    if not isinstance(items, list) or not items:
        raise PosesError(f"{p}: expected a non-empty list of poses")
    poses, roles, joints = [], [], []
    for i, it in enumerate(items):
        where = f"{p}: pose {i}"
        role = jt = None
        if isinstance(it, dict):
            if "T_base_camera" not in it:
                raise PosesError(f"{where}: no T_base_camera")
            role, jt, T = it.get("role"), it.get("joints"), it["T_base_camera"]
        else:
            T = it
        try:
            poses.append(check_rigid(T, where))
        except TransformError as exc:
            raise PosesError(str(exc)) from None
        if role is not None and role not in ("teach", "pass"):
            raise PosesError(f"{where}: role {role!r}, expected teach or pass")
        roles.append(role)
        joints.append(None if jt is None else [float(q) for q in jt])
    return poses, roles, joints
