"""One locate at 640x480 on one core: ours against the paper's method, same pairs.

Simulated teach views (lighting A, B, C; random scenes and poses as in
Table 1), ``cv2.setNumThreads(1)``; each method is timed on the same stereo
pairs in the same run, median of the repeats, rectification and stereo
included, as wall time and as this process's CPU time (on a machine shared
with other jobs the wall time includes waiting for a core). The methods
alternate repeat by repeat on each pair, so their ratio is measured under
the same load. Target
(issue 4): <= 50 ms for ours.

Six pairs hide the slow tail (views where the member is found only through
the fallbacks, or not at all), so the benchmark also times both methods on
every run of Table 1 (``screwsight experiment table1``, seed 0: 25/20/10
runs of lighting A/B/C, the pairs of :func:`screwsight.evaluate.table1.capture_run`),
the median of three locates per method and pair after a warm-up, the methods
alternating, and reports the distribution: median, p90, max, how many runs
exceed 50 ms, and the slowest runs by name (CPU time, one OpenCV thread).

Figures (21 Dec 2026, ninth session, four runs, the last two on its final main, ``docs/lgs.md`` "Speed"):
ours 28.5-38.8 ms CPU median over the six pairs (all six found), the slowest 38-59 ms, the paper's method
92.8-136.7 ms (0.28-0.34); over Table 1's seed-0 runs median 24-45, p90 42-73, max 64-121 ms (B 4, C 0), 3-20 of
55 over 50 ms. The machine's speed swung 1.7x between runs (the paper's method's median over those runs 77.8,
132.8, 135.7, 85.4 ms): compare the ratios.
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


def _table1_pairs(seed: int = 0):
    """The stereo pairs of every Table 1 run of ``seed``: ``(name, left, right, rig, T_base_camera)``."""
    from screwsight.evaluate.table1 import CASES, capture_run

    out = []
    for case, n in CASES.items():
        for k in range(n):
            L, R, rig, T, *_ = capture_run(case, k, seed)
            out.append((f"{case}{k}", L, R, rig, T))
    return out


def _tail(seed: int = 0, limit_ms: float = 50.0, repeats: int = 3) -> dict:
    """Both methods on every Table 1 run of ``seed`` (median of ``repeats``); the CPU time distribution of each.

    Returns
    -------
    dict
        Per method: ``median``, ``p90``, ``max`` (CPU ms), ``over`` (runs over
        ``limit_ms``), ``n``.
    """
    from screwsight.lgs import locate_member

    pairs = _table1_pairs(seed)
    methods = ("robust", "paper")
    cpu = {m: [] for m in methods}
    wall = {m: [] for m in methods}
    status = {m: [] for m in methods}
    _, L, R, rig, T = pairs[0]
    for method in methods:
        locate_member(L, R, rig, T, method=method, horizontal=True)  # warm-up (maps, caches)
    for _, L, R, rig, T in pairs:
        ts = {m: [] for m in methods}
        cs = {m: [] for m in methods}
        last = {}
        for _ in range(repeats):
            # The methods alternate, so that a change of load hits both alike.
            for method in methods:
                t, c = time.perf_counter(), time.process_time()
                last[method] = locate_member(L, R, rig, T, method=method, horizontal=True).status
                ts[method].append((time.perf_counter() - t) * 1e3)
                cs[method].append((time.process_time() - c) * 1e3)
        for method in methods:
            wall[method].append(float(np.median(ts[method])))
            cpu[method].append(float(np.median(cs[method])))
            status[method].append(last[method])
    res = {}
    print(f"Table 1 runs (seed {seed}, {len(pairs)} pairs, median of {repeats} locates each, CPU ms on 1 core):")
    for method in methods:
        c = np.array(cpu[method])
        res[method] = {"median": float(np.median(c)), "p90": float(np.percentile(c, 90)), "max": float(c.max()),
                       "over": int((c > limit_ms).sum()), "n": len(c)}
        slow = np.argsort(-c)[:8]
        print(f"  {method:6s}: median {res[method]['median']:6.1f}, p90 {res[method]['p90']:6.1f}, max "
              f"{res[method]['max']:6.1f} ms CPU; {res[method]['over']} of {len(c)} over {limit_ms:.0f} ms "
              f"(wall median {np.median(wall[method]):.1f}, max {max(wall[method]):.1f})")
        print("    slowest (CPU ms, status): " + ", ".join(f"{pairs[k][0]} {c[k]:.0f} {status[method][k]}"
                                                      for k in slow))
    print(f"  robust / paper: median CPU {res['robust']['median'] / res['paper']['median']:.2f}, p90 "
          f"{res['robust']['p90'] / res['paper']['p90']:.2f}; every run <= {limit_ms:.0f} ms CPU: "
          f"{'yes' if res['robust']['over'] == 0 else 'no'}")
    return res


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
        print("  per pair (wall / CPU ms, status): "
              + ", ".join(f"{w:.1f}/{c:.1f} {st}" for w, c, st in zip(per_pair[method], per_cpu[method],
                                                                     status[method])))
    worst = max(per_cpu["robust"])
    print(f"robust slowest pair: {worst:.1f} ms CPU ({worst / max(per_cpu['paper']):.2f} of the paper's slowest); "
          f"every pair <= 50 ms CPU: {'yes' if worst <= 50.0 else 'no'}")
    print(f"robust / paper time ratio: wall {res['robust'] / res['paper']:.2f}, CPU "
          f"{res['robust_cpu'] / res['paper_cpu']:.2f} (target: robust <= 50 ms; CPU time is the figure "
          "that a shared, overloaded machine does not inflate)")
    tail = _tail()
    res.update({f"table1_{m}_{k}": v for m, d in tail.items() for k, v in d.items()})
    return res


if __name__ == "__main__":
    main()
