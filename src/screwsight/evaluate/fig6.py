"""``screwsight experiment fig6``: correlation values per lighting (the paper's Fig. 6).

A 1 m pass at 30 images per metre under the scene's central joist, in the
morning, afternoon and night presets. For each image: the paper's ``max_k``
(the maximum of ``TM_CCORR_NORMED`` over the image, the value its Eq. 1 is
relative to) and, for ours, the zero-mean NCC of its best kept candidate.
Writes ``fig6.csv`` and ``fig6.png``.
"""

from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]

LIGHTINGS = ("morning", "afternoon", "night")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ._screwpass import common_arguments

    common_arguments(parser, "30")
    parser.add_argument("--lightings", default=",".join(LIGHTINGS), help="comma-separated presets")


def run(args: argparse.Namespace) -> int:
    import io
    from pathlib import Path

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import atomic_write_bytes, atomic_write_text
    from ..sim.poses import pass_poses
    from ..progress import ProgressBar
    from ._screwpass import PassSimulator, parse_common, parse_lightings, run_methods, sources_label

    # One scene and one rate: the figure plots images of one pass.
    (seed,), (rate,) = parse_common(args, max_scenes=1, max_rates=1)
    lightings = parse_lightings(args.lightings, "--lightings")
    out = Path(args.out)
    rows, sources = [], set()
    sim0 = PassSimulator(seed, lightings[0])
    n = len(pass_poses(sim0.member_gt, rate, 0.3, length_m=args.length))
    sim0.close()
    bar = ProgressBar("fig6", n * len(lightings))
    for light in lightings:
        sim = PassSimulator(seed, light)
        member, src = sim.member(args.member)
        sources.add(src)
        res = run_methods(sim.frames(rate, args.length, progress=bar, flight=args.flight, member=member), sim.rig, member)
        for meth, r in res.items():
            for fd in r.frames:
                best = max((c.score for c in fd.candidates), default=float("nan"))
                rows.append((light, meth, fd.index, fd.max_corr if meth == "paper" else best, len(fd.candidates)))
        sim.close()
    bar.finish()
    atomic_write_text(out / "fig6.csv", "lighting,method,image,correlation,candidates\n" + "".join(
        f"{a},{b},{c},{d:.6g},{e}\n" for a, b, c, d, e in rows))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    colors = {"morning": "tab:orange", "afternoon": "tab:green", "night": "tab:blue"}
    lines = []
    for ax, meth, title in ((axes[0], "paper", "paper: max_k of TM_CCORR_NORMED (Eq. 1's reference)"),
                            (axes[1], "ours", "ours: zero-mean NCC of the best kept candidate")):
        for light in lightings:
            sel = [r for r in rows if r[0] == light and r[1] == meth]
            y = np.array([r[3] for r in sel], dtype=float)
            ax.plot([r[2] for r in sel], y, marker=".", color=colors.get(light), label=light)
            lines.append(f"{meth:5s} {light:9s} mean {np.nanmean(y):.4f}  min {np.nanmin(y):.4f}  max "
                         f"{np.nanmax(y):.4f}  images without a candidate {int(np.sum(~np.isfinite(y)))}")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(f"image number ({rate:g} images along {args.length:g} m)")
        ax.set_ylabel("correlation")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Fig. 6 in the simulator ({args.flight} flight); member: " + sources_label(sources), fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(out / "fig6.png", buf.getvalue())
    print("\n".join(lines))
    print(f"member line: {'; '.join(sorted(sources))}")
    print(f"wrote {out / 'fig6.csv'}, {out / 'fig6.png'}")
    return 0
