"""The simulated world: a compiled scene, its lights, and the stereo camera on a mocap rig.

>>> from screwsight.sim.scene import generate_scene          # doctest: +SKIP
>>> from screwsight.sim.world import World
>>> with World(generate_scene("default"), lighting="morning") as world:
...     cap = world.capture(T_base_camera)
...     cap.left, cap.right, cap.depth_left, cap.visible_screw_ids
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from ..transforms import check_rigid, invert_transform, transform_points
from .lighting import LightingPreset, apply_preset, get_preset
from .scene import Scene
from .sensor import LensMap, SensorModel, ideal_canvas

__all__ = ["World", "Capture", "project_in_view"]

#: Rotation from the optical frame (z forward, y down) to MuJoCo's camera frame (-z forward, y up).
R_OPT_MJCAM = np.diag([1.0, -1.0, -1.0])


@dataclass
class Capture:
    """One stereo frame and its ground truth.

    Attributes
    ----------
    left, right : ndarray, uint8, shape (H, W, 3)
        Raw RGB images as the camera delivers them (distorted, noisy).
    depth_left : ndarray, float32, shape (H, W)
        Metric depth (z along the left optical axis, metres) of what each raw
        left pixel sees; ``inf`` where nothing is within the far plane.
    T_base_camera : ndarray, shape (4, 4)
        Pose of the left optical frame in ``base``.
    visible_screw_ids : ndarray, int, shape (N,)
        GT screws whose head face centre is in the left image, faces the
        camera and is not occluded (checked against the depth map).
    visible_screw_uv : ndarray, shape (N, 2)
        Their projections in the raw left image, px.
    index : int
        Capture counter of the world (seeds the noise).
    lighting : str
    ideal_left : ndarray or None
        The noiseless pinhole render on the canvas (``keep_ideal=True``).
    K_canvas : ndarray, shape (3, 3)
        Intrinsics of ``ideal_left``.
    """

    left: np.ndarray
    right: np.ndarray
    depth_left: np.ndarray
    T_base_camera: np.ndarray
    visible_screw_ids: np.ndarray
    visible_screw_uv: np.ndarray
    index: int
    lighting: str
    ideal_left: np.ndarray | None = None
    K_canvas: np.ndarray | None = field(default=None, repr=False)


class World:
    """A scene compiled into MuJoCo with one GL context kept for its life.

    Parameters
    ----------
    scene : Scene
    lighting : str or LightingPreset
        ``A``, ``B``, ``C``, ``morning``, ``afternoon``, ``night``.
    rig : StereoRig, optional
        Default :func:`screwsight.sim.camera.bumblebee2_rig`.
    shadows : bool
        Shadow maps for the light that casts hard shadows (the LED; daylight and
        lamps are extended sources and cast none, see ``lighting.py``).
    sensor : SensorModel, optional
    noise_seed : int
        Mixed with the scene seed, the preset and the capture counter: the same
        scene, preset, seed and sequence of captures give identical bytes.

    Notes
    -----
    Rendering goes to MuJoCo's offscreen framebuffer; RGB and depth are read
    with one ``mjr_readPixels``. ``MUJOCO_GL`` defaults to ``egl`` (headless).
    """

    def __init__(self, scene: Scene, lighting: str | LightingPreset = "morning", rig=None,
                 shadows: bool = True, sensor: SensorModel | None = None, noise_seed: int = 0) -> None:
        import mujoco

        from .camera import bumblebee2_rig

        self.scene = scene
        self.rig = rig if rig is not None else bumblebee2_rig()
        self.sensor = sensor if sensor is not None else SensorModel()
        self.shadows = bool(shadows)
        self.noise_seed = int(noise_seed)
        self._preset = get_preset(lighting)
        self.K_canvas, self.canvas_size = ideal_canvas([self.rig.left, self.rig.right])
        self._lens = (_lens_map(self.rig.left, self.K_canvas), _lens_map(self.rig.right, self.K_canvas))

        m = scene.compile()
        W, H = self.canvas_size
        # Both eyes are drawn side by side in one mjr_render (MuJoCo's stereo
        # mode): one scene update per pair, measured about a quarter faster
        # than two renders (benchmarks/bench_sim.py history in docs/sim.md).
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), 2 * W)
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), H)
        self.model, self.data = m, mujoco.MjData(m)
        apply_preset(m, self._preset)
        self._fovy = float(np.degrees(2.0 * np.arctan2(H / 2.0, self.K_canvas[1, 1])))
        #: Pose of each eye's optical frame in the left optical frame.
        self._T_left_eye = (np.eye(4), invert_transform(self.rig.T_right_left))
        # The MJCF cameras follow the rig too (for viewers and for a user's own renders).
        for name, T_le in zip(("left", "right"), self._T_left_eye):
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name)
            m.cam_pos[i] = T_le[:3, 3]
            m.cam_quat[i] = _quat(T_le[:3, :3] @ R_OPT_MJCAM)
            m.cam_fovy[i] = self._fovy
        self._mocap = int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "camera_rig")])

        self._gl = mujoco.GLContext(m.vis.global_.offwidth, m.vis.global_.offheight)
        self._gl.make_current()
        self._con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scn = mujoco.MjvScene(m, maxgeom=m.ngeom + 50)
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "left")
        self._pert = mujoco.MjvPerturb()
        self._viewport = mujoco.MjrRect(0, 0, 2 * W, H)
        self._rgb = np.empty((H, 2 * W, 3), np.uint8)
        self._depth = np.empty((H, 2 * W), np.float32)
        extent = float(m.stat.extent)
        self._near = float(m.vis.map.znear) * extent
        self._far = float(m.vis.map.zfar) * extent
        self._count = 0
        self._closed = False
        self._seed_key = hashlib.sha256(
            f"{scene.seed}|{self.noise_seed}".encode()).digest()[:8]

    # --- lifecycle ---------------------------------------------------------
    def close(self) -> None:
        """Free the GL resources (idempotent)."""
        if not self._closed:
            self._closed = True
            # Free this world's GL objects in its own context, not whichever
            # world rendered last.
            self._gl.make_current()
            self._con.free()
            self._gl.free()

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    # --- lighting ----------------------------------------------------------
    @property
    def lighting(self) -> LightingPreset:
        return self._preset

    def set_lighting(self, preset: str | LightingPreset) -> None:
        """Switch the lights to another preset (no recompilation)."""
        self._preset = apply_preset(self.model, preset)

    # --- rendering ---------------------------------------------------------
    def _set_pose(self, T_base_camera: np.ndarray) -> None:
        import mujoco

        self.data.mocap_pos[self._mocap] = T_base_camera[:3, 3]
        self.data.mocap_quat[self._mocap] = _quat(T_base_camera[:3, :3])
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def _render_pair(self, T_base_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ideal canvas renders of both eyes and the left eye's metric depth."""
        import mujoco

        m, scn = self.model, self._scn
        W, H = self.canvas_size
        mujoco.mjv_updateScene(m, self.data, self._opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
        scn.stereo = mujoco.mjtStereo.mjSTEREO_SIDEBYSIDE
        near = self._near
        top = near * np.tan(np.radians(self._fovy) / 2.0)
        for eye, T_le in enumerate(self._T_left_eye):
            T = T_base_camera @ T_le
            c = scn.camera[eye]
            # OpenGL camera: forward = optical z, up = -optical y; the frustum
            # width comes from the viewport's aspect ratio (square pixels).
            c.pos[:] = T[:3, 3]
            c.forward[:] = T[:3, 2]
            c.up[:] = -T[:3, 1]
            c.frustum_center = 0.0
            c.frustum_width = 0.0
            c.frustum_bottom = -top
            c.frustum_top = top
            c.frustum_near = near
            c.frustum_far = self._far
            c.orthographic = 0
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_FOG] = False
        mujoco.mjr_render(self._viewport, scn, self._con)
        mujoco.mjr_readPixels(self._rgb, self._depth, self._viewport, self._con)
        rgb = self._rgb[::-1]  # OpenGL rows start at the bottom
        left = np.ascontiguousarray(rgb[:, :W])
        right = np.ascontiguousarray(rgb[:, W:])
        d = self._depth[::-1, :W].astype(np.float64)
        n, f = self._near, self._far
        z = n / (1.0 - d * (1.0 - n / f))
        z[d >= 1.0] = np.inf
        return left, right, z.astype(np.float32)

    def render_ideal(self, T_base_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Noiseless pinhole renders on the canvas (:attr:`K_canvas`), before the sensor model.

        Returns
        -------
        left, right : ndarray, uint8, shape (Hc, Wc, 3)
        depth_left : ndarray, float32, shape (Hc, Wc)
            z in the left optical frame, metres (``inf`` beyond the far plane).
        """
        self._check_open()
        T = check_rigid(T_base_camera, "T_base_camera")
        self._gl.make_current()
        self._set_pose(T)
        return self._render_pair(T)

    def capture(self, T_base_camera: np.ndarray, keep_ideal: bool = False) -> Capture:
        """Render the stereo pair the camera sees from ``T_base_camera``.

        Parameters
        ----------
        T_base_camera : ndarray, shape (4, 4)
            Pose of the LEFT optical frame (z forward, x right, y down) in ``base``.
        keep_ideal : bool
            Also return the noiseless pinhole render (for tests).

        Returns
        -------
        Capture
        """
        self._check_open()
        T = check_rigid(T_base_camera, "T_base_camera")
        self._gl.make_current()
        self._set_pose(T)
        ideal_l, ideal_r, depth_c = self._render_pair(T)
        idx = self._count
        self._count += 1
        key = np.frombuffer(self._seed_key, dtype=np.uint32)
        preset_key = int.from_bytes(hashlib.sha256(self._preset.name.encode()).digest()[:4], "little")
        rngs = [np.random.default_rng([int(key[0]), int(key[1]), preset_key, idx, eye]) for eye in (0, 1)]
        left = self.sensor.expose(ideal_l, self._lens[0], rngs[0])
        right = self.sensor.expose(ideal_r, self._lens[1], rngs[1])
        depth = self._lens[0].remap_depth(depth_c)
        ids, uv = self._visible_screws(T, depth)
        return Capture(left, right, depth, T, ids, uv, idx, self._preset.name,
                       ideal_l if keep_ideal else None, self.K_canvas.copy())

    def _visible_screws(self, T_base_camera: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        screws = self.scene.ground_truth.screws
        if not screws:
            return np.zeros(0, int), np.zeros((0, 2))
        P = np.array([s.position for s in screws])
        A = np.array([s.axis if s.axis is not None else [0.0, 0.0, -1.0] for s in screws])
        T_cam_base = invert_transform(T_base_camera)
        p_cam = transform_points(T_cam_base, P)
        cam = self.rig.left
        uv, ok = project_in_view(cam, p_cam, margin_px=1.0)
        # Facing the camera: the axis points out of the head, toward the viewer.
        ok &= np.einsum("ij,ij->i", A, T_base_camera[:3, 3] - P) > 0
        ids = np.array([s.id for s in screws])
        iu = np.clip(np.nan_to_num(uv[:, 0]).round().astype(int), 0, cam.width - 1)
        iv = np.clip(np.nan_to_num(uv[:, 1]).round().astype(int), 0, cam.height - 1)
        # Not occluded: the depth there is the head's (the recess bars stand 0.05 mm proud).
        ok &= np.abs(depth[iv, iu] - p_cam[:, 2]) < 0.002
        return ids[ok], uv[ok]

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("World is closed")


_LENS_CACHE: dict[bytes, LensMap] = {}


def _lens_map(camera, K_canvas: np.ndarray) -> LensMap:
    """LensMap of ``camera`` onto the canvas, cached per calibration (worlds are made per run)."""
    key = b"".join(np.ascontiguousarray(a, float).tobytes() for a in (camera.K, camera.D, K_canvas))
    key += f"{camera.width}x{camera.height}".encode()
    if key not in _LENS_CACHE:
        if len(_LENS_CACHE) >= 8:
            _LENS_CACHE.pop(next(iter(_LENS_CACHE)))
        _LENS_CACHE[key] = LensMap(camera, K_canvas)
    return _LENS_CACHE[key]


def project_in_view(camera, p_cam: np.ndarray, margin_px: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Project points into a raw image, rejecting those the lens cannot see.

    The plumb_bob polynomial folds back far outside the field of view, so a
    point well beyond the image edge can "project" inside it. A projection
    is kept only where undistorting it gives back the point's own ray.

    Parameters
    ----------
    camera : PinholeCamera
    p_cam : ndarray, shape (N, 3)
        Points in the camera's optical frame, metres.
    margin_px : float
        Required distance inside the image border.

    Returns
    -------
    uv : ndarray, shape (N, 2)
        Raw pixel coordinates (NaN where not seen).
    ok : ndarray of bool, shape (N,)
    """
    p = np.asarray(p_cam, float).reshape(-1, 3)
    uv = camera.project(p, distort=True)
    ok = (p[:, 2] > 1e-6) & np.all(np.isfinite(uv), axis=1)
    ok &= camera.in_image(np.nan_to_num(uv, nan=-1e9), margin_px=margin_px)
    if ok.any():
        ray = camera.backproject(uv[ok], distorted=True)
        xy = p[ok, :2] / p[ok, 2:3]
        good = np.all(np.abs(ray[:, :2] - xy) < 1e-6 * (1 + np.abs(xy)), axis=1)
        idx = np.flatnonzero(ok)
        ok[idx[~good]] = False
    uv[~ok] = np.nan
    return uv, ok


def _quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q
