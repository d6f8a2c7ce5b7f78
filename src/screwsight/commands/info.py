"""``screwsight info REC``: what a recording holds.

Prints frames and roles, image size and colour, the calibration (focal
length, principal point, baseline, distortion), the camera's path length, the
stamps' span, whether joint angles and ground truth are present. ``--json``
prints the same as one JSON object (:meth:`Recording.summary`). ``--check``
also reads every image and reports, one line each, the frames whose images
cannot be used (exit code 2 if there are any); without it only the first left
image is read (for the colour), and if it cannot be, that is a warning.

Lines of frames.jsonl that cannot be used (not JSON, a missing key, a pose
that is not rigid, a duplicate index, a truncated last line) are listed under
``skipped`` (and a ``skipped`` row each in the text); the summary is of the
other frames. Warnings about the recording go to stderr; bad input is one line
on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["add_parser", "run", "format_summary"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="summarise a recording (frames, calibration, path, ground truth)")
    p.add_argument("recording", metavar="REC", help="recording folder (format 1)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--check", action="store_true", help="also read every image and report the unusable ones")
    p.set_defaults(func=run)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def format_summary(s: dict[str, Any]) -> str:
    """Human-readable text of :meth:`Recording.summary` (baseline in mm, lengths in m)."""
    rows: list[tuple[str, str]] = [("recording", s["path"])]
    teach = "none" if s["teach_index"] is None else f"frame {s['teach_index']}"
    rows.append(("frames", f"{s['frames']} (teach: {teach}, pass: {s['passes']})"))
    roles = s["roles"]
    if roles["teach"] or roles["pass"]:
        rows.append(("roles", f"teach {roles['teach']}, pass {roles['pass']}, none {roles['none']}"))
    else:
        rows.append(("roles", "none written (frame 0 is the teach frame, the rest the pass)"))
    w, h = s["image_size"]
    color = {"rgb": "RGB", "mono": "mono", None: "colour unknown"}[s["color"]]
    rows.append(("images", f"{w}x{h} px, {color}"))
    cal = s["calibration"]
    for side in ("left", "right"):
        cam = cal[side]
        D = ", ".join(f"{d:.4g}" for d in cam["D"])
        rows.append((
            side,
            f"fx {cam['fx']:.2f}  fy {cam['fy']:.2f}  cx {cam['cx']:.2f}  cy {cam['cy']:.2f} px; "
            f"{cam['distortion_model']} [{D}]",
        ))
    rows.append(("rectified", f"f {cal['f_rect_px']:.2f} px, baseline {cal['baseline_mm']:.2f} mm"))
    for sk in s.get("skipped", []):
        rows.append(("skipped", sk["reason"]))  # the reason names the file, line and frame
    rows.append(("camera path", f"{s['path_length_m']:.3f} m"))
    st = s["stamps"]
    if st["first"] is not None:
        rows.append(("stamps", f"{st['first']:.3f} .. {st['last']:.3f} s (span {st['span_s']:.3f} s)"))
    j = s["joints"]
    if j["frames_with_joints"]:
        dof = "/".join(str(n) for n in j["dof"])
        rows.append(("joints", f"{j['frames_with_joints']} of {s['frames']} frames, {dof} joints"))
    else:
        rows.append(("joints", "none"))
    gt = s["ground_truth"]
    if gt is None:
        rows.append(("ground truth", "none"))
    else:
        scene = " ".join(f"{k}={v}" for k, v in gt["scene"].items())
        rows.append((
            "ground truth",
            f"{_plural(gt['screws'], 'screw')} ({gt['visible_screws']} visible), {_plural(gt['members'], 'member')}"
            + (f"; scene {scene}" if scene else ""),
        ))
    return "\n".join(f"{label:<13}{text}" for label, text in rows)


def run(args: argparse.Namespace) -> int:
    from ..errors import ImageError
    from ..recording import Recording

    rec = Recording(args.recording)
    for w in rec.warnings:
        print(f"screwsight info: warning: {w}", file=sys.stderr)
    # The colour comes from the first readable image; an unreadable one is a
    # warning without --check (the summary is still right), a listed problem with it.
    try:
        summary = rec.summary(read_first_image=not args.check)
    except ImageError as exc:  # without --check: the first left image, read for the colour
        print(f"screwsight info: warning: frame {rec.frames[0].index}: {exc} (colour unknown; --check reads "
              "every image)", file=sys.stderr)
        summary = rec.summary(read_first_image=False)
    bad: list[str] = []
    if args.check:
        for f in rec.frames:
            for load in (f.load_left, f.load_right):
                try:
                    img = load()
                except ImageError as exc:
                    bad.append(f"frame {f.index}: {exc}")
                else:
                    if summary["color"] is None:
                        summary["color"] = "rgb" if img.ndim == 3 else "mono"
        summary["unreadable_images"] = bad
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
        if args.check:
            print(f"{'checked':<13}{2 * len(rec.frames) - len(bad)} of {2 * len(rec.frames)} images readable")
    for b in bad:
        print(f"screwsight info: error: {b}", file=sys.stderr)
    return 2 if bad else 0
