"""MuJoCo bin-arm simulator (domains A and B). Import :mod:`.env` for the gym env (pulls in mujoco)."""

import os

# Headless rendering by default; must be set before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

GYM_ID = "lerobot_advcurio/BinArm-v0"
