"""LeRobot robot type ``advcurio_sim``: the bin-arm sim behind LeRobot's ``Robot`` interface.

So that deployment tools meant for real arms (``lerobot-rollout``) drive the policy exactly as on
hardware: ``get_observation`` returns the five state values and the ``top`` camera image,
``send_action`` takes ``dx, dy, dz, dyaw, grip``, or a pose target in the state's names (what
lerobot-rollout sends to bring a robot back to where it started), which it moves towards by one
delta step. The sim resets itself (next seed) when an episode of ``episode_length`` steps ends.

Feature names are the datasets' (``ee_x.pos`` ..., ``dx.vel`` ..., in the order of
``observation.state`` and ``action`` of advcurio-collect, with LeRobot's motor suffixes that
lerobot-rollout routes to and from the policy), so ``lerobot-replay`` sends a collected episode's
actions as they are (``--robot.seed`` = the episode's seed rebuilds its scene); datasets with the
older plain names (``dx`` ...) replay too. The robot type recorded in a dataset is the domain's
robot (``advcurio_baxter_sim`` for ``B``), as in collected datasets.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from lerobot.robots.config import RobotConfig
from lerobot.robots.robot import Robot

from lerobot_advcurio.sim.domains import check_domain, get_domain
from lerobot_advcurio.sim.spec import ACTION_NAMES, LEGACY_ACTION_NAMES, STATE_NAMES, XYZ_PER_UNIT, YAW_PER_UNIT

STATE_KEYS = tuple(STATE_NAMES)
ACTION_KEYS = tuple(ACTION_NAMES)


@RobotConfig.register_subclass("advcurio_sim")
@dataclass(kw_only=True)
class AdvCurioSimRobotConfig(RobotConfig):
    """Args:
    domain: sim domain (``A`` or ``B``).
    image_height / image_width: camera image size.
    autograsp: RoboNet's autograsp primitive.
    episode_length: steps before the sim resets to a new scene.
    seed: seed of the first scene (then seed + 1, ...).
    """

    domain: str = "B"
    image_height: int = 48
    image_width: int = 64
    autograsp: bool = True
    episode_length: int = 30
    seed: int = 0

    def __post_init__(self):
        super().__post_init__()
        check_domain(self.domain)


class AdvCurioSimRobot(Robot):
    config_class = AdvCurioSimRobotConfig
    name = "advcurio_sim"
    # lerobot-rollout holds the robot while it waits for actions (required by --inference.type=remote,
    # used by --inference.type=rtc): delta actions have no position target to resend, so the robot
    # holds itself (see hold)
    supports_command_hold = True

    def __init__(self, config: AdvCurioSimRobotConfig):
        self.name = get_domain(config.domain).robot_type  # what datasets record as robot_type
        super().__init__(config)
        self.config = config
        self.env = None
        self._obs = None
        self._episode = 0

    @cached_property
    def observation_features(self) -> dict:
        return {**dict.fromkeys(STATE_KEYS, float), "top": (self.config.image_height, self.config.image_width, 3)}

    @cached_property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_KEYS, float)

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    def connect(self, calibrate: bool = True) -> None:
        from lerobot_advcurio.sim.env import BinArmEnv

        if self.is_connected:  # a second env would leak the first one's GL context
            raise ConnectionError("advcurio_sim is already connected; call disconnect() first")
        c = self.config
        self.env = BinArmEnv(
            domain=c.domain,
            image_size=(c.image_height, c.image_width),
            autograsp=c.autograsp,
            episode_length=c.episode_length,
        )
        self._reset()

    def _reset(self) -> None:
        self._obs, _ = self.env.reset(seed=self.config.seed + self._episode)
        self._episode += 1

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:  # a simulated arm needs no calibration
        pass

    def configure(self) -> None:
        pass

    def get_observation(self) -> dict:
        if not self.is_connected:
            raise ConnectionError("advcurio_sim is not connected; call connect() first")
        state = self._obs["agent_pos"]
        return {**{n: float(v) for n, v in zip(STATE_KEYS, state, strict=True)}, "top": self._obs["pixels"]["top"]}

    def send_action(self, action: dict) -> dict:
        if not self.is_connected:
            raise ConnectionError("advcurio_sim is not connected; call connect() first")
        keys = ACTION_KEYS
        if not all(n in action for n in keys) and all(n in action for n in LEGACY_ACTION_NAMES):
            keys = LEGACY_ACTION_NAMES  # a dataset collected with the older names
        missing = [n for n in keys if n not in action]
        if missing and all(n in action for n in STATE_KEYS[:4]):
            # a pose target (lerobot-rollout returning to the pose it started from): one delta step towards it
            vector = self._towards(action)
        elif missing:
            raise ValueError(
                f"the action has {sorted(action)}; advcurio_sim expects delta actions {list(ACTION_KEYS)} "
                f"or a pose target {list(STATE_KEYS)}"
            )
        else:
            vector = np.array([float(action[n]) for n in keys], dtype=np.float32)
        self._obs, _, terminated, truncated, info = self.env.step(vector)
        if terminated or truncated:
            self._reset()
        return {n: float(v) for n, v in zip(ACTION_KEYS, info["action"], strict=True)}

    def hold(self) -> None:
        """Stay where it is: the simulated arm moves only when an action steps it, so holding is
        not stepping it (the next observation is the current one)."""
        if not self.is_connected:
            raise ConnectionError("advcurio_sim is not connected; call connect() first")

    def _towards(self, pose: dict) -> np.ndarray:
        """The delta action that moves the grasp point and yaw towards ``pose`` (as far as one step
        may: 3 cm, 0.1 rad), opening the gripper if the pose's aperture is wider than now."""
        now = self._obs["agent_pos"]
        per_unit = (XYZ_PER_UNIT, XYZ_PER_UNIT, XYZ_PER_UNIT, YAW_PER_UNIT)
        move = [(float(pose[n]) - float(now[i])) / per_unit[i] for i, n in enumerate(STATE_KEYS[:4])]
        aperture = pose.get(STATE_KEYS[4])
        grip = -1.0 if aperture is None or float(aperture) >= float(now[4]) else 1.0
        return np.clip(np.array([*move, grip], dtype=np.float32), -1.0, 1.0)

    def disconnect(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None
