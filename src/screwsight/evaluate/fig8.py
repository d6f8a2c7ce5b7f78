"""``screwsight experiment fig8``: detections per screw over a 10-screw pass (the paper's Fig. 8).

One lighting (default morning, the site's), passes of 10-50 images per metre
under the scene's central joist; for the ten screws of the member nearest
the middle of the pass (the paper's ten), the number of images each was hit
in by the paper's per-image protocol, for both detectors. Writes
``fig8.csv`` and ``fig8.png``.
"""

from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ._screwpass import common_arguments

    common_arguments(parser, "10,20,30,40,50")
    parser.add_argument("--lighting", default="morning", help="preset (default morning)")


def run(args: argparse.Namespace) -> int:
    import io
    from pathlib import Path

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..evaluate.metrics import score_pass
    from ..fileio import atomic_write_bytes, atomic_write_text
    from ..sim.poses import pass_poses
    from ..progress import ProgressBar
    from ._screwpass import PassSimulator, parse_common, run_methods, sources_label
    from ..commands._args import option_context
    from ..sim.lighting import get_preset

    # One scene: the figure follows ten screws of one member.
    (seed,), rates = parse_common(args, max_scenes=1)
    with option_context("--lighting"):
        get_preset(args.lighting)
    out = Path(args.out)
    sim = PassSimulator(seed, args.lighting)
    member, src = sim.member(args.member)
    g = sim.member_gt
    mid = 0.5 * (g.start + g.end)
    mine = [s for s in sim.scene.ground_truth.screws_on(g.id) if s.visible]
    ten = sorted(sorted(mine, key=lambda s: abs(float((s.position - mid) @ g.direction)))[:10],
                 key=lambda s: float((s.position - g.start) @ g.direction))
    bar = ProgressBar("fig8", sum(len(pass_poses(g, r, 0.3, length_m=args.length)) for r in rates))
    counts = {}
    for rate in rates:
        res = run_methods(sim.frames(rate, args.length, progress=bar, flight=args.flight, member=member), sim.rig, member)
        for meth, r in res.items():
            ps = score_pass(r.frames, r.poses, sim.rig.left, sim.scene.ground_truth.screws, g.id)
            counts[(meth, rate)] = [ps.detections.get(s.id, 0) for s in ten]
    sim.close()
    bar.finish()
    atomic_write_text(out / "fig8.csv", "method,images_per_m," + ",".join(f"screw{k}" for k in range(1, 11))
                      + "\n" + "".join(f"{m},{q:g}," + ",".join(str(c) for c in v) + "\n"
                                       for (m, q), v in counts.items()))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    w = 0.8 / len(rates)
    for ax, meth in zip(axes, ("paper", "ours")):
        for k, rate in enumerate(rates):
            ax.bar(np.arange(1, 11) + (k - (len(rates) - 1) / 2) * w, counts[(meth, rate)], w, label=f"{rate:g}/m")
        ax.set_title(f"{meth}: images in which each screw was hit ({args.lighting})", fontsize=9)
        ax.set_xlabel("screw (along the pass)")
        ax.set_xticks(np.arange(1, 11))
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel("detections")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"Fig. 8 in the simulator ({args.flight} flight); member: {sources_label([src])}", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(out / "fig8.png", buf.getvalue())
    for (m, q), v in counts.items():
        print(f"{m:5s} {q:4g}/m  " + " ".join(f"{c:3d}" for c in v))
    print(f"screws (GT ids): {' '.join(str(s.id) for s in ten)}; member line: {src}")
    print(f"wrote {out / 'fig8.csv'}, {out / 'fig8.png'}")
    return 0
