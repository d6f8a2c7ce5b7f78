"""Per-frame screw detection time at 640x480 on one core, with baselines from the same run.

Ours (strip warp + seeds + template bank + cross + right-image check) over a
straight pass, against full-frame ``cv2.matchTemplate`` and
``skimage.feature.match_template`` with the same template (the paper's, sized
for 300 mm) on the same frames, and the paper's whole detector (full-frame
matching + Eq. 1 + limited area). Images: the synthetic ray-cast pass of the
tests (a 25 mm member 0.3 m above the camera, heads every 55 mm), so the
figures do not depend on the simulator being installed.

The process is pinned to one CPU, OpenCV runs one thread and BLAS one
(``benchmarks/__main__.py``: a one-core machine's BLAS has one thread; one
pinned to a CPU of a bigger machine keeps a pool sized to the machine, whose
threads then take turns on that CPU). The methods are timed in rounds, each method over
every frame of the pass in each round, so that the machine's load changes hit
all of them alike; the figures are medians over frames and rounds, and beside
them "best": each frame's fastest round, the median over the frames (the load
of a shared machine only adds time; on this project's 2-core VM it moves the
medians by 10-20 % between runs, the best by a few %).

Per frame, ours includes everything done per frame: the strip maps' reuse
check and shift, the remap, seeds, bank NCC, NMS, subpixel peaks, cross
centring, the right image's windows, NCC and triangulation. The maps
themselves are made once per pass (the camera's pose relative to the member
is the same along a straight pass); that set-up is timed separately (first
frame of a fresh detector minus a steady frame) and shown amortised over the
pass's frames, and beside it the cost when every frame needs new maps (a pose
that changes more than the reuse tolerance between frames). The pass is
flown along the member line; a second row gives the line a locator-like
error (0.03 deg in yaw, 0.5 mm aside), so that the camera drifts across it
along the pass as in the experiments (which fly under the true member), and
the maps are remade when the view has moved more than the reuse tolerance.

A last row times ours as ``screwsight run`` calls it (:func:`map_pass`: a
fresh detector and tracker per pass, predicted seeds and the running head
plane from the tracker) on the pass as the PA-10 flies it: each waypoint
through the arm's IK, plus the closed loop's servo error (1e-4 rad per
joint), so that the camera is a fraction of a millimetre and milliradian off
the straight pass and the maps are reused only within the tolerance. Its
frames have more seeds (the predictions) and candidates than the straight
pass's, and their positions need the Gauss-Newton step of
:meth:`StripWarp.locate`; it is the figure to read for the experiments'
passes. Beside it, the whole pass's time per frame, with the fusion and
its look-back and right-image sweeps.
"""

from __future__ import annotations

import os
import time

import numpy as np

#: Frames of the benchmark pass (30 images/m over 0.6 m) and timing rounds.
N_FRAMES = 19
ROUNDS = 9


def _pass(rig, m_true, n: int):
    from screwsight.screws.synthetic import SyntheticScrew, render_member_view, screw_positions_along
    from screwsight.transforms import invert_transform, look_at_rotation, make_transform

    screws = [SyntheticScrew(p, cross_angle_rad=0.4 * i, dark=(i % 5 == 3)) for i, p in
              enumerate(screw_positions_along(m_true, np.arange(-0.55, 0.56, 0.055)))]
    R = look_at_rotation(np.array([0, 0, 1.0]), np.array([1.0, 0, 0]))
    frames = []
    for k, s in enumerate(np.linspace(-0.3, 0.3, n)):
        T = make_transform(R, np.array([s, 0.002, 1.2]))
        L = render_member_view(rig.left, T, m_true, screws, seed=2 * k + 1)
        Rr = render_member_view(rig.right, T @ invert_transform(rig.T_right_left), m_true, screws, seed=2 * k + 2)
        frames.append((T, L, Rr))
    return frames


def _flown_pass(rig, m_true, n: int, servo_error_rad: float = 1e-4, seed: int = 0):
    """The pass as the closed loop flies it: the PA-10's IK of each waypoint, plus its servo error.

    Each waypoint's joints are the planned ones plus N(0, ``servo_error_rad``)
    per joint (the model of :func:`screwsight.pipeline.run_closed_loop`),
    and the image is taken at their forward kinematics: the camera is off the
    straight pass by up to ~0.25 mm and a fraction of a milliradian, so the
    strip maps are reused only where the reuse tolerance allows.
    """
    from screwsight.evaluate._screwpass import SimFrame
    from screwsight.planning import PA10Arm
    from screwsight.screws.synthetic import SyntheticScrew, render_member_view, screw_positions_along
    from screwsight.transforms import invert_transform, look_at_rotation, make_transform

    arm = PA10Arm()
    rng = np.random.default_rng(seed)
    screws = [SyntheticScrew(p, cross_angle_rad=0.4 * i, dark=(i % 5 == 3)) for i, p in
              enumerate(screw_positions_along(m_true, np.arange(-0.55, 0.56, 0.055)))]
    R = look_at_rotation(np.array([0, 0, 1.0]), np.array([1.0, 0, 0]))
    frames, q = [], None
    for k, s in enumerate(np.linspace(-0.3, 0.3, n)):
        r = arm.ik(make_transform(R, np.array([s, 0.002, 1.2])), q_seed=q)
        if not r.ok:
            raise RuntimeError(f"bench_detect: the PA-10 cannot reach waypoint {k} of the benchmark pass")
        q = r.q
        T = arm.fk(arm.clip(q + rng.normal(0.0, servo_error_rad, 7)))
        L = render_member_view(rig.left, T, m_true, screws, seed=2 * k + 1)
        Rr = render_member_view(rig.right, T @ invert_transform(rig.T_right_left), m_true, screws, seed=2 * k + 2)
        frames.append(SimFrame(k, T, L, Rr))
    return frames


def main() -> None:
    import cv2
    from skimage.feature import match_template

    from screwsight.member import MemberEstimate
    from screwsight.screws import ScrewDetector, detect_paper
    from screwsight.screws.template import head_diameter_px, paper_template
    from screwsight.sim.camera import bumblebee2_rig

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    cv2.setNumThreads(1)
    rig = bumblebee2_rig()
    m_true = MemberEstimate(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025)
    yaw = np.radians(0.03)
    m = MemberEstimate(np.array([0.0, 0.0005, 1.5]), np.array([np.cos(yaw), np.sin(yaw), 0.0]), 0.025)
    frames = _pass(rig, m_true, N_FRAMES)
    tpl = paper_template(head_diameter_px(0.008, 0.3, rig.left.fx))

    def ours(det, member, right=True):
        def run(f):
            T, L, R = f
            return det.detect(L, rig.left, T, member, right_gray=R if right else None, rig=rig)
        return run

    det, det_drift = ScrewDetector(), ScrewDetector()
    methods = {
        "ours, left + right check": ours(det, m_true),
        "ours, left only": ours(ScrewDetector(), m_true, right=False),
        "ours, line 0.03 deg off the pass": ours(det_drift, m),
        "ours, new maps every frame": ours(ScrewDetector(reuse_tol_px=-1.0), m_true),
        "cv2.matchTemplate CCORR_NORMED": lambda f: cv2.matchTemplate(f[1].astype(np.float32), tpl,
                                                                      cv2.TM_CCORR_NORMED),
        "cv2.matchTemplate CCOEFF_NORMED": lambda f: cv2.matchTemplate(f[1].astype(np.float32), tpl,
                                                                       cv2.TM_CCOEFF_NORMED),
        "skimage match_template": lambda f: match_template(f[1].astype(np.float32), tpl),
        "paper's detector": lambda f: detect_paper(f[1], rig.left, f[0], m_true),
    }
    from screwsight.screws.mapping import map_pass

    flown = _flown_pass(rig, m_true, N_FRAMES)
    flown_frame_s: list[list[float]] = []
    flown_pass_s: list[float] = []
    flown_maps: list[int] = []

    def flown_round() -> None:
        # As `screwsight run` detects: a fresh detector and tracker per pass
        # (its maps made on the first frame), predicted seeds and the running
        # head plane from the tracker, then the look-back and right-image sweeps.
        d = ScrewDetector()
        t0 = time.perf_counter()
        res = map_pass(flown, rig, m_true, detector=d)
        flown_pass_s.append(time.perf_counter() - t0)
        flown_frame_s.append([fd.seconds for fd in res.frames])
        flown_maps.append(d.maps_made)

    setup, stages = [], []
    times: dict[str, list[float]] = {k: [] for k in methods}
    for f in frames:  # warm-up: every detector has its pass maps
        for fn in methods.values():
            fn(f)
    maps_before, drift_before = det.maps_made, det_drift.maps_made
    for _ in range(ROUNDS):
        for name, fn in methods.items():
            for f in frames:
                t0 = time.perf_counter()
                fn(f)
                times[name].append(time.perf_counter() - t0)
                if name == "ours, left + right check":
                    stages.append(dict(det.last_stages))
        flown_round()
    remade, remade_drift = det.maps_made - maps_before, det_drift.maps_made - drift_before
    # Set-up: the first frame of a fresh detector (it makes the left and right maps), warm process.
    for _ in range(ROUNDS):
        d = ScrewDetector()
        t0 = time.perf_counter()
        ours(d, m_true)(frames[0])
        setup.append(time.perf_counter() - t0)
    med = {k: float(np.median(v) * 1e3) for k, v in times.items()}
    # Each frame's fastest round, the median over the frames: the time without the
    # machine's load (which only ever adds), beside the medians that include it.
    best = {k: float(np.median(np.reshape(v, (ROUNDS, N_FRAMES)).min(axis=0)) * 1e3) for k, v in times.items()}
    p10 = {k: float(np.percentile(v, 10) * 1e3) for k, v in times.items()}
    p90 = {k: float(np.percentile(v, 90) * 1e3) for k, v in times.items()}
    t_setup = float(np.median(setup) * 1e3) - float(np.median(times["ours, left + right check"][::N_FRAMES]) * 1e3)
    found = [len(ours(ScrewDetector(), m_true)(f).candidates) for f in frames]
    ref = med["cv2.matchTemplate CCORR_NORMED"]
    strip = det.strip_for(m, frames[0][0], rig.left, rig.left.size).shape
    print(f"640x480, one CPU (affinity) and one OpenCV thread, pass of {N_FRAMES} frames x {ROUNDS} rounds, "
          f"template {tpl.shape[0]}x{tpl.shape[1]} px, strip {strip} px at {det.res_m * 1e3:.1f} mm/px, "
          f"heads found per frame {min(found)}-{max(found)}")
    print(f"  {'method':<34} {'median':>8} {'p10':>7} {'p90':>7} {'best':>7}   vs full-frame cv2 CCORR_NORMED")
    for k in methods:
        print(f"  {k:<34} {med[k]:7.2f}  {p10[k]:6.2f}  {p90[k]:6.2f}  {best[k]:6.2f} ms   {ref / med[k]:5.2f}x its"
              f" speed ({best['cv2.matchTemplate CCORR_NORMED'] / best[k]:.2f}x best to best)")
    print(f"  ours, per-pass set-up (left and right maps): {t_setup:.2f} ms once, {t_setup / N_FRAMES:.3f} ms per "
          f"frame over the {N_FRAMES}-frame pass; maps made in the {ROUNDS * N_FRAMES} timed frames: {remade} along "
          f"the line, {remade_drift} with the line 0.03 deg off (the camera drifts 0.3 mm across it; new maps "
          f"past {det.reuse_tol_px} px, included in that row)")
    fl = np.array(flown_frame_s) * 1e3  # (rounds, frames)
    print(f"  ours as `screwsight run` calls it, on the pass as the PA-10 flies it (servo error 1e-4 rad per joint):"
          f" per frame median {np.median(fl):.2f} (p10 {np.percentile(fl, 10):.2f}, p90 {np.percentile(fl, 90):.2f},"
          f" mean {fl.mean():.2f}; best of the rounds {np.median(fl.min(axis=0)):.2f}) ms,"
          f" {ref / np.median(fl):.2f}x the speed of full-frame cv2; maps made"
          f" {np.median(flown_maps):.0f} per {N_FRAMES}-frame pass (left and right); the whole pass with its"
          f" look-back and right-image sweeps {np.median(flown_pass_s) * 1e3 / N_FRAMES:.2f} ms per frame")
    keys = list(stages[0].keys())
    print("  ours, median per stage: " + ", ".join(
        f"{k} {np.median([s.get(k, 0.0) for s in stages]) * 1e3:.3f}" for k in keys) + " ms")
    print(f"  ours with the set-up amortised: {med['ours, left + right check'] + t_setup / N_FRAMES:.2f} ms per frame;"
          f" target <= 2 ms on one core")


if __name__ == "__main__":
    main()
