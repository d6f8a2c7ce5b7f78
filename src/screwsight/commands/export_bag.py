"""``screwsight export-bag REC OUT.mcap [--result RUN.json]``: a recording -> a rosbag2 MCAP bag.

Images, camera_info and TF for RViz / Foxglove, and with ``--result`` the
screws' approach poses (PoseArray) and markers of the member and the screws
(:func:`screwsight.bags.export_bag`). Written under a temporary name and
renamed, so OUT is never half-written. A frame that cannot be used (its
frames.jsonl line or an image) is left out with a warning; the export goes on.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export-bag", help="write a recording (and a run result) as a ROS 2 MCAP bag")
    p.add_argument("recording", metavar="REC", help="recording folder (format 1)")
    p.add_argument("out", metavar="OUT", help="OUT.mcap: one MCAP file; another name: a rosbag2 folder")
    p.add_argument("--result", metavar="RUN.json", help="a `screwsight run` result to add as messages")
    p.add_argument("--base-frame", default="base_link", help="TF frame of the base (default: base_link)")
    p.add_argument("--left-frame", default="left_camera_optical_frame", help="TF frame of the left camera")
    p.add_argument("--right-frame", default="right_camera_optical_frame", help="TF frame of the right camera")
    p.add_argument("--namespace", default="/stereo", help="prefix of the image topics (default: /stereo)")
    p.add_argument("--compressed", action="store_true", help="lossless PNG CompressedImage instead of raw Image")
    p.add_argument("--distro", choices=("humble", "jazzy"), default="jazzy",
                   help="ROS 2 message definitions to embed (default: jazzy)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bags import export_bag
    from .import_bag import progress_printer

    report = export_bag(
        args.recording,
        args.out,
        result=args.result,
        base_frame=args.base_frame,
        left_frame=args.left_frame,
        right_frame=args.right_frame,
        namespace=args.namespace,
        compressed=args.compressed,
        distro=args.distro,
        overwrite=args.overwrite,
        progress=progress_printer("exporting"),
    )
    for line in report.warnings:
        print(f"screwsight export-bag: warning: {line}", file=sys.stderr)
    topics = ", ".join(f"{t} ({n})" for t, n in sorted(report.topics.items()))
    skipped = f" ({len(report.skipped)} skipped)" if report.skipped else ""
    print(f"wrote {report.frames} frames{skipped} to {args.out}: {topics}")
    return 0
