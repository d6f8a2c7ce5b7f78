"""The LGS member's line: what the locator measures and the planner and the screw detector use.

One type for it, :class:`MemberEstimate`: a point on the centre line of the
member's underside face, a unit direction along it and the face width, all in
``base``. It reads the ``member`` object of a result file
(``../shared/spec/recording.md``: ``{"point", "direction", "width"}``) with
errors that name the file and field, and can be built from a ground-truth
member (``start``/``end``/``width``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ScrewsightError
from .fileio import read_json

__all__ = ["MemberEstimate", "MemberFileError", "NoMemberError", "SteepMemberError", "load_member_json",
           "MAX_MEMBER_TILT_DEG"]

#: A ceiling member steeper than this (deg from horizontal) has no underside face to pass under or detect on.
MAX_MEMBER_TILT_DEG = 80.0


class MemberFileError(ScrewsightError):
    """A member file or ``member`` object is unreadable or malformed."""


class NoMemberError(ScrewsightError):
    """A result file says no member was located (``status`` other than ``ok``)."""


class SteepMemberError(ScrewsightError):
    """The member line is too close to vertical to have an underside face."""


@dataclass
class MemberEstimate:
    """A member's 3D line.

    Attributes
    ----------
    point : ndarray, shape (3,)
        A point on the centre line of the underside face, ``base``, metres.
    direction : ndarray, shape (3,)
        Unit direction along the member, ``base``.
    width_m : float
        Width of the underside face, metres.
    """

    point: np.ndarray
    direction: np.ndarray
    width_m: float

    def R_base_member(self) -> np.ndarray:
        """The member's axes in ``base``: columns x (along), y (across), z (face normal, up).

        z is the unit vector perpendicular to the member closest to base +z: the
        underside face of a ceiling member faces the floor, so -z points from the
        face toward the camera. y = z x x completes a right-handed frame.

        Returns
        -------
        ndarray, shape (3, 3)

        Raises
        ------
        SteepMemberError
            The direction is within ``90 - MAX_MEMBER_TILT_DEG`` deg of vertical.
        """
        x = np.asarray(self.direction, dtype=float)
        z = np.array([0.0, 0.0, 1.0]) - x * x[2]
        norm = float(np.linalg.norm(z))
        if norm < math.cos(math.radians(MAX_MEMBER_TILT_DEG)):
            raise SteepMemberError(
                f"member direction {np.round(x, 3).tolist()} is within {90 - MAX_MEMBER_TILT_DEG:g} deg of "
                "vertical: no underside face")
        z = z / norm
        return np.column_stack([x, np.cross(z, x), z])

    def to_json(self) -> dict[str, Any]:
        """The spec's ``member`` object: ``{"point", "direction", "width"}``."""
        return {"point": [float(x) for x in self.point], "direction": [float(x) for x in self.direction],
                "width": float(self.width_m)}

    @classmethod
    def from_json(cls, d: Any, where: str = "member") -> MemberEstimate:
        """From the spec's ``member`` object (``width`` or ``width_m``); the direction is normalised.

        Raises
        ------
        MemberFileError
            A missing or malformed field; the message names ``where`` and the field.
        """
        if not isinstance(d, dict):
            raise MemberFileError(f"{where}: expected an object with point, direction, width")
        vals = {}
        for key in ("point", "direction"):
            if key not in d:
                raise MemberFileError(f"{where}: missing field '{key}'")
            try:
                a = np.asarray(d[key], dtype=float)
            except (TypeError, ValueError):
                raise MemberFileError(f"{where}.{key}: not a list of 3 numbers") from None
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise MemberFileError(f"{where}.{key}: expected 3 finite numbers, got {d[key]!r}")
            vals[key] = a
        norm = float(np.linalg.norm(vals["direction"]))
        if norm < 1e-9:
            raise MemberFileError(f"{where}.direction: zero vector")
        width = d.get("width", d.get("width_m"))
        if width is None:
            raise MemberFileError(f"{where}: missing field 'width'")
        try:
            width = float(width)
        except (TypeError, ValueError):
            raise MemberFileError(f"{where}.width: not a number: {width!r}") from None
        if not math.isfinite(width) or width <= 0:
            raise MemberFileError(f"{where}.width: must be > 0 m (a member's face), got {width}")
        return cls(vals["point"], vals["direction"] / norm, width)

    @classmethod
    def from_any(cls, member: Any) -> MemberEstimate:
        """A normalised copy of anything member-like.

        Accepts an object or dict with ``point``, ``direction`` and ``width_m``
        (or ``width``), or a ground-truth member with ``start``, ``end`` and
        ``width`` (then ``point`` is the middle of the centre line).
        """
        if isinstance(member, dict):
            if "point" in member:
                return cls.from_json(member)
            get = member.get
        else:
            def get(key: str, default: Any = None) -> Any:
                return getattr(member, key, default)
        width = get("width_m")
        if width is None:
            width = get("width")
        if get("point") is not None:
            p = np.asarray(get("point"), dtype=float).reshape(3)
            d = np.asarray(get("direction"), dtype=float).reshape(3)
        else:
            a = np.asarray(get("start"), dtype=float).reshape(3)
            b = np.asarray(get("end"), dtype=float).reshape(3)
            p, d = 0.5 * (a + b), b - a
        return cls.from_json({"point": p.tolist(), "direction": d.tolist(), "width": width},
                             where=type(member).__name__)


def load_member_json(path: str | Path) -> MemberEstimate:
    """Read the member of a ``screwsight locate`` result file (or a bare ``member`` object).

    Raises
    ------
    MemberFileError
        Missing or unreadable file, bad JSON, a missing or bad field (the message names the file).
    NoMemberError
        The file is a result whose ``status`` is not ``ok``.
    """
    path = Path(path)
    doc = read_json(path, MemberFileError)
    if isinstance(doc, dict) and "member" in doc:
        if doc.get("status", "ok") != "ok" or doc["member"] is None:
            raise NoMemberError(f"{path}: status {doc.get('status')!r}: no member was located")
        return MemberEstimate.from_json(doc["member"], where=f"{path}: member")
    return MemberEstimate.from_json(doc, where=str(path))
