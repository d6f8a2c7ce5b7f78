"""``screwsight run REC``: locate the member on the teach frame, detect the screws
along the pass, fuse them into a 3D screw map.

Writes the result file of ``docs/recording.md`` (``--json``, atomically),
overlays like the paper's Fig. 9 (``--overlay-dir``), and, when the recording
has ground truth, prints and saves the evaluation (``evaluation`` in the
JSON). A pass frame that cannot be used is skipped and listed under
``skipped``; the run goes on. No usable teach frame (none in the recording,
or its line skipped) is bad input: exit code 2, one line naming frames.jsonl.
No member found on the teach frame: exit code 3 with the reason on stderr and
in the JSON.
"""

from __future__ import annotations

import argparse
import sys
import time

__all__ = ["add_parser", "run", "HEAD_DIAMETER_MAX_M"]

#: Largest ``--head-diameter``: a drywall screw's head is about 8 mm; past
#: 50 mm it is no screw, and its template would outgrow the member's strip.
HEAD_DIAMETER_MAX_M = 0.05


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="locate the member, detect the screws along the pass, map them in 3D")
    p.add_argument("recording", metavar="REC", help="recording folder (format 1) with a teach frame and a pass")
    p.add_argument("--method", choices=("ours", "paper"), default="ours",
                   help="screw detector: ours (default) or the paper's (one template, Eq. 1)")
    p.add_argument("--locate-method", choices=("robust", "paper"), default="robust",
                   help="LGS locator on the teach frame (default robust)")
    p.add_argument("--not-level", action="store_true",
                   help="do not assume a level ceiling when locating (by default the member's direction is "
                        "made horizontal, the paper's assumption: a tilt error would move the far end of the "
                        "pass off the screw-head plane)")
    p.add_argument("--member", metavar="JSON",
                   help="use this member instead of locating it: a `screwsight locate --json` result file "
                        "(or any JSON with a 'member' object: point, direction, width)")
    p.add_argument("--head-diameter", type=float, default=0.008, metavar="M",
                   help=f"screw head diameter, metres, in (0, {HEAD_DIAMETER_MAX_M:g}] (default 0.008)")
    p.add_argument("--json", metavar="OUT", help="write the result JSON here")
    p.add_argument("--overlay-dir", metavar="DIR", help="write one overlay PNG per pass frame here")
    p.set_defaults(func=run)


def _not_found(args: argparse.Namespace, reason: str, extra: dict | None = None) -> int:
    from ..cli import EXIT_NOT_FOUND
    from ..fileio import atomic_write_json

    out = {"status": "not_found", "reason": reason, "member": None, "frames": [], "screws": []}
    out.update(extra or {})
    if args.json:
        atomic_write_json(args.json, out)
    print(f"screwsight run: not_found: {reason}", file=sys.stderr)
    return EXIT_NOT_FOUND


def run(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from ..cli import EXIT_OK
    from ..fileio import atomic_write_bytes, atomic_write_json, check_output_dir, check_output_file
    from ..lgs import locate_in_recording
    from ..recording import Recording
    from ..screws.mapping import evaluate_pass, map_pass
    from ..screws.overlay import draw_detections
    from ..screws.strip import strip_polygon_px
    from ._args import check_number

    # Before anything is read: a head of 0 or less has no template (an IndexError deep in the detector).
    check_number(args.head_diameter, "--head-diameter", gt=0.0, le=HEAD_DIAMETER_MAX_M, unit="m")
    t_start = time.perf_counter()
    # Where the results go, checked before the work that makes them.
    if args.json:
        check_output_file(args.json)
    if args.overlay_dir:
        check_output_dir(args.overlay_dir)
    # A frame line that cannot be used is skipped and listed, the run goes on (issue 6).
    rec = Recording(args.recording)
    for w in rec.warnings:
        print(f"screwsight run: warning: {w}", file=sys.stderr)
    if args.member:
        from ..member import NoMemberError, load_member_json

        try:
            member = load_member_json(args.member)
        except NoMemberError as exc:
            return _not_found(args, str(exc))
        loc_info = {"source": str(args.member)}
        loc_frame = None
    else:
        # No usable teach frame raises RecordingError: bad input, exit 2.
        loc = locate_in_recording(rec, method=args.locate_method, horizontal=not args.not_level)
        if not loc.ok or loc.member is None:
            return _not_found(args, f"no member on the teach frame {rec.teach.index}: {loc.reason}",
                              {"locate": loc.to_json()})
        if not loc.member.width_m > 0:
            # The paper's locator, its nearest group one edge: a line, but no face to bound the strip.
            return _not_found(args, f"the {loc.method} locator measured no face width on the teach frame "
                                    f"{rec.teach.index} (one edge): no strip to detect screws on",
                              {"locate": loc.to_json()})
        member = loc.member
        loc_frame = loc.frame
        loc_info = {"frame": loc.frame, "method": loc.method, "segment_px": loc.to_json()["segment_px"]}
    passes = rec.passes
    n = len(passes)

    from ..progress import ProgressBar

    res = map_pass(passes, rec.rig, member, method=args.method, head_diameter_m=args.head_diameter,
                   progress=ProgressBar("detecting", n).update)
    out: dict = {
        "status": "ok",
        "member": member.to_json(),
        "locate": loc_info,
        "method": args.method,
        "frames": [{"index": fd.index, "candidates": [c.to_dict() for c in fd.candidates],
                    "rejected": len(fd.outside), "max_corr": fd.max_corr,
                    "detect_ms": round(fd.seconds * 1e3, 3)} for fd in res.frames],
        "screws": [s.to_dict() for s in res.screws],
        "coverage": res.coverage_json(),
        "skipped": rec.skipped_json() + res.skipped,
    }
    secs = res.detect_seconds
    out["timings"] = {"detect_ms_median": float(np.median(secs) * 1e3) if secs.size else None,
                      "total_s": None}
    lines = [f"member: point [{member.point[0]:.4f}, {member.point[1]:.4f}, {member.point[2]:.4f}] m, "
             f"width {member.width_m * 1e3:.1f} mm "
             + (f"(located on teach frame {loc_frame})" if loc_frame is not None else f"(from {args.member})"),
             f"{args.method}: {len(res.frames)} pass frames, {sum(len(f.candidates) for f in res.frames)} candidates, "
             f"{len(res.screws)} screws mapped"
             + "".join(f", complete from {c['from_m']:+.3f} to {c['to_m']:+.3f} m along the member"
                       for c in out["coverage"])
             + (f", {len(out['skipped'])} frames skipped" if out["skipped"] else "")]
    for s in out["skipped"]:
        what = f"line {s['line']}" if s["index"] is None else f"frame {s['index']}"
        lines.append(f"  skipped {what}: {s['reason']}")
    gt = rec.ground_truth
    ev = None
    if gt is not None and gt.screws:
        ev = evaluate_pass(res, gt, rec.rig)
        out["evaluation"] = ev
        pi, mp = ev["per_image"], ev["map"]
        lines.append(f"  per image (paper's protocol): TP {pi['tp']}, FP {pi['fp']}, "
                     f"hit ratio {pi['hit_ratio']:.3f} over {pi['screw_views']} screw views")
        lines.append(f"  3D map vs truth (member {ev['member_id']}): recall {mp['recall']:.3f} "
                     f"({mp['matched']}/{mp['true_screws']}), precision {mp['precision']:.3f}, error median "
                     f"{mp['error_median_mm']:.2f} mm, p95 {mp['error_p95_mm']:.2f} mm")
    out["timings"]["total_s"] = round(time.perf_counter() - t_start, 3)
    # The result file first: the overlays are for a person to look at, the map is what the robot needs.
    if args.json:
        atomic_write_json(args.json, out)
    if args.overlay_dir:
        from pathlib import Path

        from ..evaluate.metrics import project_screws

        d = Path(args.overlay_dir)
        frames = {f.index: f for f in passes}
        for fd in res.frames:
            f = frames[fd.index]
            try:
                img = f.load_left()
            except Exception:  # noqa: BLE001 - the frame was readable moments ago; skip its overlay only
                continue
            poly = strip_polygon_px(member, f.T_base_camera, rec.rig.left)
            gt_uv = labels = None
            if gt is not None and gt.screws:
                vis = [s for s in gt.screws if s.visible]
                uv, _, inv = project_screws(np.array([s.position for s in vis]).reshape(-1, 3),
                                            np.array([s.head_diameter for s in vis]), rec.rig.left, f.T_base_camera)
                gt_uv, labels = uv[inv], [str(s.id) for s, ok in zip(vis, inv) if ok]
            ov = draw_detections(img, fd, polygon=poly, gt_uv=gt_uv, gt_labels=labels,
                                 title=f"frame {fd.index}  {args.method}")
            ok, buf = cv2.imencode(".png", ov)
            atomic_write_bytes(d / f"frame_{fd.index:06d}.png", np.asarray(buf).tobytes())
    print("\n".join(lines))
    return EXIT_OK
