"""``screwsight simulate``: render a recording (format 1) in the simulated ceiling.

Poses, one of:

- default: the teach frame (1 m below the central joist) and a pass under
  that joist's ground truth;
- ``--teach-only``: the teach frame alone;
- ``--pass-under ID``: the teach frame looking at member ID, then a pass
  under it (``--images-per-m``, ``--offset``, ``--length``);
- ``--poses FILE``: the poses of a JSON file (see
  :func:`screwsight.sim.poses.load_poses`).
"""

from __future__ import annotations

import argparse


def add_scene_args(p: argparse.ArgumentParser) -> None:
    """``--scene``, ``--lighting``, ``--spacing``, ``--no-shadows`` (shared with ``render``)."""
    p.add_argument("--scene", default="default", help="'default' or a non-negative integer seed (default: default)")
    p.add_argument("--lighting", default="morning",
                   help="preset: A, B, C (Table 1), morning, afternoon, night (Fig. 5) (default: morning)")
    p.add_argument("--spacing", type=float, default=0.303, help="joist spacing, m (0.303, 0.364, 0.455)")
    p.add_argument("--no-shadows", action="store_true", help="render without shadow maps (faster)")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="render a simulated recording with ground truth",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scene_args(p)
    p.add_argument("--out", required=True, help="recording folder to write")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--poses", help="JSON file of T_base_camera poses")
    g.add_argument("--teach-only", action="store_true", help="only the teach frame")
    g.add_argument("--pass-under", type=int, metavar="MEMBER_ID", help="teach at and pass under this member")
    p.add_argument("--images-per-m", type=float, default=30.0, help="pass images per metre, in (0, 1000] (default 30)")
    p.add_argument("--offset", type=float, default=0.3, help="pass: camera below the member face, m, in (0, 3) (default 0.3)")
    p.add_argument("--length", type=float, default=1.0, help="pass length, m, centred on the member (default 1.0)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing recording in --out")
    p.set_defaults(func=run)


def build_scene(args: argparse.Namespace):
    from ..sim.lighting import get_preset
    from ..sim.scene import generate_scene

    from ..sim.scene import parse_seed
    from ._args import option_context

    # The scene's own rules, named by the options that feed them.
    with option_context("--scene"):
        seed = parse_seed(args.scene)
    with option_context("--lighting"):
        get_preset(args.lighting)  # fail on a bad preset before the (slower) scene build
    with option_context("--spacing"):
        return generate_scene(seed, joist_spacing_m=args.spacing)


def run(args: argparse.Namespace) -> int:
    from ..errors import ScrewsightError
    from ..sim.poses import load_poses, pass_poses, teach_pose
    from ..sim.record import simulate_recording
    from ._args import check_number

    if not (args.poses or args.teach_only):
        check_number(args.images_per_m, "--images-per-m", gt=0.0, le=1000.0)
        check_number(args.offset, "--offset", gt=0.0, lt=3.0, unit="m")
        check_number(args.length, "--length", gt=0.0, unit="m")
    scene = build_scene(args)
    roles = joints = None
    if args.poses:
        poses, roles, joints = load_poses(args.poses)
        if all(r is None for r in roles):
            roles = None
        else:
            roles = [r or "pass" for r in roles]
        if all(j is None for j in joints):
            joints = None
    else:
        member_id = args.pass_under
        if member_id is not None:
            try:
                scene.ground_truth.member(member_id)
            except KeyError:
                ids = ", ".join(str(m.id) for m in scene.ground_truth.members)
                raise ScrewsightError(f"--pass-under {member_id}: no such member in scene {args.scene} (ids {ids})") from None
        T_teach, mid = teach_pose(scene, None, member_id=member_id)
        poses = [T_teach]
        if not args.teach_only:
            member = scene.ground_truth.member(mid)
            length = min(args.length, member.length - 0.1)
            if not length > 0:
                raise ScrewsightError(f"member {mid} of scene {args.scene}: {member.length:.3f} m long, "
                                      "too short for a pass (0.05 m margin at each end)")
            poses += pass_poses(member, images_per_m=args.images_per_m, offset_m=args.offset, length_m=length)

    from ..progress import ProgressBar

    out = simulate_recording(args.out, scene, args.lighting, poses, roles, shadows=not args.no_shadows,
                             overwrite=args.overwrite, joints=joints,
                             progress=ProgressBar("simulate: frames", len(poses)).track)
    print(f"{out}: {len(poses)} frames, scene {args.scene}, lighting {args.lighting}, "
          f"{len(scene.ground_truth.screws)} screws in the ground truth")
    return 0
