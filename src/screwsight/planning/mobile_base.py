"""A mobile base that carries the arm along the member: passes longer than the arm's reach.

The paper's fix for its screw no. 10 ("located at the end of the robot's trajectory ...
can be solved considering a mobile base"). The base drives on the floor parallel to the
member (its horizontal direction ``h``), without turning, and stops at *stations*; at
each the arm flies the part of the pass it reaches. Frames:

- ``base`` (the recording's frame, z up) is the base frame where the base stands now; the
  base at station ``j`` is ``T_base_station_j = Trans(s_j h)`` (``s_0 = 0``, unless the
  stretch starts behind the arm's reach: then the base first drives back, ``s_0 < 0``);
- a station's joints are the arm's, so ``T_base_camera = T_base_station_j @ FK(q)``.

All waypoints of all stations lie on one grid ``lambda_0 + k/N``: the spacing stays
exactly ``1/N`` m across stations. After each station the base drives so that its
workspace along the line starts ``overlap_m`` behind the next grid point (the workspace
moves with the base), so the next station picks the grid up where the last one ended. The stretch to cover must be given (``lambda_range``: e.g. the member's
known extent): the member line itself is unbounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..transforms import invert_transform, make_transform
from ..member import MemberEstimate
from .trajectory import MemberLike, PassPlan, PlanningError, pass_line, plan_pass

__all__ = ["Station", "MobilePassPlan", "plan_pass_mobile"]


@dataclass
class Station:
    """One stop of the base and the part of the pass flown from it.

    Attributes
    ----------
    T_base_station : ndarray (4, 4)
        The arm's base at this stop, in ``base`` (the base's frame before it drives).
    plan : PassPlan
        The pass part, planned in the station's own frame.
    """

    T_base_station: np.ndarray
    plan: PassPlan


@dataclass
class MobilePassPlan:
    """A pass flown from several base stations.

    Attributes
    ----------
    stations : list of Station
    waypoints : list of ndarray (4, 4)
        ``T_base_camera`` of every waypoint, in ``base``, in flight order.
    joints : list of ndarray (7,)
        The arm's joints at each waypoint (relative to its station).
    station_of : list of int
        Station index of each waypoint.
    lambdas : list of float
    cut : list of dict
        Where the whole pass ends short of the requested stretch, and why.
    """

    member: MemberEstimate
    images_per_m: int
    stations: list[Station] = field(default_factory=list)
    waypoints: list[np.ndarray] = field(default_factory=list)
    joints: list[np.ndarray] = field(default_factory=list)
    station_of: list[int] = field(default_factory=list)
    lambdas: list[float] = field(default_factory=list)
    cut: list[dict] = field(default_factory=list)

    @property
    def length_m(self) -> float:
        return float(self.lambdas[-1] - self.lambdas[0]) if self.lambdas else 0.0

    def to_json(self) -> dict:
        return {
            "format": "screwsight-mobile-plan-1",
            "member": self.member.to_json(),
            "images_per_m": self.images_per_m,
            "length_m": self.length_m,
            "stations": [
                {"T_base_station": s.T_base_station.tolist(), "plan": s.plan.to_json()} for s in self.stations
            ],
            "waypoints": [
                {"lambda": lam, "station": j, "T_base_camera": T.tolist(), "joints": q.tolist()}
                for lam, j, T, q in zip(self.lambdas, self.station_of, self.waypoints, self.joints)
            ],
            "cut": self.cut,
        }

    def summary(self) -> str:
        lines = [f"mobile pass: {len(self.waypoints)} waypoints over {self.length_m:.3f} m from "
                 f"{len(self.stations)} base stations"]
        for j, s in enumerate(self.stations):
            lines.append(f"  station {j}: base at {np.round(s.T_base_station[:3, 3], 3).tolist()} m, "
                         f"{len(s.plan.waypoints)} waypoints, lambda {s.plan.lambdas[0]:+.3f}..{s.plan.lambdas[-1]:+.3f} m")
        for c in self.cut:
            lines.append(f"  cut at the {c['side']}: {c['reason']}")
        return "\n".join(lines)


def _member_in(T_station_base: np.ndarray, m: MemberEstimate) -> MemberEstimate:
    return MemberEstimate(T_station_base[:3, :3] @ m.point + T_station_base[:3, 3], T_station_base[:3, :3] @ m.direction,
                  m.width_m)


def plan_pass_mobile(
    member: MemberLike,
    arm: Any,
    lambda_range: tuple[float, float],
    offset_m: float = 0.3,
    images_per_m: int = 30,
    max_stations: int = 6,
    overlap_m: float = 0.05,
) -> MobilePassPlan:
    """Cover ``lambda_range`` of the member with passes from successive base stations.

    Parameters
    ----------
    member : MemberLike
        In ``base`` (the base's frame before it drives).
    arm : PA10Arm
    lambda_range : (float, float)
        The stretch of the member line to cover, m (the line's parameter).
    max_stations : int
        Stops of the base at most.
    overlap_m : float
        Workspace overlap kept between consecutive stations, m.

    Returns
    -------
    MobilePassPlan

    Raises
    ------
    OutOfReachError
        From station 0: the member is out of reach of the base's start.
    PlanningError
        A base that cannot follow the member (vertical member).
    """
    m = MemberEstimate.from_any(member)
    lo, hi = float(min(lambda_range)), float(max(lambda_range))
    h = np.array([m.direction[0], m.direction[1], 0.0])
    if np.linalg.norm(h) < 1e-6:
        raise PlanningError("member is vertical: a floor base cannot follow it")
    h /= np.linalg.norm(h)
    step = 1.0 / images_per_m
    out = MobilePassPlan(m, int(images_per_m))
    u0, v, R = pass_line(m, offset_m)
    # Station 0's whole workspace along the line (its start a0 is where each later
    # station's workspace is put, just behind the next grid point).
    a0 = plan_pass(m, arm, offset_m, images_per_m).lambda_range[0]
    vh = float(v @ h)
    # A stretch that starts behind the reach from here: the base first drives back
    # so that station 0's workspace starts overlap_m behind it (the stations then
    # go forward as usual); otherwise station 0 is where the base stands.
    s = (lo - overlap_m - a0) * vh if lo < a0 else 0.0
    next_lam: float | None = None
    for j in range(max_stations):
        T_base_station = make_transform(np.eye(3), s * h)
        m_j = _member_in(invert_transform(T_base_station), m)
        if next_lam is None:
            plan = plan_pass(m_j, arm, offset_m, images_per_m, lambda_range=(lo, hi))
        else:
            # Anchor the grid at the next grid point, in this station's frame.
            T_anchor = invert_transform(T_base_station) @ make_transform(R, u0 + next_lam * v)
            plan = plan_pass(m_j, arm, offset_m, images_per_m, T_base_camera_start=T_anchor,
                             q_start=out.joints[-1], lambda_range=(next_lam - 1e-9, hi))
            if not plan.lambdas or abs(plan.lambdas[0] - next_lam) > 1e-9:
                out.cut.append({"side": "end", "lambda": out.lambdas[-1],
                                "reason": f"station {j} cannot continue the grid at lambda {next_lam:+.4f} m"})
                break
        out.stations.append(Station(T_base_station, plan))
        for lam, q, T in zip(plan.lambdas, plan.joints, plan.waypoints):
            out.lambdas.append(lam)
            out.joints.append(q)
            out.waypoints.append(T_base_station @ T)
            out.station_of.append(j)
        end_cut = [c for c in plan.cut if c["side"] == "end"]
        if not end_cut:
            break  # the requested stretch is covered
        next_lam = plan.lambdas[-1] + step
        if next_lam > hi + 1e-12:
            break
        # Drive so that the workspace starts overlap_m behind the next grid point; the
        # line parameter runs along v, the base along h: scale by their cosine.
        s = (next_lam - overlap_m - a0) * vh
    else:
        out.cut.append({"side": "end", "lambda": out.lambdas[-1],
                        "reason": f"{max_stations} base stations used before lambda {hi:+.4f} m"})
    first = out.stations[0].plan
    out.cut = [c for c in first.cut if c["side"] == "start"] + out.cut
    if not math.isfinite(out.length_m):  # pragma: no cover - plan_pass never returns NaN
        raise PlanningError("mobile pass has no waypoints")
    return out
