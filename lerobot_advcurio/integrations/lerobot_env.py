"""LeRobot ``EnvConfig`` type ``advcurio``: ``lerobot-eval --env.type=advcurio --env.domain=B``."""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_advcurio.sim import GYM_ID
from lerobot_advcurio.sim.domains import DOMAINS, check_domain


@EnvConfig.register_subclass("advcurio")
@dataclass
class AdvCurioEnvConfig(EnvConfig):
    """The bin-arm sim as a LeRobot env.

    Args:
        domain: which robot/scene (``A`` Sawyer-like, ``B`` Baxter-like; see ``sim/domains.py``).
        task: gym id suffix; leave as is.
        fps: control frequency of the sim (fixed at 10 Hz by the sim).
        episode_length: steps per episode (RoboNet: 30).
        image_height / image_width: size of the ``top`` camera image (RoboNet: 48 x 64).
        autograsp: RoboNet's autograsp primitive (gripper closes when low, reopens if nothing held).
    """

    task: str | None = "BinArm-v0"
    domain: str = "B"
    fps: int = 10
    episode_length: int = 30
    image_height: int = 48
    image_width: int = 64
    autograsp: bool = True
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "pixels/top": f"{OBS_IMAGES}.top",
        }
    )

    def __post_init__(self):
        check_domain(self.domain)  # fail early, listing the valid domains
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(5,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(5,)),
            "pixels/top": PolicyFeature(type=FeatureType.VISUAL, shape=(self.image_height, self.image_width, 3)),
        }

    @property
    def package_name(self) -> str:
        return "lerobot_advcurio"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    @property
    def gym_kwargs(self) -> dict:
        return {
            "domain": self.domain,
            "image_size": (self.image_height, self.image_width),
            "autograsp": self.autograsp,
            "episode_length": self.episode_length,
        }

    def create_envs(self, n_envs: int, use_async_envs: bool = False):
        """``{"advcurio": {0: VectorEnv}}`` of ``n_envs`` sims of ``domain``."""
        env_cls = gym.vector.AsyncVectorEnv if (use_async_envs and n_envs > 1) else gym.vector.SyncVectorEnv
        kwargs = self.gym_kwargs

        def make_one():
            return gym.make(self.gym_id, disable_env_checker=self.disable_env_checker, **kwargs)

        extra = {"context": "forkserver"} if env_cls is gym.vector.AsyncVectorEnv else {}
        vec = env_cls([make_one for _ in range(n_envs)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **extra)
        return {self.type: {0: vec}}


__all__ = ["AdvCurioEnvConfig", "DOMAINS"]
