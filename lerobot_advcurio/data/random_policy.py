"""RoboNet's random collection policy, in the sim's action units."""

from __future__ import annotations

import math

import numpy as np

from lerobot_advcurio.sim.spec import XYZ_PER_UNIT, YAW_PER_UNIT

# RoboNet: Gaussian deltas with std 0.035 m (x, y), 0.08 m (z), pi/18 rad (yaw); autograsp decides
# the gripper, so the grip component is only noise (used when the env runs without autograsp).
ROBONET_STD_M = (0.035, 0.035, 0.08)
ROBONET_STD_YAW = math.pi / 18


class RandomPolicy:
    """``observation -> action``: independent Gaussian deltas each step, reseeded per episode."""

    def __init__(self, seed: int = 0):
        self.std = np.array([*(s / XYZ_PER_UNIT for s in ROBONET_STD_M), ROBONET_STD_YAW / YAW_PER_UNIT, 1.0])
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        # Offset so the policy's stream differs from the env's stream seeded with the same number.
        self.rng = np.random.default_rng(None if seed is None else [seed, 7])

    def __call__(self, observation) -> np.ndarray:
        return (self.rng.normal(size=5) * self.std).astype(np.float32)
