"""fourcnet testbed: terrain, the MuJoCo world, Jackal robots, sensing, trials and logging."""

import os

# dm-control picks an OpenGL backend at import; this package never renders through it, and a
# headless machine would warn about a missing DISPLAY. A user's explicit MUJOCO_GL wins.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "disable"

__version__ = "0.1.0"
