"""Scene generator: a Japanese LGS ceiling after the boards were cut away.

Geometry (all in the *ceiling frame* C, then placed in ``base`` by
``Scene.T_base_ceiling``; C has z up and the joists along C-x):

- ceiling joists (nobuchi, CS-19): C-channels 25 mm wide, 19 mm deep, 0.5 mm
  sheet, lips up; the flat web is the face seen from below, at C-z = 0. The
  web is built from five strips: a flat centre, two strips rolled up by 2 deg
  and two bend strips at 25 deg, so the specular highlights run along the
  member as on real rolled sheet. Double joists (CW-19) are 50 mm wide. Spaced
  ``joist_spacing_m`` (303 mm; 364 and 455 are the other Japanese modules);
- carrying channels (nobuchi-uke, C-38x12) across the joists, on top of them,
  about every 900 mm, web vertical;
- 9 mm (W3/8) hanger bolts from the carrying channels up to the concrete slab
  300-800 mm above the joist face;
- the screws the boards left: Phillips heads of 7-8.5 mm whose visible face is
  the board thickness (9.5 mm) below the joist face with the shank exposed,
  the cross recess at a random rotation, about every 110 mm along each joist
  (about 30 per square metre), with jitter, some missing, a few tilted, zinc
  (bright) or phosphate (dark). On a double joist (a board joint) each board
  edge has its own row, 12.5 mm either side of the centre line;
- distractors: leftover board strips still screwed under a joist (their
  screws' heads sit flush with the strip's face), a spiral duct and a cable
  tray in the void, a sprinkler pipe with a drop through the ceiling plane,
  ink marker lines on the joists and the slab, dust (in the steel texture).

The camera rig is a mocap body ``camera_rig`` whose frame *is* the left
camera's optical frame (z forward, x right, y down); it carries the two
MuJoCo cameras ``left`` and ``right`` (rotated 180 deg about x, since a MuJoCo
camera looks along its -z with y up) and the LED spotlight ``led``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ScrewsightError
from ..groundtruth import GroundTruth, Member, Screw
from ..transforms import make_transform, rotation_about, transform_points
from . import materials
from ._mesh import MeshBuilder

__all__ = [
    "Scene",
    "SceneError",
    "generate_scene",
    "parse_seed",
    "BOARD_THICKNESS_M",
    "JOIST_WIDTH_M",
    "JOIST_DEPTH_M",
    "DOUBLE_JOIST_WIDTH_M",
    "JOIST_SPACINGS_M",
]

#: Thickness of the gypsum boards that were screwed on: the screw head's
#: visible face sits this far below the joist face.
BOARD_THICKNESS_M = 0.0095
JOIST_WIDTH_M = 0.025
DOUBLE_JOIST_WIDTH_M = 0.050
JOIST_DEPTH_M = 0.019
SHEET_M = 0.0008  # sheet thickness as modelled (real 0.5 mm; thicker for the depth buffer)
CARRYING_WIDTH_M = 0.012
CARRYING_DEPTH_M = 0.038
HANGER_BOLT_DIAMETER_M = 0.009
#: The Japanese modules: shaku (303 mm), 364 mm, 455 mm.
JOIST_SPACINGS_M = (0.303, 0.364, 0.455)
SCREW_PITCH_M = 0.110


class SceneError(ScrewsightError):
    """Bad scene parameters (seed, spacing, size)."""


@dataclass
class Scene:
    """A generated ceiling: MJCF, its in-memory assets and the ground truth.

    Attributes
    ----------
    mjcf : str
        The MuJoCo model (lights of every preset included; :class:`World`
        switches them).
    assets : dict of str to bytes
        Texture PNGs the MJCF names; pass to ``MjModel.from_xml_string``.
    ground_truth : GroundTruth
        Screws and members in ``base`` (recording.md conventions).
    seed : int or str
        What the scene was generated from (``"default"`` or an int).
    T_base_ceiling : ndarray, shape (4, 4)
        Ceiling frame C (joists along C-x, joist face at C-z = 0) in ``base``.
    face_z_m : float
        Height of the joist faces in ``base``, metres.
    slab_gap_m : float
        Joist face to slab soffit, metres.
    params : dict
        Everything else the generator chose (spacing, extent, counts).
    canvas : (int, int)
        Offscreen buffer size ``(width, height)`` the MJCF declares.
    """

    mjcf: str
    assets: dict[str, bytes]
    ground_truth: GroundTruth
    seed: int | str
    T_base_ceiling: np.ndarray
    face_z_m: float
    slab_gap_m: float
    params: dict[str, Any] = field(default_factory=dict)

    def compile(self):  # -> mujoco.MjModel
        """Compile the MJCF with its assets (imports mujoco)."""
        import mujoco

        return mujoco.MjModel.from_xml_string(self.mjcf, dict(self.assets))

    def joists(self) -> list[Member]:
        """The members screws are driven into (joists and double joists)."""
        return [m for m in self.ground_truth.members if m.kind in ("joist", "double_joist")]

    def central_member(self) -> Member:
        """The joist whose centre line passes closest to the ceiling's centre."""
        c = self.T_base_ceiling[:3, 3]
        return min(self.joists(), key=lambda m: float(m.distance_to_line(c)))


def parse_seed(seed: int | str) -> int | str:
    """Validate a scene seed: ``"default"`` or a non-negative integer (or its decimal string).

    Raises
    ------
    SceneError
    """
    if isinstance(seed, (bool, np.bool_)):
        raise SceneError(f"scene seed {seed!r}: expected 'default' or a non-negative integer")
    if isinstance(seed, (int, np.integer)):
        if seed < 0:
            raise SceneError(f"scene seed {seed}: must be non-negative")
        return int(seed)
    if isinstance(seed, str):
        s = seed.strip()
        if s == "default":
            return "default"
        if s.isdigit():
            return int(s)
    raise SceneError(f"scene seed {seed!r}: expected 'default' or a non-negative integer")


# --------------------------------------------------------------------------
# MJCF helpers
def _f(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.ravel(v))


def _quat(R: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


class _Geoms:
    """Collects primitive ``<geom>`` lines and per-material merged meshes, in the ceiling frame."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.meshes: dict[str, MeshBuilder] = {}

    def mesh(self, material: str) -> MeshBuilder:
        if material not in self.meshes:
            self.meshes[material] = MeshBuilder(materials.MATERIALS[material][4])
        return self.meshes[material]

    def cyl(self, p0, p1, radius: float, mat: str, name: str | None = None) -> None:
        n = f' name="{name}"' if name else ""
        self.lines.append(
            f'<geom{n} type="cylinder" fromto="{_f(np.r_[p0, p1])}" size="{radius:.6g}" material="{mat}"/>'
        )

    def box(self, pos, half, mat: str, R: np.ndarray | None = None) -> None:
        q = "" if R is None else f' quat="{_f(_quat(R))}"'
        self.lines.append(f'<geom type="box" pos="{_f(pos)}" size="{_f(half)}" material="{mat}"{q}/>')


#: Tessellation of the member faces: the LED's highlight needs vertices about
#: every centimetre at a 300 mm pass.
_CELL_M = 0.02


def _c_profile(g: _Geoms, x0: float, x1: float, y: float, width: float) -> None:
    """A joist's C-channel (web down at z = 0, flanges up, lips inward) from x0 to x1 at y."""
    t = SHEET_M
    L2 = (x1 - x0) / 2
    xc = (x0 + x1) / 2
    bend, roll = 0.002, 0.004
    centre = width - 2 * (bend + roll)
    face = g.mesh("galv")
    side = g.mesh("galv_side")
    face.box([xc, y, t / 2], [L2, centre / 2, t / 2], faces="-z", cell_m=_CELL_M)
    for sgn in (-1.0, 1.0):
        # Rolled strip, then the bend: each raised so its inner edge meets the previous one.
        z_in = 0.0
        off = centre / 2
        for w_s, ang in ((roll, 2.0), (bend, 25.0)):
            a = math.radians(ang)
            yc = y + sgn * (off + w_s / 2 * math.cos(a))
            zc = z_in + w_s / 2 * math.sin(a) + t / 2
            face.box([xc, yc, zc], [L2, w_s / 2, t / 2], rotation_about([1, 0, 0], sgn * a), faces="-z",
                     cell_m=_CELL_M)
            z_in += w_s * math.sin(a)
            off += w_s * math.cos(a)
        # Flange (outer face and bottom edge seen obliquely from below) and lip.
        yf = y + sgn * (width / 2 - t / 2)
        side.box([xc, yf, JOIST_DEPTH_M / 2 + 0.001], [L2, t / 2, JOIST_DEPTH_M / 2 - 0.001],
                 faces="+y" if sgn > 0 else "-y", cell_m=2 * _CELL_M)
        lip = 0.006
        side.box([xc, y + sgn * (width / 2 - lip / 2), JOIST_DEPTH_M - t / 2], [L2, lip / 2, t / 2],
                 faces="-z +z", cell_m=0.5)


def _carrying(g: _Geoms, x: float, y0: float, y1: float, z0: float) -> None:
    """C-38x12 carrying channel along y at x, resting on z0, web vertical, open to +x."""
    t = 0.0012
    yc, L2 = (y0 + y1) / 2, (y1 - y0) / 2
    m = g.mesh("galv")
    m.box([x - CARRYING_WIDTH_M / 2 + t / 2, yc, z0 + CARRYING_DEPTH_M / 2], [t / 2, L2, CARRYING_DEPTH_M / 2],
          faces="+x -x", cell_m=2 * _CELL_M)
    for zf in (z0 + t / 2, z0 + CARRYING_DEPTH_M - t / 2):
        m.box([x, yc, zf], [CARRYING_WIDTH_M / 2, L2, t / 2], faces="-z", cell_m=2 * _CELL_M)


def _screw_geoms(g: _Geoms, T_c_s: np.ndarray, head_d: float, finish: str, recess_rad: float,
                 shank_len: float) -> None:
    """A screw in its frame S: origin at the head's visible face centre, S-z up the shank."""

    def P(p):
        return transform_points(T_c_s, np.asarray(p, float))

    R = T_c_s[:3, :3]
    r = head_d / 2
    m = g.mesh(finish)
    # Head (its flat visible face is the cap at S-z = 0), then the exposed
    # shank up into the joist. The head's conical underside is hidden behind
    # the head from below and not modelled.
    m.cylinder(P([0, 0, 0]), P([0, 0, 0.0012]), r, sides=14, caps="p0")
    m.cylinder(P([0, 0, 0.0012]), P([0, 0, shank_len + 0.002]), 0.0018, sides=6, caps="")
    # Cross recess: two dark bars, their bottom 0.05 mm proud of the face so
    # they win the depth test; about 65 % of the head across, 1.2 mm wide.
    rec = g.mesh("recess")
    for k in range(2):
        Rk = R @ rotation_about([0, 0, 1], recess_rad + k * math.pi / 2)
        rec.box(P([0, 0, 0.00015]), [0.65 * r, 0.0006, 0.0002], Rk, faces="-z", cell_m=1.0)


# --------------------------------------------------------------------------
def generate_scene(
    seed: int | str = "default",
    joist_spacing_m: float = 0.303,
    face_height_m: float = 1.5,
    n_joists: int = 9,
    length_m: float = 3.0,
    slab_gap_m: float | None = None,
    canvas: tuple[int, int] = (832, 624),
) -> Scene:
    """Generate a ceiling from a seed.

    Parameters
    ----------
    seed : "default" or int
        ``"default"``: the fixed demo scene (no yaw, a plain single joist, id
        5, along base x through the origin, slab 500 mm above). An int: a
        random scene (yaw within +-30 deg, offsets within +-0.1 m, slab gap in
        0.3-0.8 m, random double joists and distractors).
    joist_spacing_m : float
        Joist pitch, metres (0.303, 0.364 or 0.455 in Japan; 0.2-0.6 accepted).
    face_height_m : float
        Height of the joist faces above the robot base, metres.
    n_joists : int
        Number of joists (3-25).
    length_m : float
        Length of the joists (extent of the ceiling along them), metres.
    slab_gap_m : float, optional
        Joist face to slab, metres; random in 0.3-0.8 (0.5 for ``default``).
    canvas : (int, int)
        Offscreen render buffer the model declares; ``World`` enlarges it
        to what its pinhole canvas needs (840x640 px per eye for the
        Bumblebee2 rig, both eyes side by side).

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        A bad seed or parameter (one line naming it).
    """
    seed = parse_seed(seed)
    if not (0.2 <= float(joist_spacing_m) <= 0.6):
        raise SceneError(f"joist_spacing_m {joist_spacing_m!r}: expected 0.2-0.6 m (0.303, 0.364, 0.455)")
    if not (3 <= int(n_joists) <= 25):
        raise SceneError(f"n_joists {n_joists!r}: expected 3-25")
    if not (0.5 <= float(length_m) <= 10.0):
        raise SceneError(f"length_m {length_m!r}: expected 0.5-10 m")
    default = seed == "default"
    rng = np.random.default_rng(7 if default else [int(seed), 303])
    spacing = float(joist_spacing_m)
    n = int(n_joists)
    L = float(length_m)
    if default:
        yaw, off = 0.0, np.zeros(2)
        gap = 0.5 if slab_gap_m is None else float(slab_gap_m)
    else:
        yaw = float(rng.uniform(-math.radians(30), math.radians(30)))
        off = rng.uniform(-0.1, 0.1, 2)
        gap = float(rng.uniform(0.3, 0.8)) if slab_gap_m is None else float(slab_gap_m)
    if not (0.1 <= gap <= 3.0):
        raise SceneError(f"slab_gap_m {gap!r}: expected 0.1-3 m")
    T_base_ceiling = make_transform(rotation_about([0, 0, 1], yaw), [off[0], off[1], float(face_height_m)])

    g = _Geoms()
    members: list[Member] = []
    screws: list[Screw] = []
    x0, x1 = -L / 2, L / 2
    ys = (np.arange(n) - (n - 1) / 2) * spacing
    centre_idx = int(np.argmin(np.abs(ys)))
    # Double joists (board joints): the default scene has one two joists off
    # the centre; random scenes have 0-2 anywhere but the central joist.
    if default:
        doubles = {centre_idx - 2} if n >= 5 else set()
    else:
        cand = [i for i in range(n) if i != centre_idx]
        doubles = set(rng.choice(cand, size=min(len(cand), int(rng.integers(0, 3))), replace=False).tolist())

    def to_base(p):
        return transform_points(T_base_ceiling, np.asarray(p, float))

    # Leftover board strips under joists: (joist index, x from, x to, width).
    strips = []
    n_strips = 2 if default else int(rng.integers(0, 4))
    for _ in range(n_strips):
        j = int(rng.integers(0, n))
        if default and abs(j - centre_idx) < 2:
            j = (centre_idx + 3) % n
        a = float(rng.uniform(x0 + 0.1, x1 - 0.6))
        strips.append((j, a, a + float(rng.uniform(0.15, 0.5)), float(rng.uniform(0.05, 0.12))))

    screw_id = 1
    n_zinc = n_phos = n_tilted = n_missing = 0
    for j, y in enumerate(ys):
        width = DOUBLE_JOIST_WIDTH_M if j in doubles else JOIST_WIDTH_M
        mid = j + 1
        _c_profile(g, x0, x1, y, width)
        members.append(Member(mid, "double_joist" if j in doubles else "joist",
                              to_base([x0, y, 0.0]), to_base([x1, y, 0.0]), width, JOIST_DEPTH_M))
        rows = [y - 0.0125, y + 0.0125] if j in doubles else [y]
        # A joist's screws are all one finish most of the time (one box of screws per board).
        p_zinc = 0.8
        for r_i, yr in enumerate(rows):
            phase = float(rng.uniform(0.02, SCREW_PITCH_M)) + r_i * SCREW_PITCH_M / 2
            xs = np.arange(x0 + phase, x1 - 0.02, SCREW_PITCH_M)
            for xs_k in xs:
                if rng.random() < 0.07:  # pulled out with the board
                    n_missing += 1
                    continue
                xk = float(xs_k + rng.normal(0, 0.006))
                yk = float(yr + np.clip(rng.normal(0, 0.0012), -0.003, 0.003))
                if xk < x0 + 0.01 or xk > x1 - 0.01:
                    continue
                d = float(np.clip(rng.normal(0.008, 0.0003), 0.007, 0.0085))
                finish = "zinc" if rng.random() < p_zinc else "phosphate"
                n_zinc += finish == "zinc"
                n_phos += finish == "phosphate"
                # Axis out of the head (down); a few driven crooked.
                R_s = np.eye(3)
                if rng.random() < 0.05:
                    n_tilted += 1
                    az = float(rng.uniform(0, 2 * math.pi))
                    R_s = rotation_about([math.cos(az), math.sin(az), 0.0], math.radians(float(rng.uniform(4, 12))))
                up = R_s @ np.array([0.0, 0.0, 1.0])  # S-z, up the shank
                entry = np.array([xk, yk, 0.0])
                # Head face: the exposed shank is the board thickness long.
                face = entry - up * (BOARD_THICKNESS_M / up[2])
                T_c_s = make_transform(R_s, face)
                _screw_geoms(g, T_c_s, d, finish, float(rng.uniform(0, math.pi / 2)), BOARD_THICKNESS_M / up[2])
                screws.append(Screw(screw_id, to_base(face), d, mid,
                                    T_base_ceiling[:3, :3] @ (-up), finish, True))
                screw_id += 1

    # Board strips: gypsum, flush with the screw heads (0.1 mm above them so
    # the heads are not coplanar with the strip face).
    for j, a, b, w in strips:
        t_b = BOARD_THICKNESS_M - 0.0001
        g.mesh("gypsum").box([(a + b) / 2, ys[j], -t_b / 2], [(b - a) / 2, w / 2, t_b / 2],
                             faces="-z +x -x +y -y", cell_m=_CELL_M)

    # Carrying channels on top of the joists, ~900 mm apart, and hanger bolts.
    n_carry = max(2, int(round(L / 0.9)))
    xc_all = (np.arange(n_carry) - (n_carry - 1) / 2) * (L / n_carry)
    y_lo, y_hi = ys[0] - spacing / 2, ys[-1] + spacing / 2
    z_top = JOIST_DEPTH_M
    for k, xc in enumerate(xc_all):
        xc = float(xc + (0 if default else rng.normal(0, 0.03)))
        _carrying(g, xc, y_lo, y_hi, z_top)
        mid = n + 1 + k
        members.append(Member(mid, "carrying", to_base([xc, y_lo, z_top]), to_base([xc, y_hi, z_top]),
                              CARRYING_WIDTH_M, CARRYING_DEPTH_M))
        for yb in np.arange(y_lo + 0.45, y_hi, 0.9):
            yb = float(yb + spacing / 2)  # between joists
            g.cyl([xc - CARRYING_WIDTH_M / 2 - 0.0045, yb, z_top], [xc - CARRYING_WIDTH_M / 2 - 0.0045, yb, gap],
                  HANGER_BOLT_DIAMETER_M / 2, "bolt")

    # Slab.
    half = [L / 2 + 2.0, (y_hi - y_lo) / 2 + 2.0, 0.075]
    g.mesh("concrete").box([0, 0, gap + 0.075], half, faces="-z", cell_m=0.1)

    # Distractors in the void: spiral duct, cable tray, sprinkler with a drop.
    ang = float(rng.uniform(-0.6, 0.6)) if not default else 0.35
    Rd = rotation_about([0, 0, 1], ang)
    dr = 0.125 if default else float(rng.uniform(0.075, 0.15))
    zd = min(gap - dr - 0.02, z_top + CARRYING_DEPTH_M + dr + 0.05)
    if zd > z_top + CARRYING_DEPTH_M + dr:
        yd = float(rng.uniform(y_lo, y_hi)) if not default else ys[-2] + 0.1
        p0 = Rd @ np.array([-L / 2 - 1, 0, 0]) + [0, yd, zd]
        p1 = Rd @ np.array([L / 2 + 1, 0, 0]) + [0, yd, zd]
        g.cyl(p0, p1, dr, "duct")
    # Cable tray: two rails and rungs along x, hung under the slab.
    yt = float(rng.uniform(y_lo, y_hi)) if not default else ys[1] - 0.05
    zt = gap - 0.12
    if zt > z_top + CARRYING_DEPTH_M + 0.03:
        for s in (-0.15, 0.15):
            g.box([0, yt + s, zt], [L / 2 + 1, 0.001, 0.03], "duct")
        for xr in np.arange(-L / 2 - 1, L / 2 + 1, 0.3):
            g.box([xr, yt, zt - 0.028], [0.01, 0.15, 0.002], "duct")
        for kc in range(4):
            g.cyl([-L / 2 - 1, yt - 0.1 + 0.06 * kc, zt - 0.02], [L / 2 + 1, yt - 0.1 + 0.06 * kc, zt - 0.02], 0.008, "cable")
    # Sprinkler: a red pipe along y above the channels, a drop between two
    # joists that reaches 60 mm below the joist face, a brass head.
    xs_p = float(rng.uniform(x0 + 0.3, x1 - 0.3)) if not default else 0.62
    zp = min(gap - 0.05, z_top + CARRYING_DEPTH_M + 0.06)
    g.cyl([xs_p, y_lo - 1, zp], [xs_p, y_hi + 1, zp], 0.0165, "red_paint")
    yp = float(ys[centre_idx] + spacing / 2) if default else float(ys[int(rng.integers(0, n - 1))] + spacing / 2)
    g.cyl([xs_p, yp, zp], [xs_p, yp, -0.045], 0.0125, "red_paint")
    g.cyl([xs_p, yp, -0.045], [xs_p, yp, -0.06], 0.011, "brass")
    # Ink marker lines: a snapped line across the joists at each board joint
    # (910 mm boards) and a few short marks along the faces.
    for xl in np.arange(x0 + 0.305, x1, 0.91):
        xl = float(xl + (0 if default else rng.normal(0, 0.02)))
        for j, y in enumerate(ys):
            w = DOUBLE_JOIST_WIDTH_M if j in doubles else JOIST_WIDTH_M
            g.mesh("ink").box([xl, y, -0.00003], [0.0006, w / 2, 0.00003], faces="-z", cell_m=1.0)
    for _ in range(3 if default else int(rng.integers(2, 7))):
        j = int(rng.integers(0, n))
        xm = float(rng.uniform(x0 + 0.1, x1 - 0.2))
        g.mesh("ink").box([xm + 0.04, ys[j] + 0.008, -0.00003], [0.04, 0.0007, 0.00003], faces="-z", cell_m=1.0)
    for _ in range(4):
        p = rng.uniform([-L / 2, y_lo], [L / 2, y_hi])
        g.mesh("ink").box([p[0], p[1], gap - 0.00005], [0.8, 0.001, 0.00005],
                          rotation_about([0, 0, 1], float(rng.uniform(0, math.pi))), faces="-z", cell_m=0.2)

    params = dict(
        joist_spacing_m=spacing, n_joists=n, length_m=L, slab_gap_m=gap, face_height_m=float(face_height_m),
        yaw_rad=yaw, offset_m=off.tolist(), double_joists=sorted(int(j) + 1 for j in doubles),
        board_strips=[dict(member_id=j + 1, x_from=a, x_to=b, width=w) for j, a, b, w in strips],
        n_screws=len(screws), n_zinc=n_zinc, n_phosphate=n_phos, n_tilted=n_tilted, n_missing=n_missing,
        canvas=list(canvas),
    )
    gt = GroundTruth(screws, members, dict(generator="screwsight.sim", seed=seed, **params))
    mjcf = _mjcf(g, T_base_ceiling, canvas, gap)
    return Scene(mjcf, materials.texture_assets(), gt, seed, T_base_ceiling, float(face_height_m), gap, params)


def _mjcf(g: _Geoms, T_base_ceiling: np.ndarray, canvas: tuple[int, int], gap: float) -> str:
    from .lighting import lights_xml, rig_lights_xml

    pos = T_base_ceiling[:3, 3]
    q = _quat(T_base_ceiling[:3, :3])
    # The rig body = left optical frame. MuJoCo cameras look along -z with y
    # up: the optical frame rotated 180 deg about x, quat (0, 1, 0, 0).
    mesh_assets = "\n    ".join(mb.mjcf(f"mesh_{mat}") for mat, mb in g.meshes.items() if len(mb))
    mesh_geoms = [f'<geom type="mesh" mesh="mesh_{mat}" material="{mat}"/>' for mat, mb in g.meshes.items() if len(mb)]
    geoms = "\n      ".join(mesh_geoms + g.lines)
    return f"""<mujoco model="lgs_ceiling">
  <compiler angle="radian"/>
  <default><geom contype="0" conaffinity="0" group="0"/></default>
  <statistic extent="4" center="{_f(pos)}"/>
  <visual>
    <global offwidth="{canvas[0]}" offheight="{canvas[1]}" fovy="45"/>
    <quality shadowsize="1024" offsamples="0" numslices="12" numstacks="2" numquads="2"/>
    <map znear="0.005" zfar="5" shadowclip="0.5" shadowscale="0.6"/>
    <headlight ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <rgba haze="0 0 0 1" fog="0 0 0 1"/>
  </visual>
  <asset>
    {materials.material_xml()}
    {mesh_assets}
  </asset>
  <worldbody>
    {lights_xml(pos)}
    <body name="ceiling" pos="{_f(pos)}" quat="{_f(q)}">
      {geoms}
    </body>
    <body name="camera_rig" mocap="true" pos="{_f(pos - [0, 0, 1.0])}" quat="0 1 0 0">
      <camera name="left" pos="0 0 0" quat="0 1 0 0" fovy="45"/>
      <camera name="right" pos="0.12 0 0" quat="0 1 0 0" fovy="45"/>
      {rig_lights_xml()}
    </body>
  </worldbody>
</mujoco>
"""

