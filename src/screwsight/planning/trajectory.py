"""The pass under an LGS member: the paper's ``u = q + lambda v`` shifted below the face.

Geometry (all in ``base``, z up):

- The member's estimated centre line is ``q + lambda v`` (``q`` on the underside face,
  ``v`` unit). The pass line is ``u(lambda) = q + lambda v + offset_m * n`` with ``n``
  the downward unit vector perpendicular to ``v`` (``-z`` made orthogonal to ``v``; for a
  horizontal member exactly ``-z``). So the pass is parallel to the member and exactly
  ``offset_m`` from its face, also when the estimate is not horizontal.
- Camera orientation at every waypoint: optical z = ``-n`` (straight up for a horizontal
  member, perpendicular to the member otherwise), optical x = ``+v`` (the image's long
  axis, 640 px, runs along the member, so each screw stays in view over the longest
  stretch of the pass), optical y = z x x. The optical centre is on the pass line, so the
  member's centre line crosses the image centre in every image.
- Waypoints are the grid ``lambda_k = lambda_0 + k / N`` (N images per metre, 5..100):
  consecutive camera positions are exactly ``1/N`` m apart. ``lambda_0`` is the foot of
  the teach camera on the pass line (or of the arm's shoulder when no teach pose is
  given). The pass is flown in increasing ``lambda``.
- The interval of ``lambda`` is the arm's workspace along the line, found by IK: the
  planner walks the grid outward from ``lambda_0`` in both directions, each IK warm
  started from its neighbour; where the IK fails for ``ceil(0.1 N)`` grid points in a
  row (0.1 m) or the point is beyond the arm's reach bound, the workspace has ended and
  the boundary is bisected to 0.1 mm between the last feasible and the first infeasible
  ``lambda``. A failure with feasible waypoints on both sides is a *skipped* waypoint.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..errors import ScrewsightError
from ..member import MemberEstimate, SteepMemberError
from ..transforms import make_transform

__all__ = [
    "PlanningError",
    "OutOfReachError",
    "MemberLike",
    "pass_line",
    "pass_pose",
    "PassPlan",
    "plan_pass",
    "IMAGES_PER_M_RANGE",
    "MAX_OFFSET_M",
]

#: Allowed images per metre (the paper's Fig. 7 spans 10..50).
IMAGES_PER_M_RANGE = (5, 100)
#: The largest camera-to-face offset, m: past it the arm would fly a pass it cannot see the screws from.
MAX_OFFSET_M = 2.0

# Bisection resolution of a workspace boundary along the pass, m.
BOUNDARY_TOL_M = 1e-4


class PlanningError(ScrewsightError):
    """A pass cannot be planned from this input (CLI exit 2)."""


class OutOfReachError(PlanningError):
    """No camera pose along the pass is reachable (CLI exit 3); nothing moves.

    Attributes
    ----------
    distance_m : float
        Distance from the arm's shoulder centre to the nearest point of the pass line, m.
    reach_m : float
        The arm's reach bound from the shoulder centre, m.
    """

    def __init__(self, message: str, distance_m: float, reach_m: float) -> None:
        super().__init__(message)
        self.distance_m = distance_m
        self.reach_m = reach_m


class MemberLike(Protocol):
    """What the planner needs of an LGS estimate (e.g. :class:`screwsight.member.MemberEstimate`)."""

    point: Any  # (3,) on the underside face's centre line, base, m
    direction: Any  # (3,) unit vector along the member
    width_m: float


def pass_line(member: MemberLike, offset_m: float, x_sign: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pass line ``u(lambda) = u0 + lambda v`` and the camera rotation along it.

    Parameters
    ----------
    member : MemberLike
    offset_m : float
        Distance below the member's face, m.
    x_sign : {1, -1}
        The image x axis is ``x_sign * v`` (a line looks the same in an image turned by
        180 deg; the restricted 4-DOF arm takes whichever it reaches better).

    Returns
    -------
    u0 : ndarray, shape (3,)
        ``q + offset_m * n``: the pass line's point at ``lambda = 0``, base, m.
    v : ndarray, shape (3,)
        Unit direction (the member's).
    R_base_camera : ndarray, shape (3, 3)
        Orientation of the LEFT camera optical frame at every waypoint.
    """
    m = MemberEstimate.from_any(member)
    v = m.direction
    try:
        z = m.R_base_member()[:, 2]  # optical axis = face normal, looking up at the face
    except SteepMemberError as exc:
        raise PlanningError(str(exc)) from None
    n = -z
    x = v if x_sign >= 0 else -v
    R = np.column_stack([x, np.cross(z, x), z])
    return m.point + offset_m * n, v, R


def pass_pose(member: MemberLike, offset_m: float, lam: float, x_sign: int = 1) -> np.ndarray:
    """``T_base_camera`` (4, 4) of the pass at ``lambda = lam`` (m along the member)."""
    u0, v, R = pass_line(member, offset_m, x_sign)
    return make_transform(R, u0 + lam * v)


@dataclass
class PassPlan:
    """A planned pass: camera poses and the joint angles that reach them.

    Attributes
    ----------
    member : MemberEstimate
    offset_m, images_per_m, dof : as asked for.
    waypoints : list of ndarray (4, 4)
        Asked-for ``T_base_camera`` of each flyable waypoint, in flight order.
    joints : list of ndarray (7,)
        IK solution of each waypoint, S1..W2, rad (locked joints included for ``dof=4``).
    lambdas : list of float
        Position of each waypoint along the member, m.
    indices : list of int
        Grid index of each waypoint (0 = first grid point of the pass).
    pos_err_m, rot_err_rad : list of float
        IK residual of each waypoint (``rot_err_rad`` is the restricted arm's orientation
        residual when ``dof=4``).
    lambda_range : (float, float)
        The workspace's interval along the pass line (bisected boundaries), m.
    skipped : list of dict
        ``{"index", "lambda", "reason"}`` for waypoints whose IK failed.
    cut : list of dict
        ``{"side": "start"|"end", "lambda", "point", "reason"}``: where the pass ends
        at the workspace boundary, and why.
    """

    member: MemberEstimate
    offset_m: float
    images_per_m: int
    dof: int
    x_sign: int = 1
    waypoints: list[np.ndarray] = field(default_factory=list)
    joints: list[np.ndarray] = field(default_factory=list)
    lambdas: list[float] = field(default_factory=list)
    indices: list[int] = field(default_factory=list)
    pos_err_m: list[float] = field(default_factory=list)
    rot_err_rad: list[float] = field(default_factory=list)
    lambda_range: tuple[float, float] = (0.0, 0.0)
    lambda_requested: tuple[float, float] | None = None
    skipped: list[dict] = field(default_factory=list)
    cut: list[dict] = field(default_factory=list)
    joint_names: tuple[str, ...] = ()
    T_flange_camera: np.ndarray | None = None

    @property
    def spacing_m(self) -> float:
        return 1.0 / self.images_per_m

    @property
    def length_m(self) -> float:
        """Length flown: first to last waypoint, m."""
        return float(self.lambdas[-1] - self.lambdas[0]) if self.lambdas else 0.0

    @property
    def max_joint_step_rad(self) -> float:
        """Largest change of any joint between consecutive waypoints, rad (a branch switch shows here)."""
        if len(self.joints) < 2:
            return 0.0
        return float(np.max(np.abs(np.diff(np.array(self.joints), axis=0))))

    def to_json(self) -> dict:
        """The plan as a JSON-able dict (``screwsight plan --out FILE.json``)."""
        return {
            "format": "screwsight-plan-1",
            "arm": f"PA-10-7C, dof {self.dof}",
            "member": self.member.to_json(),
            "offset_m": self.offset_m,
            "images_per_m": self.images_per_m,
            "spacing_m": self.spacing_m,
            "dof": self.dof,
            "image_x": "+direction" if self.x_sign > 0 else "-direction",
            "joint_names": list(self.joint_names),
            "T_flange_camera": None if self.T_flange_camera is None else self.T_flange_camera.tolist(),
            "lambda_range": list(self.lambda_range),
            "lambda_requested": None if self.lambda_requested is None else list(self.lambda_requested),
            "length_m": self.length_m,
            "max_joint_step_rad": self.max_joint_step_rad,
            "waypoints": [
                {
                    "index": i,
                    "lambda": lam,
                    "T_base_camera": T.tolist(),
                    "joints": q.tolist(),
                    "pos_err_m": pe,
                    "rot_err_rad": re,
                }
                for i, lam, T, q, pe, re in zip(
                    self.indices, self.lambdas, self.waypoints, self.joints, self.pos_err_m, self.rot_err_rad
                )
            ],
            "skipped": self.skipped,
            "cut": self.cut,
        }

    def to_csv(self) -> str:
        """One row per waypoint: index, lambda, camera position, quaternion, joints, residuals."""
        from scipy.spatial.transform import Rotation

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        names = list(self.joint_names) or [f"q{i + 1}" for i in range(7)]
        w.writerow(
            ["index", "lambda_m", "x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"]
            + [f"{n}_rad" for n in names]
            + ["pos_err_m", "rot_err_rad"]
        )
        for i, lam, T, q, pe, re in zip(
            self.indices, self.lambdas, self.waypoints, self.joints, self.pos_err_m, self.rot_err_rad
        ):
            x, y, z, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
            w.writerow(
                [i, f"{lam:.9f}", *(f"{c:.9f}" for c in T[:3, 3]), f"{qw:.12f}", f"{x:.12f}", f"{y:.12f}",
                 f"{z:.12f}", *(f"{a:.12f}" for a in q), f"{pe:.3e}", f"{re:.3e}"]
            )
        return buf.getvalue()

    def summary(self) -> str:
        """A few human-readable lines (degrees and mm)."""
        lines = [
            f"pass: {len(self.waypoints)} waypoints over {self.length_m:.3f} m "
            f"({self.images_per_m}/m, offset {self.offset_m * 1e3:.0f} mm, dof {self.dof}); "
            f"workspace lambda [{self.lambda_range[0]:+.4f}, {self.lambda_range[1]:+.4f}] m; "
            f"largest joint step {math.degrees(self.max_joint_step_rad):.1f} deg"
        ]
        for c in self.cut:
            lines.append(f"cut at the {c['side']}: lambda {c['lambda']:+.4f} m, {c['reason']}")
        for s in self.skipped:
            lines.append(f"skipped waypoint {s['index']} (lambda {s['lambda']:+.4f} m): {s['reason']}")
        if self.dof == 4 and self.rot_err_rad:
            lines.append(
                f"orientation residual of the 4-DOF arm: max {math.degrees(max(self.rot_err_rad)):.2f} deg"
            )
        return "\n".join(lines)


def _validate(offset_m: float, images_per_m: int) -> None:
    lo, hi = IMAGES_PER_M_RANGE
    if not isinstance(images_per_m, (int, np.integer)) or not lo <= images_per_m <= hi:
        raise PlanningError(f"images_per_m: {images_per_m!r} outside {lo}..{hi}")
    if not (math.isfinite(offset_m) and 0.0 < offset_m <= MAX_OFFSET_M):
        raise PlanningError(f"offset_m: {offset_m!r} must be in (0, {MAX_OFFSET_M:g}] m")


def plan_pass(
    member: MemberLike,
    arm: Any = None,
    offset_m: float = 0.3,
    images_per_m: int = 30,
    T_base_camera_start: np.ndarray | None = None,
    q_start: np.ndarray | None = None,
    lambda_range: tuple[float, float] | None = None,
) -> PassPlan:
    """Plan the pass under ``member`` that ``arm`` can fly.

    Parameters
    ----------
    member : MemberLike
        ``.point`` (3,), ``.direction`` (3,), ``.width_m``, in ``base``.
    arm : PA10Arm, optional
        Anything with ``ik(T, q_seed) -> IKResult``, ``home`` (7,) and ``dof``;
        a 7-DOF :class:`~screwsight.planning.ik.PA10Arm` if omitted.
    offset_m : float
        Distance of the camera's optical centre below the member's face, m.
    images_per_m : int
        Waypoints per metre along the member, 5..100.
    T_base_camera_start : ndarray, shape (4, 4), optional
        The teach pose: the grid is anchored at its foot on the pass line.
    q_start : ndarray, shape (7,), optional
        Joints at the teach pose, the first IK's seed.
    lambda_range : (float, float), optional
        Only plan inside this interval of ``lambda`` (e.g. the member's known extent);
        the workspace still bounds it. Without it the whole reachable line is planned.

    Returns
    -------
    PassPlan

    Raises
    ------
    PlanningError
        Bad ``offset_m``/``images_per_m``, a member seen end-on (vertical).
    OutOfReachError
        No waypoint of the pass is reachable; the message gives the distance.
    """
    from .ik import PA10Arm
    from .pa10 import ArmGeometry

    _validate(offset_m, images_per_m)
    m = MemberEstimate.from_any(member)
    if arm is None:
        arm = PA10Arm(dof=7)
    geom = ArmGeometry.default(arm.T_flange_camera) if hasattr(arm, "T_flange_camera") else ArmGeometry.default()
    u0, v, R = pass_line(m, offset_m)
    step = 1.0 / images_per_m
    dof = int(getattr(arm, "dof", 7))

    def pose(lam: float) -> np.ndarray:
        return make_transform(R, u0 + lam * v)

    def dist(lam: float) -> float:
        return float(np.linalg.norm(u0 + lam * v - geom.shoulder_m))

    def unreachable(lam: float) -> str:
        """A certain reason why ``lam`` cannot be reached, else ``""`` (IK decides)."""
        if hasattr(arm, "unreachable_reason"):
            return arm.unreachable_reason(pose(lam))
        if dist(lam) > geom.reach_m:
            return f"the camera would be {dist(lam):.4f} m from the shoulder (reach bound {geom.reach_m:.3f} m)"
        return ""

    lam_near = float((geom.shoulder_m - u0) @ v)
    d_min = dist(lam_near)
    lo_req, hi_req = (-math.inf, math.inf) if lambda_range is None else (float(min(lambda_range)), float(max(lambda_range)))
    # No point further than the reach bound from the shoulder can be reached: this bounds
    # every search below (the actual boundary is found by IK).
    half_chord = math.sqrt(max(geom.reach_m**2 - d_min**2, 0.0))
    lo_b, hi_b = max(lo_req, lam_near - half_chord), min(hi_req, lam_near + half_chord)

    def out_of_reach(why: str) -> OutOfReachError:
        return OutOfReachError(
            f"member out of reach: the pass line {offset_m * 1e3:.0f} mm below it comes no closer than "
            f"{d_min:.3f} m to the arm's shoulder (reach bound {geom.reach_m:.3f} m); {why}; nothing moved",
            d_min,
            geom.reach_m,
        )

    if d_min > geom.reach_m or lo_b > hi_b:
        raise out_of_reach("no point of the pass line is within the reach bound" if d_min > geom.reach_m
                           else "the requested range lies outside the reach bound")

    # The anchor of the grid: the teach camera's foot on the line, else the shoulder's.
    if T_base_camera_start is not None:
        lam0 = float((np.asarray(T_base_camera_start, float)[:3, 3] - u0) @ v)
    else:
        lam0 = lam_near
    lam0 = min(max(lam0, lo_b), hi_b)
    seed = arm.home if q_start is None else np.asarray(q_start, float)
    r0 = arm.ik(pose(lam0), q_seed=seed)
    x_sign = 1
    if dof != 7:
        # The restricted arm cannot turn the image about the optical axis: take the
        # image x direction (+v or -v) that leaves the smaller orientation residual.
        R_flip = np.column_stack([-R[:, 0], -R[:, 1], R[:, 2]])
        r_flip = arm.ik(make_transform(R_flip, u0 + lam0 * v), q_seed=seed)
        if r_flip.ok and (not r0.ok or r_flip.rot_err_rad < r0.rot_err_rad):
            R, r0, x_sign = R_flip, r_flip, -1
    if not r0.ok:
        # Scan the reachable chord for any feasible point, nearest the anchor first; the
        # grid is then anchored there.
        cands = np.arange(lo_b, hi_b + 1e-12, 0.05)
        for lam in sorted(cands, key=lambda x: abs(x - lam0)):
            if unreachable(float(lam)):
                continue
            r0 = arm.ik(pose(float(lam)), q_seed=seed)
            if r0.ok:
                lam0 = float(lam)
                break
        else:
            raise out_of_reach("no camera pose along it is reachable: "
                               + (unreachable(lam0) or r0.reason))

    max_gap = max(1, math.ceil(0.1 * images_per_m))
    found: dict[int, Any] = {0: r0}
    failed: dict[int, str] = {}
    bounds: dict[int, tuple[float, str]] = {}

    def boundary(last_ok: int, sgn: int) -> tuple[float, str]:
        """Bisect the workspace boundary between grid points ``last_ok`` and ``last_ok + sgn``."""
        lam_ok, lam_bad = lam0 + last_ok * step, lam0 + (last_ok + sgn) * step
        q_ok = found[last_ok].q
        while abs(lam_bad - lam_ok) > BOUNDARY_TOL_M:
            mid = 0.5 * (lam_ok + lam_bad)
            rm = None if unreachable(mid) else arm.ik(pose(mid), q_seed=q_ok, n_restarts=1)
            if rm is not None and rm.ok:
                lam_ok, q_ok = mid, rm.q
            else:
                lam_bad = mid
        why = unreachable(lam_bad) or f"no IK solution beyond it ({dist(lam_bad):.3f} m from the shoulder)"
        return lam_ok, f"workspace boundary: {why}"

    for sgn in (+1, -1):
        q_prev = r0.q
        last_ok = 0
        k = 0
        while True:
            k += sgn
            lam = lam0 + k * step
            if (sgn > 0 and lam > hi_req + 1e-12) or (sgn < 0 and lam < lo_req - 1e-12):
                # The requested range ends inside the workspace: not a cut, unless the
                # last grid points before it failed.
                bounds[sgn] = boundary(last_ok, sgn) if k - sgn != last_ok else (lam0 + last_ok * step, "")
                break
            beyond = unreachable(lam)
            r = None if beyond else arm.ik(pose(lam), q_seed=q_prev, n_restarts=0)
            if r is not None and not r.ok:
                # The warm start can be stuck on one branch: try fresh starts before
                # calling the point infeasible.
                r = arm.ik(pose(lam), q_seed=q_prev)
            if r is not None and r.ok:
                found[k] = r
                q_prev = r.q
                last_ok = k
                continue
            failed[k] = beyond if r is None else r.reason
            if beyond or abs(k - last_ok) >= max_gap:
                bounds[sgn] = boundary(last_ok, sgn)
                break
        # Failures after the last feasible grid point are where the pass is cut, not skips.
        for kk in [kk for kk in failed if (kk - last_ok) * sgn > 0]:
            del failed[kk]

    plan = PassPlan(
        member=m,
        offset_m=float(offset_m),
        images_per_m=int(images_per_m),
        dof=dof,
        x_sign=x_sign,
        lambda_requested=None if lambda_range is None else (lo_req, hi_req),
        joint_names=tuple(getattr(arm, "joint_names", ())),
        T_flange_camera=getattr(arm, "T_flange_camera", None),
    )
    ks = sorted(set(found) | set(failed))
    k_first = ks[0]
    for k in ks:
        lam = lam0 + k * step
        if k in found:
            r = found[k]
            plan.waypoints.append(pose(lam))
            plan.joints.append(np.asarray(r.q, float).copy())
            plan.lambdas.append(lam)
            plan.indices.append(k - k_first)
            plan.pos_err_m.append(float(r.pos_err_m))
            plan.rot_err_rad.append(float(r.rot_err_rad))
        else:
            plan.skipped.append({"index": k - k_first, "lambda": lam, "reason": failed[k]})
    plan.lambda_range = (bounds[-1][0], bounds[+1][0])
    for sgn, side in ((-1, "start"), (+1, "end")):
        lam_b, why = bounds[sgn]
        if why:
            plan.cut.append({"side": side, "lambda": lam_b, "point": (u0 + lam_b * v).tolist(), "reason": why})
    return plan
