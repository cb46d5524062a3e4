"""lerobot-advcurio: adversarial curiosity for LeRobot.

Importing this package is light: it registers the gym id ``lerobot_advcurio/BinArm-v0`` (lazily,
by entry point) and, when LeRobot is installed, the ``advcurio`` policy and env configs. MuJoCo and the torch
models are imported only when used.
"""

from __future__ import annotations

import os

__version__ = "0.1.0"

# OpenMP threads that spin while waiting make torch 10-20x slower as soon as another process
# competes for the cores (measured here: a CEM replan 13-20 s instead of 1 s on 2 busy cores).
# Sleeping waits cost nothing measurable alone. Only takes effect if set before torch starts its
# thread pool, i.e. for our CLIs and the lerobot-train runs they start; set it yourself otherwise.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _register() -> None:
    import gymnasium as gym

    from .sim import GYM_ID

    if GYM_ID not in gym.registry:
        gym.register(id=GYM_ID, entry_point="lerobot_advcurio.sim.env:BinArmEnv")
    try:
        from .policy import configuration_advcurio  # noqa: F401  (registers policy type "advcurio")
        from .policy import processor_advcurio  # noqa: F401  (registers the pinned (un)normaliser steps)
        from .sim import lerobot_env  # noqa: F401  (registers EnvConfig type "advcurio")
        from .sim import lerobot_robot  # noqa: F401  (registers RobotConfig type "advcurio_sim")
    except ImportError:  # lerobot not installed: the sim and gym id still work
        pass


_register()
