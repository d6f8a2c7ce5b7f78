"""``screwsight calibrate``: stereo calibration from chessboard image pairs.

Writes ``DIR/left.yaml`` and ``DIR/right.yaml`` (ROS camera_info YAML, the
pair ROS ``camera_calibration`` writes), the calibration of a recording.
"""

from __future__ import annotations

import argparse
import glob
import re
import sys
from pathlib import Path

from ..cli import EXIT_NOT_FOUND
from ..errors import CalibrationError

_GLOB_CHARS = re.compile(r"[*?\[]")
#: Largest ``--square``, metres: past it the board would be metres wide (a unit mix-up: mm for m).
SQUARE_MAX_M = 0.5


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="stereo calibration from chessboard image pairs -> left.yaml, right.yaml",
        description=(
            "Calibrate a stereo camera from chessboard image pairs. Left image k pairs with right "
            "image k, both lists in natural sort order of their paths (L2 before L10). A pair whose "
            "board is not found in both images is skipped and named."
        ),
    )
    p.add_argument("--pattern", default="9x6", help="inner corners COLSxROWS (default 9x6: a 10x7-square board)")
    p.add_argument("--square", type=float, default=0.025, help=f"square side in metres, in (0, {SQUARE_MAX_M:g}] (default 0.025)")
    p.add_argument("--left", nargs="+", required=True, metavar="GLOB", help="left images: a quoted glob or paths")
    p.add_argument("--right", nargs="+", required=True, metavar="GLOB", help="right images: a quoted glob or paths")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for left.yaml and right.yaml")
    p.set_defaults(func=run)


def _natural_key(path: str) -> list[object]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path)]


def expand_images(patterns: list[str], option: str) -> list[Path]:
    """Paths of ``patterns`` (globs or plain paths), natural-sorted, duplicates removed.

    Raises
    ------
    CalibrationError
        A glob that matches nothing, or a plain path that does not exist.
    """
    found: set[str] = set()
    for pat in patterns:
        if _GLOB_CHARS.search(pat):
            hits = [h for h in glob.glob(pat) if Path(h).is_file()]
            if not hits:
                raise CalibrationError(f"{option} {pat!r}: no image matches")
            found.update(hits)
        else:
            if not Path(pat).is_file():
                raise CalibrationError(f"{option} {pat}: image not found")
            found.add(pat)
    return [Path(p) for p in sorted(found, key=_natural_key)]


def run(args: argparse.Namespace) -> int:
    from ..camera.calibfile import check_plausible, save_stereo
    from ..camera.calibrate import NotEnoughViews, calibrate_stereo, parse_pattern

    from ._args import check_number

    pattern = parse_pattern(args.pattern)
    # A board's square is millimetres to a few centimetres; 0.5 m is already a wall-sized board.
    check_number(args.square, "--square", gt=0.0, le=SQUARE_MAX_M, unit="m")
    left = expand_images(args.left, "--left")
    right = expand_images(args.right, "--right")
    if len(left) != len(right):
        raise CalibrationError(
            f"--left matches {len(left)} images but --right matches {len(right)}: "
            "pairs are made in sorted order and need equal counts"
        )
    print(f"calibrating from {len(left)} image pairs, {pattern[0]}x{pattern[1]} inner corners, "
          f"{args.square * 1e3:g} mm squares (pairs in sorted order)")
    try:
        cal = calibrate_stereo(left, right, pattern=pattern, square_m=args.square)
    except NotEnoughViews as exc:
        for pair, why in exc.skipped:
            print(f"  skipped {pair}: {why}", file=sys.stderr)
        print(f"screwsight calibrate: {exc}", file=sys.stderr)
        return EXIT_NOT_FOUND
    rig = cal.rig
    for pair, why in cal.skipped:
        print(f"  skipped {pair}: {why}")
    print(f"pairs used: {len(cal.used)} of {len(left)}")
    for pair in cal.used:
        print(f"  {pair}")
    for side, cam, rms in (("left", rig.left, cal.rms_left_px), ("right", rig.right, cal.rms_right_px)):
        d = ", ".join(f"{v:.5g}" for v in cam.D)
        print(f"{side:5s} RMS {rms:.3f} px  fx {cam.fx:.2f} fy {cam.fy:.2f} cx {cam.cx:.2f} cy {cam.cy:.2f} px"
              f"  D [{d}]")
    print(f"stereo RMS {cal.rms_stereo_px:.3f} px  baseline {rig.baseline_m * 1e3:.2f} mm  "
          f"rectified f {rig.f_rect_px:.2f} px")
    # Write nothing the reader would refuse (a principal point off the image, a folding lens model).
    for name, cam in (("left.yaml", rig.left), ("right.yaml", rig.right)):
        check_plausible(cam, str(Path(args.out) / name))
    lp, rp = save_stereo(Path(args.out), rig)
    print(f"wrote {lp} and {rp}")
    return 0
