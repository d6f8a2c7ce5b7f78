"""The locator at the fig7 scenes' teach poses, nudged: 0, +-10, +-20 mm along the camera's x and y.

The teach-pose sweep of docs/lgs.md (step 5): for each scene of SCENES and each
lighting (morning, afternoon, night), the teach pose of ``PassSimulator`` (the
frame ``screwsight experiment fig7`` locates its member from, 1 m below) and 7
nudges of it; prints the 8 statuses per scene and lighting (``ok``, or
``other(N mm)`` for a line N mm off the true member, or ``not_found``), writes
every row as JSON. About 5 min for scenes 1-9 on one core::

    MUJOCO_GL=egl .venv/bin/python tools/teach_sweep.py 1,2,3,4,5,6,7,8,9 OUT.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np

#: (camera axis, offset m) of each pose: the teach pose, then its nudges.
NUDGES = [(0, 0.0), (0, 0.01), (0, -0.01), (1, 0.01), (1, -0.01), (0, 0.02), (1, 0.02), (1, -0.02)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", help="comma-separated scene numbers (PassSimulator's)")
    ap.add_argument("out", help="JSON file of every pose's result")
    args = ap.parse_args()

    from screwsight.evaluate._screwpass import PassSimulator
    from screwsight.lgs import locate_member
    from screwsight.member import MemberEstimate
    from screwsight.sim.poses import teach_pose

    out = []
    for seed in [int(s) for s in args.scenes.split(",")]:
        for light in ["morning", "afternoon", "night"]:
            sim = PassSimulator(seed, light)
            try:
                g = sim.member_gt
                T, _ = teach_pose(sim.scene, member_id=g.id)
                tags = []
                for axis, dx in NUDGES:
                    T2 = T.copy()
                    T2[:3, 3] += T[:3, axis] * dx
                    cap = sim.world.capture(T2)
                    r = locate_member(cap.left, cap.right, sim.rig, cap.T_base_camera, horizontal=True)
                    tag = r.status
                    if r.ok and r.member is not None:
                        v = MemberEstimate.from_any(r.member).point - g.start
                        off = float(np.linalg.norm(v - (v @ g.direction) * g.direction))
                        tag = "ok" if off < 0.015 else f"other({off * 1e3:.0f}mm)"
                    tags.append(tag)
                    out.append({"seed": seed, "light": light, "axis": axis, "dx": dx, "status": tag,
                                "reason": (r.reason or "")[:300]})
                print(seed, light, " ".join(tags), flush=True)
            finally:
                sim.close()
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
