"""``screwsight render``: one simulated left image beside a ground-truth overlay.

The overlay shows the projected GT screws (green: visible in this frame,
with their ids), the members' face centre lines and edges (joists yellow,
carrying channels cyan), drawn through the lens distortion on the raw image.
"""

from __future__ import annotations

import argparse

import numpy as np

from .simulate import add_scene_args


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="render one simulated frame with a ground-truth overlay",
                       description=__doc__)
    add_scene_args(p)
    p.add_argument("--pose", default="teach",
                   help="'teach' (1 m below the central joist), 'pass' (0.3 m below it), "
                        "or a JSON file (its first pose) (default: teach)")
    p.add_argument("--member", type=int, help="the member to look at (default: the central joist)")
    p.add_argument("--png", required=True, help="output PNG")
    p.add_argument("--no-overlay", action="store_true", help="write only the raw left image")
    p.set_defaults(func=run)


def draw_ground_truth(img: np.ndarray, gt, camera, T_base_camera: np.ndarray,
                      visible_ids=()) -> np.ndarray:
    """Draw GT members and screws on a raw RGB image (copy), through ``camera``'s distortion."""
    import cv2

    from ..sim.world import project_in_view
    from ..transforms import invert_transform, transform_points

    out = img.copy()
    T_cam_base = invert_transform(T_base_camera)
    for m in gt.members:
        color = (255, 220, 0) if m.kind != "carrying" else (0, 220, 255)
        d = m.direction
        side = np.cross(d, [0.0, 0.0, 1.0])
        side = side / (np.linalg.norm(side) or 1.0)
        s = np.linspace(0.0, m.length, 400)
        for off, thick in ((0.0, 1), (m.width / 2, 1), (-m.width / 2, 1)):
            p = transform_points(T_cam_base, m.point_at(s) + off * side)
            uv, ok = project_in_view(camera, p)
            if ok.sum() < 2:
                continue
            # Draw each run of consecutive visible samples (edges dashed).
            runs = np.split(np.flatnonzero(ok), np.flatnonzero(np.diff(np.flatnonzero(ok)) > 1) + 1)
            for run in runs:
                pts = np.round(uv[run]).astype(np.int32)
                if len(pts) < 2:
                    continue
                if off != 0.0:
                    for a, b in zip(pts[:-1:2], pts[1::2]):
                        cv2.line(out, tuple(map(int, a)), tuple(map(int, b)), color, 1, cv2.LINE_AA)
                else:
                    cv2.polylines(out, [pts.reshape(-1, 1, 2)], False, color, thick, cv2.LINE_AA)
    vis = set(int(i) for i in visible_ids)
    P = np.array([sc.position for sc in gt.screws]) if gt.screws else np.zeros((0, 3))
    p = transform_points(T_cam_base, P)
    uv, seen = project_in_view(camera, p)
    for sc, q, z, ok in zip(gt.screws, uv, p[:, 2], seen):
        if not ok:
            continue
        f = camera.fx / z
        r = max(2, int(round(sc.head_diameter * f / 2)) + 2)
        c = (0, 255, 0) if sc.id in vis else (255, 0, 255)
        cv2.circle(out, (int(round(q[0])), int(round(q[1]))), r, c, 1, cv2.LINE_AA)
        if sc.id in vis:
            cv2.putText(out, str(sc.id), (int(q[0]) + r + 1, int(q[1]) - r), cv2.FONT_HERSHEY_PLAIN, 0.8, c, 1)
    return out


def run(args: argparse.Namespace) -> int:
    import cv2

    from ..errors import ScrewsightError
    from ..fileio import atomic_write_bytes, check_output_file
    from ..sim.poses import load_poses, look_up_pose, teach_pose
    from ..sim.world import World
    from .simulate import build_scene

    check_output_file(args.png)  # before the render

    scene = build_scene(args)
    if args.member is not None:
        try:
            scene.ground_truth.member(args.member)
        except KeyError:
            raise ScrewsightError(f"--member {args.member}: no such member in scene {args.scene}") from None
    if args.pose == "teach":
        T, _ = teach_pose(scene, None, member_id=args.member)
    elif args.pose == "pass":
        _, mid = teach_pose(scene, None, member_id=args.member)
        member = scene.ground_truth.member(mid)
        T = look_up_pose(member.point_at(member.length / 2) - [0.0, 0.0, 0.3], member.direction)
    else:
        T = load_poses(args.pose)[0][0]
    with World(scene, lighting=args.lighting, shadows=not args.no_shadows) as world:
        cap = world.capture(T)
        cam = world.rig.left
    img = cap.left
    if not args.no_overlay:
        img = np.hstack([img, draw_ground_truth(img, scene.ground_truth, cam, T, cap.visible_screw_ids)])
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:  # pragma: no cover
        raise ScrewsightError(f"{args.png}: PNG encoding failed")
    atomic_write_bytes(args.png, buf.tobytes())
    print(f"{args.png}: scene {args.scene}, lighting {args.lighting}, "
          f"{len(cap.visible_screw_ids)} GT screws visible")
    return 0
