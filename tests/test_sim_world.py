"""Rendering: the images and depth the simulated camera delivers, against the ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from screwsight.sim.poses import look_up_pose, pass_poses, teach_pose
from screwsight.sim.scene import generate_scene
from screwsight.sim.sensor import SensorModel
from screwsight.sim.world import project_in_view
from screwsight.transforms import invert_transform, transform_points


def _gray(img):
    return img.astype(float).mean(axis=2)


@pytest.fixture(scope="module")
def poses(sim_scene):
    T_teach, mid = teach_pose(sim_scene, None)
    member = sim_scene.ground_truth.member(mid)
    # Three pass frames 0.3 m under the central joist, a third of a screw pitch apart.
    passes = pass_poses(member, images_per_m=27, offset_m=0.3, length_m=2 / 27)
    return {"teach": T_teach, "pass": passes, "member": member}


def _screw_stats(cap, scene, rig):
    """(finish, ring median, centre mean, surround median) per visible screw, in gray DN."""
    g = _gray(cap.left)
    yy, xx = np.mgrid[0:g.shape[0], 0:g.shape[1]]
    out = []
    T_cam_base = invert_transform(cap.T_base_camera)
    by_id = {s.id: s for s in scene.ground_truth.screws}
    for sid, (u, v) in zip(cap.visible_screw_ids, cap.visible_screw_uv):
        s = by_id[int(sid)]
        z = transform_points(T_cam_base, s.position)[2]
        # Radius in the raw image: pinhole size times the local scale of the
        # barrel distortion (< 1 away from the centre).
        r_id = s.head_diameter / 2 * rig.left.fx / z
        uv_c = rig.left.undistort(np.array([[u, v]]))[0]
        du = rig.left.distort(np.array([uv_c + [r_id, 0.0]]))[0] - [u, v]
        R = float(np.hypot(*du))
        r = np.hypot(xx - u, yy - v)
        ring = g[(r > 0.5 * R) & (r < 0.85 * R)]
        centre = g[r < 1.0]
        around = g[(r > 1.6 * R) & (r < 2.4 * R)]
        out.append((s.finish, float(np.median(ring)), float(centre.mean()), float(np.median(around)), R))
    return out


@pytest.mark.parametrize("preset", ["A", "night"])
def test_visible_screws_are_bright_discs_with_a_dark_cross(sim_world, sim_scene, poses, preset):
    sim_world.set_lighting(preset)
    stats = []
    try:
        for T in poses["pass"]:
            cap = sim_world.capture(T)
            assert len(cap.visible_screw_ids) >= 3
            stats += _screw_stats(cap, sim_scene, sim_world.rig)
    finally:
        sim_world.set_lighting("morning")
    # The head of 7-8.5 mm is about 12 px across at 300 mm in the image centre
    # (the paper's 12x12 template); the barrel distortion shrinks it toward the
    # edges, to about 8 px at the left and right borders.
    assert all(7.0 < 2 * s[4] < 15.0 for s in stats)
    assert any(2 * s[4] > 11.0 for s in stats)
    stats = [s for s in stats if 2 * s[4] >= 10.0]  # big enough for ring statistics
    zinc = [s for s in stats if s[0] == "zinc"]
    assert len(zinc) >= 4
    for finish, ring, centre, around, R in stats:
        # Dark cross: the recess centre is well below the head around it.
        assert centre < 0.6 * ring, (finish, ring, centre)
    for finish, ring, centre, around, R in zinc:
        # Bright disc: a zinc head under the LED is brighter than the joist face
        # around it -- or, inside the LED's glare on the steel, both saturate.
        assert ring > around + 20 or ring >= 245, (ring, around)
    for finish, ring, centre, around, R in (s for s in stats if s[0] == "phosphate"):
        assert ring < around  # a dark head on the steel


def _face_depth_samples(cap, scene, member, rig, step_m=0.004):
    """Raw-image depth at GT centre-line points not hidden by a screw head, and the truth."""
    from screwsight.sim.scene import BOARD_THICKNESS_M

    s = np.arange(0.0, member.length, step_m)
    pts = member.point_at(s)
    screws = scene.ground_truth.screws_on(member.id)
    heads = np.array([sc.position for sc in screws])
    radius = np.array([sc.head_diameter / 2 for sc in screws])
    # Seen obliquely, a head and its exposed shank (9.5 mm long) hide face
    # points beyond the head's radius (parallax): keep a point only if the ray
    # from the camera to it passes every screw by more than the head's radius
    # at every height between the face and the head.
    c = cap.T_base_camera[:3, 3]
    far = np.ones(len(pts), bool)
    for h in np.linspace(0.0, BOARD_THICKNESS_M, 6):
        t = (pts[:, 2] - h - c[2]) / (pts[:, 2] - c[2])
        x = c + t[:, None] * (pts - c)
        gap = np.linalg.norm(x[:, None, :2] - heads[None, :, :2], axis=2) - radius[None, :]
        far &= np.min(gap, axis=1) > 0.001
    T_cam_base = invert_transform(cap.T_base_camera)
    p = transform_points(T_cam_base, pts[far])
    uv, ok = project_in_view(rig.left, p, margin_px=2)  # (the lens polynomial folds far outside)
    iu = np.rint(uv[ok, 0]).astype(int)
    iv = np.rint(uv[ok, 1]).astype(int)
    # The truth at those integer pixels: where each pixel's ray meets the face plane.
    ray = rig.left.backproject(np.column_stack([iu, iv]).astype(float), distorted=True)
    n_cam = T_cam_base[:3, :3] @ np.array([0.0, 0.0, 1.0])
    d0 = float(n_cam @ transform_points(T_cam_base, member.start))
    z_true = d0 / (ray @ n_cam)
    return cap.depth_left[iv, iu], z_true


def test_depth_on_the_member_centre_line_is_the_face_distance(sim_world, sim_scene, poses):
    assert not any(st["member_id"] == poses["member"].id for st in sim_scene.params["board_strips"])
    rng = np.random.default_rng(5)
    cases = [poses["teach"], poses["pass"][0], teach_pose(sim_scene, rng, member_id=poses["member"].id)[0]]
    for T in cases:
        cap = sim_world.capture(T)
        got, want = _face_depth_samples(cap, sim_scene, poses["member"], sim_world.rig)
        assert len(got) > 50
        assert np.max(np.abs(got - want)) < 0.001


def test_undistorting_the_raw_image_gives_back_the_pinhole_render(sim_world, poses, sim_recording):
    import cv2

    from screwsight.camera import load_stereo

    rig = load_stereo(sim_recording / "left.yaml", sim_recording / "right.yaml")
    keep = sim_world.sensor
    sim_world.sensor = SensorModel(noise=False, bayer=False, vignetting_power=0.0)
    try:
        cap = sim_world.capture(poses["teach"], keep_ideal=True)
    finally:
        sim_world.sensor = keep
    K, D = rig.left.K, rig.left.D
    Wc, Hc = sim_world.canvas_size
    mx, my = cv2.initUndistortRectifyMap(K, D, None, cap.K_canvas, (Wc, Hc), cv2.CV_32FC1)
    und = cv2.remap(_gray(cap.left).astype(np.float32), mx, my, cv2.INTER_LINEAR, borderValue=-1)
    ideal = _gray(cap.ideal_left).astype(np.float32)
    shifts = []
    n = 96
    for y0 in range(40, Hc - n - 40, 80):
        for x0 in range(40, Wc - n - 40, 80):
            a = ideal[y0:y0 + n, x0:x0 + n]
            b = und[y0:y0 + n, x0:x0 + n]
            if b.min() < 0 or a.std() < 8:  # outside the raw image, or no texture
                continue
            win = cv2.createHanningWindow((n, n), cv2.CV_32F)
            (dx, dy), resp = cv2.phaseCorrelate(a, b, win)
            if resp > 0.1:
                shifts.append(np.hypot(dx, dy))
    assert len(shifts) >= 20
    assert max(shifts) < 1.0
    # Control: without the distortion coefficients the same comparison is off by pixels.
    nx, ny = cv2.initUndistortRectifyMap(K, np.zeros(5), None, cap.K_canvas, (Wc, Hc), cv2.CV_32FC1)
    naive = cv2.remap(_gray(cap.left).astype(np.float32), nx, ny, cv2.INTER_LINEAR, borderValue=-1)
    a, b = ideal[100:196, 100:196], naive[100:196, 100:196]
    (dx, dy), _ = cv2.phaseCorrelate(a, b, cv2.createHanningWindow((96, 96), cv2.CV_32F))
    assert np.hypot(dx, dy) > 3.0


def test_night_is_dark_except_where_the_led_reaches(sim_world, poses):
    sim_world.set_lighting("night")
    try:
        cap = sim_world.capture(poses["pass"][0])
    finally:
        sim_world.set_lighting("morning")
    g = _gray(cap.left)
    face = np.abs(cap.depth_left - 0.3) < 0.002  # the joist face 300 mm away, in the LED's beam
    slab = cap.depth_left > 0.75  # concrete 0.8 m away: 1/7 of the LED's light, and no daylight
    assert face.sum() > 5000 and slab.sum() > 50000
    assert np.median(g[slab]) < 15
    assert np.median(g[face]) > 60


def test_presets_differ_as_the_paper_says(sim_world, poses):
    T = poses["teach"]
    bg, face, sat = {}, {}, {}
    try:
        for p in ("A", "B", "C", "morning", "afternoon", "night"):
            sim_world.set_lighting(p)
            cap = sim_world.capture(T)
            g = _gray(cap.left)
            bg[p] = float(np.median(g[cap.depth_left > 1.3]))  # the slab behind the LGS
            capp = sim_world.capture(poses["pass"][0])
            gp = _gray(capp.left)
            f = np.abs(capp.depth_left - 0.3) < 0.002
            face[p] = float(np.median(gp[f]))
            sat[p] = float(np.mean(gp[f] >= 250))
    finally:
        sim_world.set_lighting("morning")
    # Fig. 5: daylight bright / medium / none.
    assert bg["morning"] > 1.3 * bg["afternoon"] > 1.3 * bg["night"]
    assert bg["night"] < 5
    # Table 1: more lab lamps, more light at the vision sensor (95 < 130 < 260 lux).
    assert bg["A"] < bg["B"] < bg["C"]
    # The LED glares on the specular steel at 300 mm (A, B); without it (C) nothing saturates.
    assert sat["A"] > 0.01 and sat["B"] > 0.01 and sat["C"] == 0.0


def test_capture_is_deterministic_and_noise_is_real(sim_scene, poses):
    from screwsight.sim.world import World

    T = poses["pass"][0]
    with World(sim_scene, "afternoon", shadows=False) as w1, World(generate_scene("default"), "afternoon",
                                                                    shadows=False) as w2:
        a, b = w1.capture(T), w2.capture(T)
        a2 = w1.capture(T)
    assert a.left.tobytes() == b.left.tobytes() and a.right.tobytes() == b.right.tobytes()
    assert np.array_equal(a.depth_left, b.depth_left)
    # A second exposure of the same view differs by the sensor noise only.
    d = a.left.astype(float) - a2.left.astype(float)
    assert 0.5 < d.std() < 5.0 and abs(d.mean()) < 0.1


def test_right_image_sees_the_screws_where_the_rig_projects_them(sim_world, sim_scene, poses):
    cap = sim_world.capture(poses["pass"][1])
    rig = sim_world.rig
    g = _gray(cap.right)
    by_id = {s.id: s for s in sim_scene.ground_truth.screws}
    T_cam_base = invert_transform(cap.T_base_camera)
    n = 0
    for sid in cap.visible_screw_ids:
        s = by_id[int(sid)]
        p_r = transform_points(rig.T_right_left, transform_points(T_cam_base, s.position))
        u, v = rig.right.project(p_r)[0]
        if not rig.right.in_image(np.array([[u, v]]), margin_px=12)[0] or s.finish != "zinc":
            continue
        iu, iv = int(round(u)), int(round(v))
        centre = g[iv - 1:iv + 2, iu - 1:iu + 2].mean()
        ring = np.median(np.concatenate([g[iv - 4, iu - 4:iu + 5], g[iv + 4, iu - 4:iu + 5],
                                         g[iv - 4:iv + 5, iu - 4], g[iv - 4:iv + 5, iu + 4]]))
        assert centre < 0.6 * ring
        n += 1
    assert n >= 2


def test_world_rejects_a_non_rigid_pose(sim_world):
    from screwsight.errors import TransformError

    with pytest.raises(TransformError):
        sim_world.capture(2 * np.eye(4))
    # and still works after
    T = look_up_pose(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    assert sim_world.capture(T).left.shape == (480, 640, 3)


def test_world_renders_headless_when_the_planner_imported_mujoco_first():
    """MuJoCo picks its GL platform at its first import: the planner (kinematics only) must not leave it unset."""
    import os
    import subprocess
    import sys

    code = ("import numpy as np\n"
            "from screwsight.planning import PA10Arm\n"
            "PA10Arm()\n"
            "from screwsight.sim.scene import generate_scene\n"
            "from screwsight.sim.world import World\n"
            "w = World(generate_scene('default'), lighting='morning')\n"
            "print(w.capture(np.eye(4)).left.shape)\n"
            "w.close()\n")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-500:]
    assert out.stdout.strip() == "(480, 640, 3)"
