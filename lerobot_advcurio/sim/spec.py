"""What every domain of the sim shares: control rate, action units, workspace, feature names.

Plain constants (no MuJoCo): the data, planning and LeRobot-adapter code read them from here, so
importing them costs nothing and one place defines what an action or a state means.
"""

from __future__ import annotations

import math

GYM_ID = "lerobot_advcurio/BinArm-v0"

# Control: 10 steps per simulated second, RoboNet's rate; frames of RoboNet's size (height, width).
FPS = 10
IMAGE_SIZE = (48, 64)
# An action is a delta of the grasp point in [-1, 1] units.
XYZ_PER_UNIT = 0.03  # metres per action unit
YAW_PER_UNIT = 0.1  # radians per action unit
AUTOGRASP_Z = 0.045  # grasp-point height under which autograsp closes the gripper

# Workspace of the grasp point (shared by every domain, so actions mean the same everywhere).
# The bin's inner floor is the table plane z = 0; the inner walls are at |x|, |y| = BIN_HALF.
BIN_HALF = 0.19  # open fingers (grasp point at the workspace edge) stay inside the walls
BIN_WALL_HEIGHT = 0.07
WORKSPACE_LOW = (-0.13, -0.13, 0.012)
WORKSPACE_HIGH = (0.13, 0.13, 0.22)
YAW_LIMIT = math.pi / 2

# One naming scheme for every dataset of the sim's robot (collected, converted with 5-D vectors, and
# recorded by lerobot-rollout / lerobot-record on advcurio_sim): LeRobot's motor names, a position
# suffix for the state and a velocity suffix for the (delta) action, so lerobot-replay can send a
# collected episode's actions to the robot as they are.
STATE_NAMES = ["ee_x.pos", "ee_y.pos", "ee_z.pos", "yaw.pos", "gripper_aperture.pos"]
ACTION_NAMES = ["dx.vel", "dy.vel", "dz.vel", "dyaw.vel", "grip.vel"]
# The action names of datasets collected before (they load and replay the same)
LEGACY_ACTION_NAMES = [n.split(".")[0] for n in ACTION_NAMES]
