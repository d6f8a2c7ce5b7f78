"""One locate at 640x480 on one core: ours against the paper's method, same pairs.

Simulated teach views (lighting A, B, C; random scenes and poses as in
Table 1), ``cv2.setNumThreads(1)``; each method is timed on the same stereo
pairs in the same run, median of the repeats, rectification and stereo
included, as wall time and as this process's CPU time (on a machine shared
with other jobs the wall time includes waiting for a core). The methods
alternate repeat by repeat on each pair, so their ratio is measured under
the same load. Target
(issue 4): <= 50 ms for ours.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["main"]


def _pairs(n: int = 6):
    from screwsight.sim.poses import teach_pose
    from screwsight.sim.scene import generate_scene
    from screwsight.sim.world import World

    out = []
    for k in range(n):
        scene = generate_scene(500 + k)
        T, _ = teach_pose(scene, np.random.default_rng(k), distance_m=1.0)
        w = World(scene, lighting="ABC"[k % 3])
        try:
            c = w.capture(T)
            out.append((c.left, c.right, T, w.rig))
        finally:
            w.close()
    return out


def main(repeats: int = 5) -> dict:
    import cv2

    from screwsight.lgs import locate_member

    cv2.setNumThreads(1)
    pairs = _pairs()
    methods = ("robust", "paper")
    res = {}
    per_pair = {m: [] for m in methods}
    per_cpu = {m: [] for m in methods}
    parts: dict[str, dict[str, list[float]]] = {m: {} for m in methods}
    status: dict[str, list[str]] = {m: [] for m in methods}
    for L, R, T, rig in pairs:
        for method in methods:
            locate_member(L, R, rig, T, method=method, horizontal=True)  # warm-up (maps, caches)
        ts = {m: [] for m in methods}
        cs = {m: [] for m in methods}
        last = {m: "" for m in methods}
        # The two methods alternate repeat by repeat, so that a change of the
        # machine's load hits both alike and their ratio stays meaningful.
        for _ in range(repeats):
            for method in methods:
                t, c = time.perf_counter(), time.process_time()
                r = locate_member(L, R, rig, T, method=method, horizontal=True)
                ts[method].append((time.perf_counter() - t) * 1e3)
                cs[method].append((time.process_time() - c) * 1e3)
                last[method] = r.status
                for k, v in r.timings_ms.items():
                    parts[method].setdefault(k, []).append(v)
        for method in methods:
            per_pair[method].append(float(np.median(ts[method])))
            per_cpu[method].append(float(np.median(cs[method])))
            status[method].append(last[method])
    for method in methods:
        res[method] = float(np.median(per_pair[method]))
        res[method + "_cpu"] = float(np.median(per_cpu[method]))
        breakdown = ", ".join(f"{k} {np.median(v):.1f}" for k, v in parts[method].items() if k != "total")
        print(f"locate {method:6s}: median wall {res[method]:6.1f} ms, CPU {res[method + '_cpu']:6.1f} ms per "
              f"640x480 pair on 1 core (max wall over pairs {max(per_pair[method]):.1f} ms; wall parts: {breakdown})")
        print(f"  per pair (wall / CPU ms, status): "
              + ", ".join(f"{w:.1f}/{c:.1f} {st}" for w, c, st in zip(per_pair[method], per_cpu[method],
                                                                     status[method])))
    worst = max(per_cpu["robust"])
    print(f"robust slowest pair: {worst:.1f} ms CPU ({worst / max(per_cpu['paper']):.2f} of the paper's slowest); "
          f"every pair <= 50 ms CPU: {'yes' if worst <= 50.0 else 'no'}")
    print(f"robust / paper time ratio: wall {res['robust'] / res['paper']:.2f}, CPU "
          f"{res['robust_cpu'] / res['paper_cpu']:.2f} (target: robust <= 50 ms; CPU time is the figure "
          "that a shared, overloaded machine does not inflate)")
    return res


if __name__ == "__main__":
    main()
