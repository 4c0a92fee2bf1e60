"""Polybot: one visuomotor policy across robot arms (Yang, Sadigh, Finn, CoRL 2023), in MuJoCo."""

import os

# MuJoCo picks its GL backend at import time; headless EGL is the only one that works on a
# machine without a display, so it is the default unless the user chose another.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

from polybot import robots  # noqa: E402  (after MUJOCO_GL)
from polybot.control.env import PolybotEnv, make_env  # noqa: E402

__all__ = ["PolybotEnv", "make_env", "robots", "__version__"]
