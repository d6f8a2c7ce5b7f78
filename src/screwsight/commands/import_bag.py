"""``screwsight import-bag BAG --left-topic T --right-topic T --out REC``: a ROS bag -> a recording.

Reads ROS 1 ``.bag`` and rosbag2 (MCAP or SQLite3) bags without ROS installed
(:func:`screwsight.bags.import_bag`; how to record one: ``docs/ros.md``).
Every image or pair that cannot be used is named by its stamp on stderr and
the rest is imported; bad input (missing bag or topic, unsupported encoding,
bad calibration, unknown TF frame) is one line and exit code 2.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_parser", "run", "progress_printer"]


def progress_printer(verb: str):
    """A ``progress(done, total)`` callback: the shared progress bar of ``verb`` stereo pairs."""
    from ..progress import ProgressBar

    return ProgressBar(f"{verb} stereo pairs", 1).track


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("import-bag", help="import a ROS 1 / ROS 2 stereo bag as a recording")
    p.add_argument("bag", metavar="BAG", nargs="+",
                   help="ROS 1 .bag (several: a split recording), rosbag2 folder, or .mcap / .db3 file")
    p.add_argument("--list", action="store_true", help="only list the bag's topics and TF tree, import nothing")
    p.add_argument("--left-topic", help="left image topic (sensor_msgs/Image or CompressedImage)")
    p.add_argument("--right-topic", help="right image topic")
    p.add_argument("--left-info-topic", help="left camera_info topic (default: beside the image topic)")
    p.add_argument("--right-info-topic", help="right camera_info topic (default: beside the image topic)")
    p.add_argument("--calibration", metavar="DIR", help="use DIR/left.yaml and DIR/right.yaml instead of camera_info")
    p.add_argument("--base-frame", default="base_link", help="TF frame of the robot base (default: base_link)")
    p.add_argument("--camera-frame", help="TF frame of the left camera (default: the left images' frame_id)")
    p.add_argument("--camera-axes", choices=("auto", "optical", "body"), default="auto",
                   help="auto: by REP 103 name, else its *_optical_frame child; optical: z forward as given; "
                        "body: x forward, converted (default: auto)")
    p.add_argument("--pair-tolerance", type=float, default=0.005, metavar="S",
                   help="largest left/right stamp difference of a pair, seconds (default: 0.005)")
    p.add_argument("--time-offset", type=float, default=0.0, metavar="S",
                   help="added to the image stamps before the TF lookup: the camera's stamp lag, s (default 0)")
    p.add_argument("--joints-topic", metavar="T", help="sensor_msgs/JointState topic: joint angles per frame")
    p.add_argument("--out", metavar="REC", help="recording folder to write")
    p.add_argument("--overwrite", action="store_true", help="replace a recording already in REC")
    p.add_argument("--report", metavar="JSON", help="also write what was imported and skipped as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bags import BagError, describe_bag, import_bag
    from ..bags.importer import MAX_TIME_OFFSET_S
    from ..fileio import atomic_write_json
    from ._args import check_number

    check_number(args.pair_tolerance, "--pair-tolerance", ge=0, unit="s")
    check_number(args.time_offset, "--time-offset", ge=-MAX_TIME_OFFSET_S, le=MAX_TIME_OFFSET_S, unit="s")
    if args.list:
        print(describe_bag(args.bag))
        return 0
    missing = [f"--{n.replace('_', '-')}" for n in ("left_topic", "right_topic", "out") if not getattr(args, n)]
    if missing:
        raise BagError(f"{' and '.join(missing)} required (see the bag's topics with --list)")

    report = import_bag(
        args.bag,
        args.out,
        left_topic=args.left_topic,
        right_topic=args.right_topic,
        left_info_topic=args.left_info_topic,
        right_info_topic=args.right_info_topic,
        calibration=args.calibration,
        base_frame=args.base_frame,
        camera_frame=args.camera_frame,
        camera_axes=args.camera_axes,
        pair_tolerance_s=args.pair_tolerance,
        time_offset_s=args.time_offset,
        joints_topic=args.joints_topic,
        overwrite=args.overwrite,
        progress=progress_printer("importing"),
    )
    for line in report.problems():
        print(f"screwsight import-bag: warning: {line}", file=sys.stderr)
    skipped = len(report.unpaired) + len(report.duplicates) + len(report.no_pose) + len(report.unreadable)
    print(
        f"imported {report.frames} stereo pairs from {report.bag} into {args.out} "
        f"(T_base_camera = {report.base_frame} -> {report.camera_frame}; "
        f"largest left/right stamp difference {report.max_pair_dt_s * 1e3:.3f} ms; "
        f"{skipped} image(s)/pair(s) skipped)"
    )
    if args.report:
        atomic_write_json(args.report, report.to_dict())
    return 0
