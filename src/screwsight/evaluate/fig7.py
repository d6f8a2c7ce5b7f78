"""``screwsight experiment fig7``: TP and FP against images per metre (the paper's Fig. 7).

For each lighting (morning, afternoon, night) and each sampling rate (10-50
images per metre), a 1 m pass under the scene's central joist is simulated;
both detectors run on the same images; the paper's per-image protocol gives
the TP and FP counts (its Fig. 7 plots counts it calls rates), and the fused
3D map gives recall (over the pass's coverage: the member's screws with
the whole head in at least one left image and in at least two of the pass's
images, left or right camera; beside it the recall over every screw in at
least one left image),
precision and position error. With several ``--scenes``
the counts add up over the scenes and the map figures pool their screws.

Writes ``fig7.csv`` (one row per scene, lighting, rate and method, with the
member line's error against the truth: ``member_dz_mm`` etc.) and
``fig7.png``.
"""

from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]

LIGHTINGS = ("morning", "afternoon", "night")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ._screwpass import common_arguments

    common_arguments(parser, "10,20,30,40,50")
    parser.add_argument("--lightings", default=",".join(LIGHTINGS), help="comma-separated presets")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from ..fileio import atomic_write_text
    from ..screws.mapping import evaluate_pass
    from ..sim.poses import pass_poses
    from ..progress import ProgressBar
    from ._screwpass import PassSimulator, parse_common, parse_lightings, run_methods

    scenes, rates = parse_common(args)
    lightings = parse_lightings(args.lightings, "--lightings")
    out = Path(args.out)
    rows = []
    sources = set()
    total = 0
    for seed in scenes:
        sim = PassSimulator(seed, lightings[0])
        total += len(lightings) * sum(len(pass_poses(sim.member_gt, r, 0.3, length_m=args.length)) for r in rates)
        sim.close()
    bar = ProgressBar("fig7", total)
    for seed in scenes:
        for light in lightings:
            sim = PassSimulator(seed, light)
            member, source = sim.member(args.member)
            sources.add(source)
            for rate in rates:
                frames = sim.frames(rate, args.length, progress=bar, flight=args.flight, member=member)
                res = run_methods(frames, sim.rig, member)
                for meth, r in res.items():
                    ev = evaluate_pass(r, sim.scene.ground_truth, sim.rig, member_id=sim.member_gt.id)
                    pi, mp = ev["per_image"], ev["map"]
                    rows.append({"scene": seed, "lighting": light, "images_per_m": rate, "method": meth,
                                 "images": pi["images"], "tp": pi["tp"], "fp": pi["fp"],
                                 "hit_ratio": pi["hit_ratio"], "fp_per_image": pi["fp_per_image"],
                                 "true_screws": mp["true_screws"], "mapped": mp["mapped_screws"],
                                 "matched": mp["matched"], "map_recall": mp["recall"],
                                 "true_in_left": mp["in_one_left_image"]["true_screws"],
                                 "matched_in_left": mp["in_one_left_image"]["matched"],
                                 "map_precision": mp["precision"], "err_median_mm": mp["error_median_mm"],
                                 "err_p95_mm": mp["error_p95_mm"],
                                 "errors_mm": " ".join(f"{e:.3f}" for e in mp["errors_mm"].values()),
                                 "detect_ms_median": float(np.median(r.detect_seconds) * 1e3),
                                 "member": source, "flight": args.flight,
                                 **_member_error(member, sim.member_gt)})
            sim.close()
    keys = list(rows[0].keys())
    bar.finish()
    atomic_write_text(out / "fig7.csv", "\n".join([",".join(keys)] + [
        ",".join(_fmt(r[k]) for k in keys) for r in rows]) + "\n")
    summary = _summary(rows, lightings, rates)
    atomic_write_text(out / "fig7_summary.md", summary)
    _plot(rows, lightings, rates, out / "fig7.png", sources, args.flight)
    print(summary)
    print(f"member line: {'; '.join(sorted(sources))}")
    print(f"wrote {out / 'fig7.csv'}, {out / 'fig7.png'}, {out / 'fig7_summary.md'}")
    return 0


def _member_error(member, gt) -> dict:
    """How far the detectors' member line is from the truth: lateral and vertical offset (mm), angle (deg).

    Recorded per row because a line a few mm too high or low moves the whole
    head plane: a pass can then map no true screw (the multi-scene anomalies).
    """
    import numpy as np

    from ..member import MemberEstimate

    e = MemberEstimate.from_any(member)
    v = e.point - gt.start
    perp = v - (v @ gt.direction) * gt.direction
    lat = np.cross([0.0, 0.0, 1.0], gt.direction)
    lat = lat / np.linalg.norm(lat) if np.linalg.norm(lat) > 0 else np.array([0.0, 1.0, 0.0])
    ang = float(np.degrees(np.arccos(min(1.0, abs(float(e.direction @ gt.direction))))))
    return {"member_lateral_mm": float(perp @ lat) * 1e3, "member_dz_mm": float(perp[2]) * 1e3,
            "member_angle_deg": ang, "member_width_mm": float(e.width_m) * 1e3}


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v).replace(",", ";")


def _pool(rows):
    """Totals over scenes: counts add, map recall/precision pool the screws, errors pool."""
    import numpy as np

    tp = sum(r["tp"] for r in rows)
    fp = sum(r["fp"] for r in rows)
    true = sum(r["true_screws"] for r in rows)
    mapped = sum(r["mapped"] for r in rows)
    matched = sum(r["matched"] for r in rows)
    # precision counts a mapped screw on another true screw as correct; rebuild from per-row precision
    correct = sum(r["map_precision"] * r["mapped"] for r in rows if r["mapped"])
    errs = np.array([float(e) for r in rows for e in r["errors_mm"].split()])
    true2 = sum(r["true_in_left"] for r in rows)
    matched2 = sum(r["matched_in_left"] for r in rows)
    return {"tp": tp, "fp": fp, "recall": matched / true if true else float("nan"),
            "recall2": matched2 / true2 if true2 else float("nan"), "true2": true2, "matched2": matched2,
            "precision": correct / mapped if mapped else float("nan"), "true": true, "matched": matched,
            "mapped": mapped, "med": float(np.median(errs)) if errs.size else float("nan"),
            "p95": float(np.percentile(errs, 95)) if errs.size else float("nan")}


def _summary(rows, lightings, rates) -> str:
    lines = ["| lighting | images/m | method | TP | FP | map recall | recall, >= 1 left image | map precision "
             "| error median mm | error p95 mm |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for light in lightings:
        for rate in rates:
            for meth in ("paper", "ours"):
                sel = [r for r in rows if r["lighting"] == light and r["images_per_m"] == rate and r["method"] == meth]
                if not sel:
                    continue
                p = _pool(sel)
                lines.append(f"| {light} | {rate:g} | {meth} | {p['tp']} | {p['fp']} | {p['recall']:.3f} "
                             f"({p['matched']}/{p['true']}) | {p['recall2']:.3f} ({p['matched2']}/{p['true2']}) "
                             f"| {p['precision']:.3f} | {p['med']:.2f} | {p['p95']:.2f} |")
    return "\n".join(lines) + "\n"


def _plot(rows, lightings, rates, path, sources, flight: str) -> None:
    from ._screwpass import sources_label

    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import atomic_write_bytes

    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    colors = {"morning": "tab:orange", "afternoon": "tab:green", "night": "tab:blue"}
    for light in lightings:
        for meth, ls, mk in (("paper", "--", "s"), ("ours", "-", "o")):
            ps = [_pool([r for r in rows if r["lighting"] == light and r["images_per_m"] == q and r["method"] == meth])
                  for q in rates]
            kw = dict(color=colors.get(light), ls=ls, marker=mk, label=f"{light}, {meth}")
            axes[0, 0].plot(rates, [p["tp"] for p in ps], **kw)
            axes[0, 1].plot(rates, [p["fp"] for p in ps], **kw)
            axes[1, 0].plot(rates, [100 * p["recall"] for p in ps], **kw)
            axes[1, 1].plot(rates, [100 * p["precision"] for p in ps], **kw)
    for ax, t in zip(axes.ravel(), ("TP (hits, per-image protocol)", "FP (false alarms)",
                                    "3D map recall %", "3D map precision %")):
        ax.set_title(t)
        ax.set_xlabel("images per metre")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Fig. 7 in the simulator ({flight} flight): paper (dashed) vs ours (solid); member: "
                 + sources_label(sources), fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
