"""The MuJoCo ceiling world: LGS scene, lighting presets, eye-in-hand stereo camera.

Submodules (import them directly; MuJoCo is only loaded by :mod:`.world`):

- :mod:`.camera`   -- :func:`~.camera.bumblebee2_rig`, the simulated BumbleBee2
- :mod:`.scene`    -- :func:`~.scene.generate_scene`: MJCF + ground truth from a seed
- :mod:`.lighting` -- the paper's lighting presets A, B, C, morning, afternoon, night
- :mod:`.sensor`   -- exposure, vignetting, noise and lens distortion of the raw images
- :mod:`.world`    -- :class:`~.world.World`: ``capture(T_base_camera)``
- :mod:`.poses`    -- teach and pass camera poses
- :mod:`.record`   -- :func:`~.record.simulate_recording` (recording format 1)

See ``docs/sim.md``.
"""

__all__: list[str] = []
