"""A tiny ray-cast stereo renderer for the LGS tests (no MuJoCo needed).

One member (a bright or dark strip of given width, its face at height
``z_face``), optional screw discs on it, under a textured slab 0.12 m above
the face. Every raw pixel of both cameras is back-projected through the rig's
distortion and intersected with the two planes, so the pair is exactly
consistent with the rig (what the locator's stereo must recover).
"""

from __future__ import annotations

import numpy as np

from screwsight.groundtruth import Member
from screwsight.transforms import invert_transform, look_at_rotation, make_transform


def camera_below(point: np.ndarray, distance: float = 1.0, tilt_deg: float = 0.0, yaw_deg: float = 0.0,
                 roll_axis: float = 0.0) -> np.ndarray:
    """T_base_camera looking up at ``point`` from ``distance``, tilted ``tilt_deg`` from vertical."""
    t, y = np.deg2rad(tilt_deg), np.deg2rad(yaw_deg)
    view = np.array([np.sin(t) * np.cos(roll_axis), np.sin(t) * np.sin(roll_axis), np.cos(t)])
    c = np.asarray(point, float) - distance * view
    R = look_at_rotation(view, np.array([np.cos(y), np.sin(y), 0.0]))
    return make_transform(R, c)


_RAYS: dict = {}


def _texture(seed: int = 1, n: int = 512) -> np.ndarray:
    import cv2

    rng = np.random.default_rng(seed)
    t = rng.random((n, n)).astype(np.float32)
    t = cv2.GaussianBlur(t, (0, 0), 2.0)
    t = (t - t.min()) / (t.max() - t.min())
    return t


def render_pair(rig, T_base_camera, members, z_face=2.0, face_level=200, slab_level=(40, 120), screws=(),
                screw_radius=0.004, noise=2.0, seed=0, ss=2, face_texture=0.0, face_shading=None,
                screw_levels=(250, 120)):
    """Raw (distorted) uint8 grey left and right images.

    members : list of (start (3,), end (3,), width) or (start, end, width, level), start/end the face's
        centre line, level its grey level (default ``face_level``).
    screws : list of (3,) centres of screw-head discs (level, at their own height).
    face_texture : float
        Amplitude (grey levels, +-) of a texture on the member faces (the
        galvanised spangle); 0 for a uniform face.
    face_shading : (float, float), optional
        Gain of the first member's face (and of the screw heads on it) at its
        start and at its end, linear in between (a lamp's falloff along the
        member); None for none.
    screw_levels : (float, float)
        Grey levels of a head's rim and of its recess (times the shading).
    """
    rng = np.random.default_rng(seed)
    tex = _texture(seed + 1)
    W, H = rig.size
    # ss x ss samples per pixel (box-filtered): edges land at subpixel places.
    o = (np.arange(ss) + 0.5) / ss - 0.5
    vv, uu = np.mgrid[0:H * ss, 0:W * ss]
    uv = np.column_stack([(uu.ravel() // ss) + o[uu.ravel() % ss], (vv.ravel() // ss) + o[vv.ravel() % ss]])
    out = []
    T_right_left = rig.T_right_left
    for side, cam, T_bc in (("left", rig.left, T_base_camera),
                            ("right", rig.right, T_base_camera @ invert_transform(T_right_left))):
        key = (id(rig), side, ss)
        if key not in _RAYS:  # the Newton undistortion of every sample is the slow part
            _RAYS[key] = cam.backproject(uv, distorted=True)
        rays = _RAYS[key]
        d = rays @ T_bc[:3, :3].T
        c = T_bc[:3, 3]
        img = np.zeros(len(uv))
        # slab
        zs = z_face + 0.12
        ts = (zs - c[2]) / d[:, 2]
        P = c + ts[:, None] * d
        iu = (P[:, 0] * 400).astype(int) % tex.shape[1]
        iv = (P[:, 1] * 400).astype(int) % tex.shape[0]
        img[:] = slab_level[0] + (slab_level[1] - slab_level[0]) * tex[iv, iu]
        depth = ts
        gain = None
        for k, (s, e, w, *lev) in enumerate(members):
            s, e = np.asarray(s, float), np.asarray(e, float)
            level = lev[0] if lev else face_level
            zf = s[2]
            tf = (zf - c[2]) / d[:, 2]
            P = c + tf[:, None] * d
            ax = (e - s) / np.linalg.norm(e - s)
            lat = np.cross(np.array([0, 0, 1.0]), ax)
            rel = P - s
            a = rel @ ax
            l = rel @ lat
            hit = (np.abs(l) <= w / 2) & (a >= 0) & (a <= np.linalg.norm(e - s)) & (tf > 0) & (tf < depth)
            if face_texture > 0:
                ju = (P[hit, 0] * 400).astype(int) % tex.shape[1]
                jv = (P[hit, 1] * 400 + 97).astype(int) % tex.shape[0]
                img[hit] = level + face_texture * (2 * tex[jv, ju] - 1)
            else:
                img[hit] = level
            if k == 0 and face_shading is not None:
                L_m = np.linalg.norm(e - s)
                gain = lambda q, s=s, ax=ax, L_m=L_m: face_shading[0] + (face_shading[1] - face_shading[0]) * np.clip(
                    (q - s) @ ax / L_m, 0.0, 1.0)
                img[hit] *= gain(P[hit])
            depth = np.where(hit, tf, depth)
        for p in screws:
            p = np.asarray(p, float)
            tf = (p[2] - c[2]) / d[:, 2]
            P = c + tf[:, None] * d
            r = np.linalg.norm(P[:, :2] - p[:2], axis=1)
            hit = r <= screw_radius
            k_ = 1.0 if gain is None else gain(p[None])[0]
            img[hit] = screw_levels[0] * k_
            img[hit & (r < screw_radius * 0.5)] = screw_levels[1] * k_
        img = img.reshape(H, ss, W, ss).mean(axis=(1, 3))
        img = img + rng.normal(0, noise, img.shape)
        out.append(np.clip(img, 0, 255).astype(np.uint8))
    return out[0], out[1]


def member(start, end, width=0.025, mid=0):
    return Member(mid, "joist", np.asarray(start, float), np.asarray(end, float), width, 0.019)


def screwed_face_view(rig, z_face=2.0, **render_kw):
    """A member 1 m above an oblique camera, screw heads every 110 mm hanging 9.5 mm below its face.

    Returns ``(member, T_base_camera, left, right)``; ``render_kw`` go to :func:`render_pair`
    (face level 150 and seed 3 unless given).
    """
    m = member([-1.0, -0.3, z_face], [1.0, 0.5, z_face])
    d = (m.end - m.start) / np.linalg.norm(m.end - m.start)
    aim = m.start + np.linalg.norm(m.end - m.start) / 2 * d + np.array([0.003, 0.002, 0.0])
    T = camera_below(aim, 1.0, tilt_deg=6.0, yaw_deg=np.degrees(np.arctan2(d[1], d[0])) + 50.0, roll_axis=1.9)
    n = int(np.linalg.norm(m.end - m.start) / 0.11)
    screws = [m.start + (k + 0.5) / n * (m.end - m.start) - np.array([0.0, 0.0, 0.0095]) for k in range(n)]
    render_kw = {"seed": 3, "face_level": 150, **render_kw}
    L, R = render_pair(rig, T, [(m.start, m.end, 0.025)], z_face=z_face, screws=screws, **render_kw)
    return m, T, L, R


def assert_face_height_found(rig, member_gt, T, L, R) -> None:
    """The robust locator measures a screwed face (:func:`screwed_face_view`) at the FACE's height, not the heads'.

    Tolerance 1.5 mm in height: the face texture's disparity noise (about
    0.05 px, 1 mm at 1 m) plus margin; 3 mm aside.
    """
    from screwsight.lgs import locate_member, member_errors

    res = locate_member(L, R, rig, T, method="robust", horizontal=True)
    assert res.status == "ok", res.reason
    assert res.extras["depth_from"] == "face"
    e = member_errors(res.member, member_gt, T, horizontal=True)
    assert abs(e["height_m"]) < 0.0015, e
    assert e["lateral_m"] < 0.003
