"""Locate against distance: teach views at 0.35-2.0 m, the robust method with the horizontal constraint.

The figures of docs/lgs.md "Limits" (Away from 1 m). For each distance D and
view k of ``--views``: scene ``--scene-base + k`` (``generate_scene``), its
teach pose (``teach_pose(scene, default_rng([k, int(100 D)]), distance_m=D)``:
aimed within 40 mm of a joist near the ceiling's centre), lighting A, B, C in
turn, one capture; each result classified as Table 1 does (``ok``, another
member, 3D off) or ``not_found``. Prints one line per distance, writes every
row as JSON. About 4 min for the default 72 views on one core::

    MUJOCO_GL=egl .venv/bin/python tools/range_sweep.py OUT.json --scene-base 800
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="JSON file of every view's result")
    ap.add_argument("--scene-base", type=int, default=800, help="scene seed of view 0 (800: looked at; 900: held out)")
    ap.add_argument("--views", type=int, default=12, help="views per distance")
    ap.add_argument("--distances", default="0.35,0.5,0.7,1.0,1.4,2.0", help="camera to member face, m")
    args = ap.parse_args()

    import cv2

    from screwsight.evaluate.table1 import capture_teach, classify, joist_spacing
    from screwsight.lgs import locate_member, member_errors

    cv2.setNumThreads(1)
    out = []
    for dist in [float(d) for d in args.distances.split(",")]:
        for k in range(args.views):
            scene, T, mid, cap, rig = capture_teach(args.scene_base + k, np.random.default_rng([k, int(dist * 100)]),
                                                    "ABC"[k % 3], k, distance_m=dist)
            member = scene.ground_truth.member(mid)
            r = locate_member(cap.left, cap.right, rig, T, horizontal=True)
            row = dict(dist=dist, k=k, status=r.status, reason=(r.reason or "")[:200])
            if r.ok:
                e = member_errors(r.member, member, T, horizontal=True)
                row.update(cls=classify(e, joist_spacing(scene)), lat_mm=e["lateral_m"] * 1e3, h_mm=e["height_m"] * 1e3,
                           ang=e["angle_deg"], w_mm=r.member.width_m * 1e3)
            out.append(row)
        rows = [o for o in out if o["dist"] == dist]
        ok = [o for o in rows if o.get("cls") == "ok"]
        lat = f"{np.mean([o['lat_mm'] for o in ok]):.2f}" if ok else "-"
        hh = f"{np.mean([abs(o['h_mm']) for o in ok]):.2f}" if ok else "-"
        print(f"{dist} m: ok {len(ok)}/{len(rows)}, wrong {sum(o.get('cls') not in (None, 'ok') for o in rows)}, "
              f"not_found {sum(o['status'] != 'ok' for o in rows)}; lateral mean {lat} mm, |height| mean {hh} mm",
              flush=True)
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
