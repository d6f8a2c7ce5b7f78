"""``screwsight plan``: the pass under an LGS member, as camera poses and PA-10 joint angles.

Input is either a recording (the member is located on its teach frame, and the teach
pose anchors the pass) or a ``screwsight locate`` result file (``--member JSON``).
Writes the plan as JSON (``--out FILE``) and CSV (the same name with ``.csv``), both
atomically. Exit 3, with the distance on stderr and a ``status`` in the JSON, when the
member is out of the arm's reach or no member was found; nothing is planned then. Lines
of the recording's frames.jsonl that cannot be used are skipped (a warning each on
stderr, ``skipped_frames`` in the JSON, as a run's ``skipped``: the plan's own ``skipped``
lists waypoints); a recording without a usable teach frame is bad input (exit 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "run", "output_paths"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="plan the pass under the LGS member: camera poses and PA-10 joint angles",
        description="Plan the straight pass under an LGS member that the PA-10 can fly "
        "(the paper's u = q + lambda v, shifted below the member, limited by the arm's workspace).",
    )
    p.add_argument("rec", nargs="?", metavar="REC", help="recording: locate the member on its teach frame")
    p.add_argument("--member", metavar="JSON", help="a `screwsight locate` result file instead of REC")
    p.add_argument("--offset", type=float, default=0.3, help="camera below the member face, m (default 0.3)")
    p.add_argument("--images-per-m", type=int, default=30, help="waypoints per metre, 5-100 (default 30)")
    p.add_argument("--dof", type=int, choices=(7, 4), default=7,
                   help="7: the full PA-10-7C; 4: the paper's restricted arm (S1, S2, E1, W1)")
    p.add_argument("--lambda-range", type=float, nargs=2, metavar=("A", "B"),
                   help="plan only this stretch of the member line, m from its point (default: all the arm reaches)")
    p.add_argument("--mobile-base", action="store_true",
                   help="drive the arm's base along the member between passes to cover all of --lambda-range")
    p.add_argument("--out", required=True, metavar="FILE", help="plan JSON; the CSV goes beside it (.csv)")
    p.set_defaults(func=run)


def output_paths(out: str | Path) -> tuple[Path, Path]:
    """``(json_path, csv_path)`` for ``--out``: ``X.json`` -> ``X.csv``; ``X.csv`` -> ``X.json``."""
    out = Path(out)
    if out.suffix.lower() == ".csv":
        return out.with_suffix(".json"), out
    if out.suffix.lower() == ".json":
        return out, out.with_suffix(".csv")
    return out, out.with_name(out.name + ".csv")


def run(args: argparse.Namespace) -> int:
    from ..cli import EXIT_NOT_FOUND
    from ..errors import ScrewsightError
    from ..fileio import atomic_write_json, atomic_write_text
    from ..planning.ik import PA10Arm
    from ..member import NoMemberError, load_member_json
    from ..planning.trajectory import IMAGES_PER_M_RANGE, MAX_OFFSET_M, OutOfReachError, plan_pass

    from ._args import check_number

    if (args.rec is None) == (args.member is None):
        raise ScrewsightError("give either REC or --member JSON (exactly one)")
    # The planner's ranges, checked before the teach frame's locate; a NaN end of
    # --lambda-range would plan "everything the arm reaches" silently.
    check_number(args.offset, "--offset", gt=0, le=MAX_OFFSET_M, unit="m")
    check_number(args.images_per_m, "--images-per-m", ge=IMAGES_PER_M_RANGE[0], le=IMAGES_PER_M_RANGE[1])
    for end in args.lambda_range or ():
        check_number(end, "--lambda-range", unit="m")
    json_path, csv_path = output_paths(args.out)
    T_start = q_start = None
    skipped: list[dict] = []  # lines of the recording's frames.jsonl left out
    try:
        if args.member is not None:
            member = load_member_json(args.member)
            source = str(args.member)
        else:
            member, T_start, q_start = _member_from_recording(args.rec, skipped)
            source = str(args.rec)
    except NoMemberError as exc:
        print(f"screwsight plan: {exc}", file=sys.stderr)
        atomic_write_json(json_path, {"status": "not_found", "reason": str(exc), "source": str(args.rec or args.member),
                                      "skipped_frames": skipped})
        return EXIT_NOT_FOUND

    arm = PA10Arm(dof=args.dof)
    if args.mobile_base and args.lambda_range is None:
        raise ScrewsightError("--mobile-base needs --lambda-range A B (the stretch of the member to cover)")
    try:
        if args.mobile_base:
            from ..planning.mobile_base import plan_pass_mobile

            mplan = plan_pass_mobile(member, arm, tuple(args.lambda_range), offset_m=args.offset,
                                     images_per_m=args.images_per_m)
            atomic_write_json(json_path, {"status": "ok", "source": source, **mplan.to_json(), "skipped_frames": skipped})
            atomic_write_text(csv_path, _mobile_csv(mplan))
            print(mplan.summary())
            print(f"wrote {json_path} and {csv_path}")
            return 0
        plan = plan_pass(
            member,
            arm,
            offset_m=args.offset,
            images_per_m=args.images_per_m,
            T_base_camera_start=T_start,
            q_start=q_start,
            lambda_range=None if args.lambda_range is None else tuple(args.lambda_range),
        )
    except OutOfReachError as exc:
        print(f"screwsight plan: {exc}", file=sys.stderr)
        atomic_write_json(
            json_path,
            {"status": "out_of_reach", "reason": str(exc), "distance_m": exc.distance_m, "reach_m": exc.reach_m,
             "member": member.to_json(), "source": source, "skipped_frames": skipped},
        )
        return EXIT_NOT_FOUND
    doc = {"status": "ok", "source": source, **plan.to_json(), "skipped_frames": skipped}
    atomic_write_json(json_path, doc)
    atomic_write_text(csv_path, plan.to_csv())
    print(plan.summary())
    print(f"wrote {json_path} and {csv_path}")
    return 0


def _member_from_recording(rec_path: str, skipped: list[dict]) -> tuple[object, object, object]:
    """Locate the member on the teach frame of ``rec_path``; also its pose and joints (or None).

    The lines of frames.jsonl that were left out are appended to ``skipped``
    (result-file entries) and printed as warnings.
    """
    from ..errors import ScrewsightError
    from ..member import MemberEstimate, NoMemberError

    try:
        from ..lgs.locate import locate_in_recording
        from ..recording import Recording
    except ImportError as exc:  # the locator is a separate feature
        raise ScrewsightError(f"{rec_path}: planning from a recording needs the LGS locator ({exc}); "
                              "use --member JSON") from None
    rec = Recording(rec_path)
    for w in rec.warnings:
        print(f"screwsight plan: warning: {w}", file=sys.stderr)
    skipped += rec.skipped_json()
    teach = rec.require_teach()  # none usable: bad input, exit 2
    res = locate_in_recording(rec)
    if not res.ok or res.member is None:
        raise NoMemberError(f"{rec_path}: frame {res.frame}: no member located ({res.reason})")
    joints = teach.joints
    # Joints recorded by another arm (not 7 values) cannot seed the PA-10's IK.
    q_start = None if joints is None or len(joints) != 7 else joints
    return MemberEstimate.from_any(res.member), teach.T_base_camera, q_start


def _mobile_csv(mplan) -> str:
    """One row per waypoint of a mobile-base plan: station, base position, camera pose, joints."""
    import csv
    import io

    from scipy.spatial.transform import Rotation

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "station", "base_x_m", "base_y_m", "lambda_m", "x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"]
               + [f"q{i + 1}_rad" for i in range(7)])
    for i, (lam, j, T, q) in enumerate(zip(mplan.lambdas, mplan.station_of, mplan.waypoints, mplan.joints)):
        b = mplan.stations[j].T_base_station[:3, 3]
        x, y, z, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
        w.writerow([i, j, f"{b[0]:.9f}", f"{b[1]:.9f}", f"{lam:.9f}", *(f"{c:.9f}" for c in T[:3, 3]),
                    f"{qw:.12f}", f"{x:.12f}", f"{y:.12f}", f"{z:.12f}", *(f"{a:.12f}" for a in q)])
    return buf.getvalue()
