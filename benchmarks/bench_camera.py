"""Camera model: speed of rectification and undistortion against OpenCV baselines,
and the accuracy of ``calibrate_stereo`` on synthetic chessboards.

Run: ``.venv/bin/python -m benchmarks bench_camera``. Timings are medians of
repeated runs in this process, quoted with the baseline measured beside them.
"""

from __future__ import annotations

import time

import numpy as np


def _median_ms(fn, repeat: int = 15) -> float:
    fn()  # warm-up (caches, lazy imports)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def bench_rectify() -> None:
    import cv2

    from screwsight.sim.camera import bumblebee2_rig

    rig = bumblebee2_rig()
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (480, 640), dtype=np.uint8)
    right = rng.integers(0, 256, (480, 640), dtype=np.uint8)
    t0 = time.perf_counter()
    rig.rectification_maps()
    build_ms = 1e3 * (time.perf_counter() - t0)
    (mxl, myl), (mxr, myr) = rig.rectification_maps()
    fixed = [cv2.convertMaps(mx, my, cv2.CV_16SC2) for mx, my in ((mxl, myl), (mxr, myr))]

    def fixed_point() -> None:
        for img, (m1, m2) in ((left, fixed[0]), (right, fixed[1])):
            cv2.remap(img, m1, m2, cv2.INTER_LINEAR)

    ours = _median_ms(lambda: rig.rectify(left, right))
    base = _median_ms(fixed_point)
    # sampling error of the fixed-point maps: 1/32 px steps
    v, u = np.mgrid[0:480:4, 0:640:4]
    ramp = np.tile(np.arange(640, dtype=np.float32), (480, 1))
    exact = cv2.remap(ramp, mxl, myl, cv2.INTER_LINEAR)[v, u]
    fx = cv2.remap(ramp, fixed[0][0], fixed[0][1], cv2.INTER_LINEAR)[v, u]
    ok = (mxl[v, u] > 1) & (mxl[v, u] < 638)
    print(f"rectify 640x480 mono pair: float32 maps {ours:.2f} ms, CV_16SC2 maps {base:.2f} ms "
          f"(ratio {ours / base:.2f}); map build {build_ms:.1f} ms once")
    print(f"  CV_16SC2 sampling error vs float32 maps: max {np.abs(fx - exact)[ok].max():.4f} px")


def bench_undistort() -> None:
    import cv2

    from screwsight.sim.camera import bumblebee2_rig

    cam = bumblebee2_rig().left
    v, u = np.mgrid[0:480, 0:640]
    uv = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    ours = _median_ms(lambda: cam.undistort(uv), repeat=5)
    pts = uv.reshape(-1, 1, 2)
    base = _median_ms(lambda: cv2.undistortPoints(pts, cam.K, cam.D, None, None, cam.K), repeat=5)
    err_ours = np.abs(cam.distort(cam.undistort(uv)) - uv).max()
    cv_ideal = cv2.undistortPoints(pts, cam.K, cam.D, None, None, cam.K).reshape(-1, 2)
    err_cv = np.abs(cam.distort(cv_ideal) - uv).max()
    # Ours: cv2.undistortPoints with 20 steps, each point checked, Newton for the ones that fail.
    print(f"undistort all 307200 pixels: ours {ours:.1f} ms, cv2.undistortPoints (5 steps) {base:.1f} ms "
          f"(ratio {ours / base:.2f})")
    print(f"  round-trip error: ours {err_ours:.1e} px, cv2.undistortPoints (default 5 iterations) "
          f"{err_cv:.2f} px")


def bench_calibration(seeds: tuple[int, ...] = (0, 1, 2, 3, 4), n_pairs: int = 12) -> None:
    import cv2

    from screwsight.camera import StereoRig, calibrate_stereo, render_chessboard, synthetic_board_poses
    from screwsight.transforms import make_transform, rotation_about
    import tempfile
    from pathlib import Path

    from screwsight.sim.camera import bumblebee2_rig

    base = bumblebee2_rig()
    T = make_transform(rotation_about(np.array([0.1, 1.0, 0.05]), 0.012), [-0.12, 0.0015, 0.001])
    truth = StereoRig.from_extrinsics(base.left.K, base.left.D, base.right.K, base.right.D, T)
    rows = []
    for seed in seeds:
        with tempfile.TemporaryDirectory() as d:
            folder = Path(d)
            for k, Tb in enumerate(synthetic_board_poses(truth, n_pairs, seed=seed)):
                cv2.imwrite(str(folder / f"L{k:02d}.png"),
                            render_chessboard(truth.left, Tb, supersample=3, noise_sigma=2.0, seed=k))
                cv2.imwrite(str(folder / f"R{k:02d}.png"),
                            render_chessboard(truth.right, truth.T_right_left @ Tb, supersample=3,
                                              noise_sigma=2.0, seed=1000 + k))
            t0 = time.perf_counter()
            cal = calibrate_stereo(sorted(folder.glob("L*.png")), sorted(folder.glob("R*.png")))
            dt = time.perf_counter() - t0
        errs = []
        for got, want in ((cal.rig.left, truth.left), (cal.rig.right, truth.right)):
            errs += [100 * abs(getattr(got, k) / getattr(want, k) - 1) for k in ("fx", "fy", "cx", "cy")]
        b_err = 100 * abs(cal.rig.baseline_m / truth.baseline_m - 1)
        rows.append([max(errs[0:2] + errs[4:6]), max(errs[2:4] + errs[6:8]), b_err,
                     cal.rms_left_px, cal.rms_right_px, cal.rms_stereo_px, dt])
        print(f"  seed {seed}: max |f err| {rows[-1][0]:.3f} %, max |c err| {rows[-1][1]:.3f} %, "
              f"|baseline err| {b_err:.3f} %, RMS L/R/stereo {cal.rms_left_px:.3f}/{cal.rms_right_px:.3f}/"
              f"{cal.rms_stereo_px:.3f} px, calibrate {dt:.2f} s")
    r = np.array(rows)
    print(f"calibration, {n_pairs} synthetic 9x6 pairs (640x480, f 490 px, k1 -0.33, 120 mm baseline, "
          f"noise 2 grey levels), worst of {len(seeds)} seeds: f {r[:, 0].max():.3f} %, c {r[:, 1].max():.3f} %, "
          f"baseline {r[:, 2].max():.3f} %, RMS <= {r[:, 3:6].max():.3f} px (target 0.5 %, 0.3 px)")


def main() -> None:
    bench_rectify()
    bench_undistort()
    bench_calibration()


if __name__ == "__main__":
    main()
