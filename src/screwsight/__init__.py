"""screwsight: find the screws left in an LGS ceiling frame with an eye-in-hand stereo camera.

Subpackages, one concern each:

- :mod:`screwsight.camera`    pinhole and stereo models, rectification, calibration files
- :mod:`screwsight.recording` recording format 1 reader and writer
- :mod:`screwsight.sim`       MuJoCo ceiling world, lighting, camera sensor model
- :mod:`screwsight.lgs`       LGS member detection in 2D and its 3D line
- :mod:`screwsight.planning`  pass trajectory, PA-10 arm model and IK
- :mod:`screwsight.screws`    screw templates, detection, multi-image fusion
- :mod:`screwsight.evaluate`  metrics and the paper's experiments
"""

import os

# MuJoCo picks its GL platform when it is first imported, and several
# subpackages import it (the planner's kinematics, the simulator): headless
# EGL unless the user chose, set before any of them can load it.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
__all__ = ["__version__"]
