"""``screwsight locate REC``: find the LGS member in a frame and measure its 3D line.

Writes the result file of ``docs/recording.md`` (``--json``) and an overlay
like the paper's Fig. 3 (``--overlay``); prints a short summary, with the
errors against the ground truth when the recording has one. Exit code 3
when no member is found (the reason on stderr and in the JSON). Lines of
frames.jsonl that cannot be used are skipped (a warning each, ``skipped`` in
the JSON); no usable teach frame is bad input (exit code 2).
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("locate", help="locate the LGS member in a frame and measure its 3D line")
    p.add_argument("recording", metavar="REC", help="recording folder (format 1)")
    p.add_argument("--frame", type=int, default=None, metavar="N", help="frame index (default: the teach frame)")
    p.add_argument("--method", choices=("robust", "paper"), default="robust",
                   help="robust (ours, default) or the paper's Hough + PCA method")
    p.add_argument("--horizontal", action="store_true",
                   help="assume a level ceiling: the member's direction has no z component")
    p.add_argument("--json", metavar="OUT", help="write the result JSON here")
    p.add_argument("--overlay", metavar="PNG", help="write the overlay (detected lines, group, segment) here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from ..cli import EXIT_NOT_FOUND, EXIT_OK
    from ..fileio import atomic_write_bytes, atomic_write_json, check_output_file
    from ..lgs import draw_overlay, locate_in_recording, member_errors
    from ..lgs.locate import nearest_gt_member
    from ..recording import Recording

    for path in (args.json, args.overlay):  # checked before the work; the JSON is written before the overlay
        if path:
            check_output_file(path)

    rec = Recording(args.recording)
    for w in rec.warnings:
        print(f"screwsight locate: warning: {w}", file=sys.stderr)
    res = locate_in_recording(rec, args.frame, method=args.method, horizontal=args.horizontal)
    frame = rec.by_index(res.frame)
    out = res.to_json()
    out["skipped"] = rec.skipped_json()
    lines = [f"frame {out['frame']}: {res.method}{' (horizontal)' if res.horizontal else ''}: {res.status}"
             f"  ({res.timings_ms.get('total', 0.0):.0f} ms)"]
    if res.ok:
        m = res.member
        lines.append(f"  point [{m.point[0]:.4f}, {m.point[1]:.4f}, {m.point[2]:.4f}] m  direction "
                     f"[{m.direction[0]:.4f}, {m.direction[1]:.4f}, {m.direction[2]:.4f}]  width {m.width_m * 1e3:.1f} mm"
                     f"  ({res.n_points_3d} 3D points, RMS {res.residual_m * 1e3:.1f} mm)")
        gt = rec.ground_truth
        if gt is not None and gt.members:
            g = nearest_gt_member(m, gt.members, frame.T_base_camera)
            if g is not None:
                e = member_errors(m, g, frame.T_base_camera, horizontal=res.horizontal)
                out["ground_truth"] = {"member_id": g.id, **e}
                lines.append(f"  vs ground truth member {g.id}: angle {e['angle_deg']:.3f} deg, lateral "
                             f"{e['lateral_m'] * 1e3:.1f} mm, height {e['height_m'] * 1e3:+.1f} mm")
    if args.json:
        atomic_write_json(args.json, out)
    if args.overlay:
        ov = draw_overlay(frame.load_left(), res)
        ok, buf = cv2.imencode(".png", cv2.cvtColor(ov, cv2.COLOR_RGB2BGR))
        atomic_write_bytes(args.overlay, np.asarray(buf).tobytes())
    print("\n".join(lines))
    if not res.ok:
        print(f"screwsight locate: {res.status}: {res.reason}", file=sys.stderr)
        return EXIT_NOT_FOUND
    return EXIT_OK
