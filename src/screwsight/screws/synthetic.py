"""Synthetic stereo images of screws under one member, for tests and benchmarks.

A small ray caster, independent of the simulator: every raw pixel's viewing
ray (through the lens distortion) is intersected with the screw-head plane and
the member's face plane. Heads are bright discs with a dark cross (or dark
phosphate discs), the face is a textured galvanised strip, the void around it
is dark. Edges are anti-aliased by the pixel footprint. It exists so that the
detector's tests and benchmark run in milliseconds and with exactly known
ground truth; accuracy figures are measured on the simulator, not here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..member import MemberEstimate
from ..transforms import invert_transform, transform_points
from .strip import BOARD_THICKNESS_M

__all__ = ["SyntheticScrew", "render_member_view", "screw_positions_along", "project_base"]


@dataclass(frozen=True)
class SyntheticScrew:
    """A screw head: ``position`` (3,) = centre of its visible face in ``base``."""

    position: np.ndarray
    head_diameter: float = 0.008
    cross_angle_rad: float = 0.0
    dark: bool = False


def screw_positions_along(member: object, s_values: np.ndarray, t_m: float = 0.0,
                          board_thickness_m: float = BOARD_THICKNESS_M) -> np.ndarray:
    """Head-face centres (N, 3) in ``base`` at along-member offsets ``s_values`` (m)."""
    m = MemberEstimate.from_any(member)
    R = m.R_base_member()
    s = np.asarray(s_values, dtype=float).reshape(-1)
    return m.point - board_thickness_m * R[:, 2] + s[:, None] * R[:, 0] + t_m * R[:, 1]


_RAY_CACHE: dict[int, tuple[object, np.ndarray]] = {}


def _rays(camera: object) -> np.ndarray:
    key = id(camera)
    hit = _RAY_CACHE.get(key)
    if hit is not None and hit[0] is camera:
        return hit[1]
    w, h = camera.width, camera.height
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = camera.backproject(np.column_stack([uu.ravel(), vv.ravel()]), distorted=True)
    _RAY_CACHE[key] = (camera, rays)
    return rays


def render_member_view(
    camera: object,
    T_base_camera: np.ndarray,
    member: object,
    screws: list[SyntheticScrew],
    *,
    face_level: float = 150.0,
    void_level: float = 25.0,
    head_level: float = 235.0,
    recess_level: float = 110.0,
    noise_sigma: float = 3.0,
    seed: int = 0,
) -> np.ndarray:
    """Render the raw (distorted) grayscale image, uint8 (H, W).

    Parameters
    ----------
    camera : PinholeCamera
        Camera model (``width``, ``height``, ``backproject``).
    T_base_camera : ndarray, shape (4, 4)
        Camera optical frame in ``base``.
    member : member-like
        The member (its face at ``member.point``'s height).
    screws : list of SyntheticScrew
        Heads to draw, each face-on on the plane through its ``position``
        parallel to the member face (normally the board thickness below it;
        a head placed elsewhere tests the stereo check).
    face_level, void_level, head_level, recess_level : float
        Grey levels of the face, the void beyond it, heads and recesses.
    noise_sigma : float
        Gaussian sensor noise, grey levels.
    """
    m = MemberEstimate.from_any(member)
    R = m.R_base_member()
    T = np.asarray(T_base_camera, dtype=float)
    rays_cam = _rays(camera)
    d = rays_cam @ T[:3, :3].T  # ray directions in base
    c = T[:3, 3]
    rng = np.random.default_rng(seed)
    w, h = camera.width, camera.height

    def hit(height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        o = m.point + height * R[:, 2]
        denom = d @ R[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = ((o - c) @ R[:, 2]) / denom
        p = c + lam[:, None] * d
        return (p - o) @ R[:, 0], (p - o) @ R[:, 1], lam

    # Pixel footprint on the face (m per px), for anti-aliasing.
    s_f, t_f, lam_f = hit(0.0)
    foot = np.abs(lam_f) / camera.fx
    # Face texture: grain streaks along the member plus zinc spangle.
    streak = np.sin(2 * np.pi * t_f / 0.0031) * 6.0 + np.sin(2 * np.pi * (s_f / 0.037 + t_f / 0.011)) * 4.0
    inside_face = np.clip((m.width_m / 2 - np.abs(t_f)) / foot + 0.5, 0.0, 1.0)
    img = void_level + inside_face * (face_level - void_level + streak)
    img = np.where(lam_f > 0, img, void_level)

    planes: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for sc in screws:
        # Each head on its own plane: its face's height relative to the member face.
        ps = np.asarray(sc.position, dtype=float) - m.point
        hgt = round(float(ps @ R[:, 2]), 9)
        if hgt not in planes:
            planes[hgt] = hit(hgt)
        s_h, t_h, lam_h = planes[hgt]
        foot_h = np.abs(lam_h) / camera.fx
        ds, dt = s_h - ps @ R[:, 0], t_h - ps @ R[:, 1]
        r = np.hypot(ds, dt)
        radius = sc.head_diameter / 2
        near = r < radius + 3 * foot_h
        if not near.any():
            continue
        cov = np.clip((radius - r[near]) / foot_h[near] + 0.5, 0.0, 1.0)
        ca, sa = np.cos(sc.cross_angle_rad), np.sin(sc.cross_angle_rad)
        xr = ca * ds[near] + sa * dt[near]
        yr = -sa * ds[near] + ca * dt[near]
        half_len, half_w = 0.7 * radius, 0.08 * sc.head_diameter
        fp = foot_h[near]
        arm1 = np.clip((half_len - np.abs(xr)) / fp + 0.5, 0, 1) * np.clip((half_w - np.abs(yr)) / fp + 0.5, 0, 1)
        arm2 = np.clip((half_len - np.abs(yr)) / fp + 0.5, 0, 1) * np.clip((half_w - np.abs(xr)) / fp + 0.5, 0, 1)
        cross = np.clip(arm1 + arm2, 0, 1)
        if sc.dark:
            head = 45.0 - 15.0 * cross
        else:
            head = head_level + (recess_level - head_level) * cross
        img[near] = img[near] * (1 - cov) + head * cov
    img = img + rng.normal(0.0, noise_sigma, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8).reshape(h, w)


def project_base(camera: object, T_base_camera: np.ndarray, p_base: np.ndarray) -> np.ndarray:
    """Raw pixels (N, 2) of base points (helper for tests)."""
    return camera.project(transform_points(invert_transform(T_base_camera), np.asarray(p_base, float).reshape(-1, 3)))
