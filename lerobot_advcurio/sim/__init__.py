"""MuJoCo bin-arm simulator (domains A and B). Import :mod:`.env` for the gym env (pulls in mujoco)."""

import os

# Headless rendering by default; must be set before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

GYM_ID = "lerobot_advcurio/BinArm-v0"


def __getattr__(name: str):
    # LeRobot's make_robot_from_config looks the robot class up in its config's package.
    if name == "AdvCurioSimRobot":
        from .lerobot_robot import AdvCurioSimRobot

        return AdvCurioSimRobot
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
