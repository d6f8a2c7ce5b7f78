"""IK time per waypoint of a pass, beside baselines measured in the same run.

The pass is the default scene's (face 1.5 m above the base, 300 mm offset, 30 images
per metre, the full 7-DOF arm). Figures:

- our DLS IK warm-started from the previous waypoint (what ``plan_pass`` does);
- the same IK cold, from the home pose every time;
- scipy ``least_squares`` (trust-region reflective, joint limits as bounds) on the same
  6-D residual from the home pose, as an off-the-shelf reference solver;
- one ``mj_kinematics`` forward kinematics, the unit everything else is built from;
- the whole ``plan_pass`` (walk out, bisect both boundaries).

Ratios, not absolute times, are what to compare: the machine is shared.
"""

from __future__ import annotations

import time

import numpy as np


def _best_of(fn, repeats: int = 3) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    from scipy.optimize import least_squares

    from screwsight.member import MemberEstimate
    from screwsight.planning.ik import PA10Arm, rotation_error_rad
    from screwsight.planning.trajectory import plan_pass

    arm = PA10Arm(dof=7)
    member = MemberEstimate(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025)
    plan = plan_pass(member, arm)
    targets = plan.waypoints
    n = len(targets)

    def warm():
        q = plan.joints[0]
        for T in targets:
            q = arm.ik(T, q_seed=q).q

    def cold():
        for T in targets:
            arm.ik(T)

    def resid(q, T):
        F = arm.fk(q)
        return np.concatenate([T[:3, 3] - F[:3, 3], rotation_error_rad(T[:3, :3], F[:3, :3])])

    lsq_err = []

    def scipy_lsq():
        lsq_err.clear()
        for T in targets:
            r = least_squares(resid, arm.home, args=(T,), bounds=(arm.lower, arm.upper), xtol=1e-12, ftol=1e-12)
            lsq_err.append(np.linalg.norm(r.fun[:3]))

    q0 = arm.home

    def fk100():
        for _ in range(100):
            arm.fk(q0)

    t_warm = _best_of(warm) / n
    t_cold = _best_of(cold) / n
    t_lsq = _best_of(scipy_lsq, repeats=1) / n
    t_fk = _best_of(fk100) / 100
    t_plan = _best_of(lambda: plan_pass(member, arm))
    ours_err = max(plan.pos_err_m)
    print(f"pass: {n} waypoints over {plan.length_m:.3f} m, 7-DOF")
    print(f"  IK warm start (plan_pass)   {t_warm * 1e3:7.3f} ms/waypoint   max position error {ours_err * 1e3:.2e} mm")
    print(f"  IK cold from home           {t_cold * 1e3:7.3f} ms/waypoint   ({t_cold / t_warm:.1f}x warm)")
    print(f"  scipy least_squares (trf)   {t_lsq * 1e3:7.3f} ms/waypoint   ({t_lsq / t_warm:.1f}x warm); "
          f"max position error {max(lsq_err) * 1e3:.2e} mm")
    print(f"  one mj_kinematics FK        {t_fk * 1e6:7.1f} us   (warm IK = {t_warm / t_fk:.0f} FK)")
    print(f"  whole plan_pass             {t_plan * 1e3:7.1f} ms   ({t_plan / t_warm:.0f} warm IKs)")


if __name__ == "__main__":
    main()
