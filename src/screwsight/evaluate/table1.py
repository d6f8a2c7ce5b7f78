"""``screwsight experiment table1``: the paper's Table 1 in the simulator.

Protocol (paper section 3.1, Table 1): lighting cases A (25 runs), B (20) and
C (10); in each run a fresh random ceiling (:func:`screwsight.sim.scene.generate_scene`
with a new seed), the camera about 1 m below a joist at a random pose
(:func:`screwsight.sim.poses.teach_pose`: tilt up to 10 deg, any roll, the
aim up to 40 mm beside the member, distance +-10 %), one stereo capture, and
both methods on the same pair, with the paper's horizontal constraint.

Errors (:func:`screwsight.lgs.member_errors`): the angle between the
estimated and the true direction projected on the floor plane (the paper's
figure), and at the point of the estimated line nearest the viewing ray of
the image centre, the lateral (horizontal) distance to the true centre line
and the height difference (signed; the table gives the mean of absolute
values). A run where a method finds nothing, another member (lateral
error over half the joist spacing, or direction more than 20 deg off: a
carrying channel across the joists; ``wrong_member``), or the target's 2D
line with a 3D line off its face by more than the LGS frame's depth (the
joist's 19 mm plus the carrying channel's 38 mm it hangs from: a line higher
than that is in the void or on the slab, not on the member;
``wrong_height``), is left out of the error columns; the ``found`` column
counts the runs averaged, ``3D off`` the ``wrong_height`` runs.

Outputs in ``--out``: ``table1.csv`` (one row per run and method),
``table1.md`` (the table beside the paper's figures), both written
atomically; a progress bar on stderr.
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path

import numpy as np

from ..sim.scene import CARRYING_DEPTH_M, JOIST_DEPTH_M

__all__ = ["add_arguments", "run", "parse_cases", "CASES", "PAPER", "WRONG_MEMBER_DEG", "WRONG_HEIGHT_M", "capture_run",
           "capture_teach", "classify", "joist_spacing", "run_case", "summarise", "format_markdown"]

#: Case -> number of runs in the paper.
CASES = {"A": 25, "B": 20, "C": 10}
#: The paper's Table 1: case -> (AVG, SD) of the angle error, degrees.
PAPER = {"A": (1.9, 0.7), "B": (2.4, 1.6), "C": (1.8, 0.4)}
METHODS = ("robust", "paper")
#: An estimate more than this far off in angle is another member (a carrying
#: channel across the joists), not an error of the target's direction.
WRONG_MEMBER_DEG = 20.0
#: A line whose height at the image centre is off the target's face by more
#: than the depth of the LGS frame there (the joist, 19 mm, and the carrying
#: channel above it, 38 mm) is not on the member at all: the void or the slab
#: above it (or a phantom below), whatever its 2D line.
WRONG_HEIGHT_M = JOIST_DEPTH_M + CARRYING_DEPTH_M
CSV_FIELDS = ("case", "run", "scene_seed", "member_id", "method", "status", "angle_deg", "lateral_mm",
              "height_mm", "width_mm", "n_points_3d", "time_ms", "reason")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="screwsight-out/table1", help="output folder (default %(default)s)")
    p.add_argument("--runs-scale", type=float, default=1.0, metavar="F",
                   help="scale the paper's 25/20/10 runs (e.g. 0.2 for a quick look)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="base seed of scenes and poses, >= 0 (default 0)")
    p.add_argument("--cases", default="ABC", help="which cases, letters of ABC (default ABC)")


def parse_cases(text: str) -> list[str]:
    """The ``--cases`` letters (any of A, B, C, in any case; commas and spaces ignored), in order, once each.

    Raises
    ------
    screwsight.commands._args.OptionError
        No case, or a letter that is no case (it would be silently dropped,
        leaving an empty table).
    """
    from ..commands._args import OptionError

    letters = [c for c in str(text).upper() if c not in ", "]
    bad = sorted({c for c in letters if c not in CASES})
    if bad or not letters:
        raise OptionError(f"--cases {text!r}: expected some of the letters {''.join(CASES)} (e.g. AC)"
                          + (f", not {', '.join(repr(c) for c in bad)}" if bad else ""))
    return list(dict.fromkeys(letters))


def joist_spacing(scene) -> float:
    """The joist spacing (m) a generated scene was made with (303 mm where it does not say): what
    :func:`classify` needs to tell the target from its neighbour."""
    return float(scene.params.get("joist_spacing_m", 0.303)) if isinstance(scene.params, dict) else 0.303


def capture_teach(scene_seed: int, rng: np.random.Generator, lighting: str, noise_seed: int,
                  distance_m: float = 1.0):
    """A fresh scene's teach view: ``generate_scene(scene_seed)``, its teach pose drawn from ``rng`` at
    ``distance_m`` (:func:`screwsight.sim.poses.teach_pose`), one capture under ``lighting``.

    Returns
    -------
    scene : Scene
    T_base_camera : ndarray, shape (4, 4)
    member_id : int
        The target joist.
    capture : Capture
    rig : StereoRig
    """
    from ..sim.poses import teach_pose
    from ..sim.scene import generate_scene
    from ..sim.world import World

    scene = generate_scene(scene_seed)
    T, mid = teach_pose(scene, rng, distance_m=distance_m)
    world = World(scene, lighting=lighting, noise_seed=noise_seed)
    try:
        return scene, T, mid, world.capture(T), world.rig
    finally:
        world.close()


def capture_run(case: str, k: int, seed: int):
    """The stereo pair of run ``k`` of ``case``: a fresh scene, a teach pose, one capture (:func:`capture_teach`).

    Returns
    -------
    left, right : ndarray, shape (H, W, 3), uint8
        Raw stereo pair.
    rig : StereoRig
    T_base_camera : ndarray, shape (4, 4)
    member : screwsight.groundtruth.Member
        The target joist.
    spacing_m : float
        The scene's joist spacing.
    scene_seed, member_id : int
    """
    ci = "ABC".index(case)
    scene_seed = 1000 * (seed + 1) + 100 * ci + k
    scene, T, mid, cap, rig = capture_teach(scene_seed, np.random.default_rng([seed, ci, k]), case, seed)
    member = scene.ground_truth.member(mid)
    return cap.left, cap.right, rig, T, member, joist_spacing(scene), scene_seed, mid


def classify(errors: dict[str, float], spacing_m: float) -> str:
    """``ok``, ``wrong_member`` or ``wrong_height`` for the errors of a line found (:func:`member_errors`).

    ``wrong_member``: lateral error over half the joist spacing or the
    direction more than :data:`WRONG_MEMBER_DEG` off (another member, a
    carrying channel); ``wrong_height``: the target's 2D line, but the 3D
    line more than :data:`WRONG_HEIGHT_M` above or below its face.
    """
    if errors["lateral_m"] > 0.5 * spacing_m or errors["angle_deg"] > WRONG_MEMBER_DEG:
        return "wrong_member"
    if abs(errors["height_m"]) > WRONG_HEIGHT_M:
        return "wrong_height"
    return "ok"


def run_case(case: str, n_runs: int, seed: int, progress=None) -> list[dict]:
    """Run one lighting case; one dict per run and method (CSV_FIELDS)."""
    import cv2

    from ..lgs import locate_member, member_errors

    rows = []
    for k in range(n_runs):
        left, right, rig, T, member, spacing, scene_seed, mid = capture_run(case, k, seed)
        for method in METHODS:
            cv2.setNumThreads(1)
            res = locate_member(left, right, rig, T, method=method, horizontal=True)
            row = {"case": case, "run": k, "scene_seed": scene_seed, "member_id": mid, "method": method,
                   "status": res.status, "angle_deg": "", "lateral_mm": "", "height_mm": "", "width_mm": "",
                   "n_points_3d": res.n_points_3d, "time_ms": round(res.timings_ms.get("total", 0.0), 1),
                   "reason": res.reason or ""}
            if res.ok:
                e = member_errors(res.member, member, T, horizontal=True)
                row.update(angle_deg=round(e["angle_deg"], 5), lateral_mm=round(e["lateral_m"] * 1e3, 3),
                           height_mm=round(e["height_m"] * 1e3, 3), width_mm=round(res.member.width_m * 1e3, 2),
                           status=classify(e, spacing))
            rows.append(row)
        if progress:
            progress(case)
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """Per case and method: found, 3D off (``wrong_height``), angle AVG / SD / max, lateral and |height| means."""
    out = []
    for case in CASES:
        for method in METHODS:
            sel = [r for r in rows if r["case"] == case and r["method"] == method]
            if not sel:
                continue
            ok = [r for r in sel if r["status"] == "ok"]
            a = np.array([float(r["angle_deg"]) for r in ok])
            lat = np.array([float(r["lateral_mm"]) for r in ok])
            h = np.array([float(r["height_mm"]) for r in ok])
            t = np.array([float(r["time_ms"]) for r in sel])

            def f(x, fn):
                return float(fn(x)) if len(x) else float("nan")

            out.append({"case": case, "method": method, "runs": len(sel), "found": len(ok),
                        "off_3d": sum(r["status"] == "wrong_height" for r in sel),
                        "angle_avg": f(a, np.mean), "angle_sd": f(a, lambda x: np.std(x, ddof=1) if len(x) > 1 else 0.0),
                        "angle_max": f(a, np.max), "lateral_mean": f(lat, np.mean), "lateral_max": f(lat, np.max),
                        "height_mean_abs": f(np.abs(h), np.mean), "height_mean": f(h, np.mean),
                        "time_median": f(t, np.median),
                        "paper_avg": PAPER[case][0], "paper_sd": PAPER[case][1]})
    return out


def format_markdown(summary: list[dict], seed: int, scale: float) -> str:
    lines = [
        f"# Table 1 in the simulator (seed {seed}, runs x{scale:g})",
        "",
        "Angle error with the horizontal constraint (deg), lateral and height error at the image centre (mm).",
        "",
        "| case | method | found | 3D off | angle AVG | angle SD | angle max | paper AVG / SD | lateral mean "
        "| lateral max | \\|height\\| mean | height mean (signed) | median time ms |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in summary:
        lines.append(
            f"| {s['case']} | {s['method']} | {s['found']}/{s['runs']} | {s['off_3d']} | {s['angle_avg']:.3f} "
            f"| {s['angle_sd']:.3f} "
            f"| {s['angle_max']:.3f} | {s['paper_avg']:.1f} / {s['paper_sd']:.1f} | {s['lateral_mean']:.2f} "
            f"| {s['lateral_max']:.2f} | {s['height_mean_abs']:.2f} | {s['height_mean']:+.2f} | {s['time_median']:.0f} |")
    lines += ["", "Errors average over the runs where the method found the target member: lateral error under half "
              "the joist spacing, direction within 20 deg (else another member) and height within "
              f"{WRONG_HEIGHT_M * 1e3:.0f} mm, the LGS frame's depth (else the void or the slab above it); `found` "
              "counts them, `3D off` the runs whose 2D line was the target's but whose 3D line was not on it."]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from ..commands._args import check_number
    from ..fileio import atomic_write_text
    from ..progress import ProgressBar

    cases = parse_cases(args.cases)
    check_number(args.runs_scale, "--runs-scale", gt=0.0)
    # The scene and pose seeds derive from it and must be non-negative too.
    check_number(args.seed, "--seed", ge=0)
    n = {c: max(1, int(round(CASES[c] * args.runs_scale))) for c in cases}
    bar = ProgressBar("table1", sum(n.values()))

    def progress(label: str) -> None:
        bar.step(note=f"case {label}")

    out = Path(args.out)
    rows: list[dict] = []
    for c in cases:
        rows += run_case(c, n[c], args.seed, progress)
        # Write what is done so far: an interrupted run keeps its rows.
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=CSV_FIELDS)
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(out / "table1.csv", buf.getvalue())
    summary = summarise(rows)
    md = format_markdown(summary, args.seed, args.runs_scale)
    atomic_write_text(out / "table1.md", md)
    print(md)
    print(f"wrote {out / 'table1.csv'} and {out / 'table1.md'}")
    return 0
