"""MuJoCo bin-arm simulator (domains A and B).

Importing this package registers the gym id :data:`GYM_ID` (lazily: the env class and MuJoCo load
on ``gymnasium.make``). Shared constants: :mod:`.spec`; the env: :mod:`.env`.
"""

import os

# Headless rendering by default; must be set before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from lerobot_advcurio.sim.spec import GYM_ID  # noqa: E402  (after MUJOCO_GL)


def register_gym_id() -> None:
    """Register ``lerobot_advcurio/BinArm-v0`` with gymnasium (idempotent)."""
    import gymnasium as gym

    if GYM_ID not in gym.registry:
        gym.register(id=GYM_ID, entry_point="lerobot_advcurio.sim.env:BinArmEnv")


register_gym_id()
