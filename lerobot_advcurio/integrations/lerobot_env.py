"""LeRobot ``EnvConfig`` type ``advcurio``: ``lerobot-eval --env.type=advcurio --env.domain=B``."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_advcurio.sim import GYM_ID
from lerobot_advcurio.sim.domains import DOMAINS, check_domain, get_domain
from lerobot_advcurio.sim.spec import ACTION_NAMES, STATE_NAMES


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

    def sim_settings(self) -> dict:
        """The sim as LeRobot 0.7 builds it (``make_env``, ``lerobot-eval``, ``--robot.type=sim``, the
        env server): the gym id with these kwargs, delta actions, and the datasets' state and action
        names and robot type, so a policy trained on collected data reads and drives it as collected."""
        return {
            "type": "gym",
            "task": self.task,
            "fps": self.fps,
            "control_mode": "delta",
            "semantics": "advcurio-delta-v1",
            "state_names": tuple(STATE_NAMES),
            "action_names": tuple(ACTION_NAMES),
            "robot_type": get_domain(self.domain).robot_type,
            "kwargs": {
                "gym_id": self.gym_id,
                "gym_kwargs": self.gym_kwargs,
                "disable_env_checker": self.disable_env_checker,
            },
        }


__all__ = ["AdvCurioEnvConfig", "DOMAINS"]
