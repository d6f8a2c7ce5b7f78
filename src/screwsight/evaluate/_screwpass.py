"""Shared machinery of the Fig. 6-8 experiments: simulated passes, both detectors, the member.

A pass of ``length_m`` at N images per metre, centred under the middle of the
scene's central joist, camera looking up 0.3 m below the face, flown one of two
ways (:meth:`PassSimulator.poses`): ``arm`` (the default of the commands), the
closed loop's flight: the PA-10's planned pass along the member line the
detectors are given, through its IK and reach, with a seeded servo error, as
:func:`screwsight.pipeline.run_closed_loop` flies it; or ``straight``, the
ideal pass under the true member (:func:`screwsight.sim.poses.pass_poses`).
The member line given to the detectors is the LGS locator's estimate on a
teach frame 1 m below the member when the locator finds it, else the
ground-truth member; every output says which.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..member import MemberEstimate

if TYPE_CHECKING:
    from ..progress import ProgressBar

__all__ = ["SimFrame", "PassSimulator", "common_arguments", "parse_common", "parse_lightings",
           "sources_label"]


@dataclass
class SimFrame:
    """A simulated stereo frame, shaped like a recording's :class:`Frame`."""

    index: int
    T_base_camera: np.ndarray
    left: np.ndarray
    right: np.ndarray

    def load_left(self) -> np.ndarray:
        return self.left

    def load_right(self) -> np.ndarray:
        return self.right


def common_arguments(parser, ipm_default: str) -> None:
    parser.add_argument("--out", default="screwsight-out/experiments", help="folder for the PNG and CSV")
    parser.add_argument("--scenes", default="default",
                        help="comma-separated scene seeds ('default' or integers), default: default")
    parser.add_argument("--images-per-m", default=ipm_default, help=f"comma-separated (default {ipm_default})")
    parser.add_argument("--length", type=float, default=1.0, help="pass length, m (default 1.0, the paper's)")
    parser.add_argument("--flight", choices=("arm", "straight"), default="arm",
                        help="the pass: 'arm' (default) flies the PA-10 along the detectors' member line (the "
                             "closed loop: its IK, reach and servo error); 'straight' the ideal pass under the "
                             "true member (the figures of the sessions before 21 Dec 2026)")
    parser.add_argument("--member", choices=("locate", "gt"), default="locate",
                        help="member line for the detectors: the locator's estimate (default; the truth if it "
                             "finds none) or the ground truth")


def sources_label(sources: Iterable[str]) -> str:
    """Where the member lines came from, short enough for a plot title.

    The full sources (with the locator's reasons) are printed and in the CSV;
    the title keeps each one's head: ``locator (3), ground truth (1)``.
    """
    heads: dict[str, int] = {}
    for src in sources:
        head = src.split(" (")[0]
        heads[head] = heads.get(head, 0) + 1
    return ", ".join(f"{h} ({n})" if len(heads) > 1 else h for h, n in sorted(heads.items()))


def parse_common(args, max_scenes: int | None = None, max_rates: int | None = None) -> tuple[list, list[float]]:
    """The checked ``--scenes`` and ``--images-per-m`` lists of :func:`common_arguments`; checks ``--length``.

    Everything is checked before the first scene is built, so a bad value
    costs nothing and is named (``--images-per-m: 'abc' is not a number``).

    Parameters
    ----------
    args : argparse.Namespace
    max_scenes, max_rates : int, optional
        How many scenes / rates the experiment uses (fig6 and fig8: one scene;
        fig6: one rate); more is an error rather than silently ignored.

    Returns
    -------
    scenes : list of "default" or int
    rates : list of float

    Raises
    ------
    screwsight.commands._args.OptionError
    """
    from ..commands._args import check_number, parse_numbers, parse_seeds

    scenes = parse_seeds(args.scenes, "--scenes", max_items=max_scenes)
    # The simulator's rule (``screwsight simulate --images-per-m``): up to 1000 images per metre.
    rates = parse_numbers(args.images_per_m, "--images-per-m", max_items=max_rates, gt=0.0, le=1000.0)
    check_number(args.length, "--length", gt=0.0, unit="m")
    return scenes, rates


def parse_lightings(text: str, option: str) -> list[str]:
    """A comma-separated list of lighting presets, each checked (:func:`screwsight.sim.lighting.get_preset`)."""
    from ..commands._args import parse_list
    from ..sim.lighting import get_preset

    def preset(name: str) -> str:
        get_preset(name)
        return name

    return parse_list(text, option, preset, what="lighting preset")


class PassSimulator:
    """Renders passes of one scene under one lighting, with a cache of rendered poses.

    Parameters
    ----------
    seed : "default" or int
        Scene.
    lighting : str
        Preset.
    """

    def __init__(self, seed, lighting: str) -> None:
        from ..sim.scene import generate_scene
        from ..sim.world import World

        self.seed = seed
        self.scene = generate_scene(seed)  # checks the seed (a SceneError naming it)
        self.member_gt = self.scene.central_member()
        self.world = World(self.scene, lighting)
        self.rig = self.world.rig
        self.lighting = lighting
        self._cache: dict[tuple, SimFrame] = {}

    def close(self) -> None:
        self.world.close()

    def poses(self, images_per_m: float, length_m: float = 1.0, offset_m: float = 0.3, *,
              flight: str = "straight", member: object = None, servo_error_rad: float = 1e-4) -> list[np.ndarray]:
        """The pass's camera poses ``T_base_camera`` (4, 4), centred under the middle of the true member.

        ``flight="straight"``: :func:`screwsight.sim.poses.pass_poses` under
        the true member (the ideal pass). ``flight="arm"``: the closed loop's
        pass: :func:`screwsight.planning.plan_pass` of the PA-10 along
        ``member`` (the line the detectors are given, e.g. the locator's),
        each waypoint's joints plus N(0, ``servo_error_rad``) per joint (a
        draw seeded by the scene and the rate), imaged at their forward
        kinematics, as :func:`screwsight.pipeline.run_closed_loop` flies it;
        cut where the arm's reach ends.
        """
        if flight == "straight":
            from ..sim.poses import pass_poses

            return pass_poses(self.member_gt, images_per_m, offset_m, length_m=length_m)
        if flight != "arm":
            raise ValueError(f"flight {flight!r}: expected 'straight' or 'arm'")
        import zlib

        from ..planning import PA10Arm
        from ..planning.trajectory import plan_pass

        arm = PA10Arm()
        est = MemberEstimate.from_any(member if member is not None else self.member_gt)
        g = self.member_gt
        lam0 = float(((g.start + g.end) / 2 - est.point) @ est.direction)
        plan = plan_pass(est, arm, offset_m, int(round(images_per_m)),
                         lambda_range=(lam0 - length_m / 2, lam0 + length_m / 2))
        rng = np.random.default_rng(zlib.crc32(f"{self.seed}|{images_per_m:g}".encode()))
        return [arm.fk(arm.clip(q + rng.normal(0.0, servo_error_rad, 7))) for q in plan.joints]

    def frames(self, images_per_m: float, length_m: float = 1.0, offset_m: float = 0.3,
               progress: ProgressBar | None = None, *, flight: str = "straight",
               member: object = None) -> list[SimFrame]:
        """The pass's rendered frames (see :meth:`poses`); a pose rendered before is reused."""
        out = []
        for k, T in enumerate(self.poses(images_per_m, length_m, offset_m, flight=flight, member=member)):
            key = tuple(np.round(T[:3, 3], 6))
            f = self._cache.get(key)
            if f is None:
                cap = self.world.capture(T)
                f = SimFrame(len(self._cache), cap.T_base_camera, cap.left, cap.right)
                self._cache[key] = f
            out.append(SimFrame(k, f.T_base_camera, f.left, f.right))
            if progress is not None:
                progress.step(note=f"{self.lighting} {images_per_m:g}/m")
        return out

    def member(self, mode: str = "locate"):
        """The member line for the detectors and where it came from (``locator`` or ``ground truth``)."""
        if mode == "locate":
            from ..lgs import locate_member
            from ..sim.poses import teach_pose

            T, _ = teach_pose(self.scene, member_id=self.member_gt.id)
            cap = self.world.capture(T)
            # The paper's level-ceiling assumption (its section 3.1): a tilt error of
            # the line would put the far end of a 1 m pass several mm off the head plane.
            res = locate_member(cap.left, cap.right, self.rig, cap.T_base_camera, horizontal=True)
            if res.ok and res.member is not None:
                # The pass is flown under the true member; the locator's line is
                # used only if it is of that member (within 15 mm of its centre
                # line and 15 deg of its direction), else the truth, and said so.
                g = self.member_gt
                e = MemberEstimate.from_any(res.member)
                v = e.point - g.start
                off = float(np.linalg.norm(v - (v @ g.direction) * g.direction))
                ang = float(np.degrees(np.arccos(min(1.0, abs(float(e.direction @ g.direction))))))
                if off <= 0.015 and ang <= 15.0:
                    return res.member, "locator (teach frame 1 m below, level ceiling)"
                return MemberEstimate.from_any(g), (f"ground truth (the locator's line is {off * 1e3:.0f} mm, "
                                           f"{ang:.1f} deg off: another member)")
            return MemberEstimate.from_any(self.member_gt), f"ground truth (locator: {res.status}: {res.reason})"
        return MemberEstimate.from_any(self.member_gt), "ground truth"


def run_methods(frames: Iterable, rig, member, methods=("paper", "ours")) -> dict:
    """Both detectors (and the fusion) on the same frames."""
    from ..screws.mapping import map_pass

    frames = list(frames)
    return {m: map_pass(frames, rig, member, method=m) for m in methods}
