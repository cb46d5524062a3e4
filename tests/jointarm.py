"""A small LeRobot env and robot unlike the bin-arm sim, for the any-robot tests (no new dependencies).

A four-joint arm in numpy, shaped like the robots LeRobot users have (SO-101 and the like):

- the state is joint-space, ``j0..j3.pos``, then the joint velocities and the gripper, with the
  end-effector position last (``ee_x.pos``, ``ee_y.pos``, ``ee_z.pos``: dims 9-11);
- actions are absolute joint targets in [-1.2, 1.2] rad and a gripper in [0, 1], 0 = closed;
- two cameras, ``front`` and ``side``, at 84 x 84.

Registered as LeRobot env type ``advcurio_jointarm`` and robot type ``advcurio_jointarm`` when this
module is imported (the tests import it; LeRobot finds the robot class here by its config's name).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.robots.config import RobotConfig
from lerobot.robots.robot import Robot

GYM_ID = "jointarm/JointArm-v0"  # registered below; LeRobot imports "jointarm" to find it
JOINT_LIMIT = 1.2
SIZE = 84
JOINTS = [f"j{i}.pos" for i in range(4)]
STATE_NAMES = [*JOINTS, *[f"j{i}.vel" for i in range(4)], "gripper.pos", "ee_x.pos", "ee_y.pos", "ee_z.pos"]
ACTION_NAMES = [*JOINTS, "gripper.pos"]
ACTION_LOW = np.array([-JOINT_LIMIT] * 4 + [0.0], dtype=np.float32)
ACTION_HIGH = np.array([JOINT_LIMIT] * 4 + [1.0], dtype=np.float32)
# the semantics a user declares for it when training (docs/cli.md's own-robot recipe)
SEMANTICS_FLAGS = [
    "--policy.action_mode=absolute",
    f"--policy.position_features=[{','.join(JOINTS)}]",
    f"--policy.workspace_low=[{','.join([str(-JOINT_LIMIT)] * 4)}]",
    f"--policy.workspace_high=[{','.join([str(JOINT_LIMIT)] * 4)}]",
    "--policy.gripper_index=4",
    "--policy.gripper_range=[1,0]",
]


def end_effector(q: np.ndarray) -> np.ndarray:
    reach = 0.5 + 0.25 * np.cos(q[1])
    return np.array(
        [0.3 * np.cos(q[0]) * reach, 0.3 * np.sin(q[0]) * reach, 0.2 + 0.1 * np.sin(q[1]) + 0.05 * np.sin(q[2] + q[3])],
        dtype=np.float32,
    )


def _draw(u: float, v: float, shade: float, grip: float) -> np.ndarray:
    img = np.full((SIZE, SIZE, 3), 40, dtype=np.uint8)
    img[60:70, 10:20] = (200, 60, 60)  # a fixed block
    r, c = int(np.clip(u, 0, 1) * (SIZE - 8)), int(np.clip(v, 0, 1) * (SIZE - 8))
    img[r : r + 8, c : c + 8] = (int(80 + 150 * shade), int(200 * grip), 220)
    return img


class JointArmEnv(gym.Env):
    metadata = {"render_fps": 10, "render_modes": []}
    state_names = STATE_NAMES
    action_names = ACTION_NAMES

    def __init__(self, episode_length: int = 20):
        self.episode_length = self._max_episode_steps = episode_length
        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Dict(
                    {cam: spaces.Box(0, 255, (SIZE, SIZE, 3), dtype=np.uint8) for cam in ("front", "side")}
                ),
                "agent_pos": spaces.Box(-np.inf, np.inf, (len(STATE_NAMES),), dtype=np.float32),
            }
        )
        self.action_space = spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
        self.task = "move the arm around"

    def _obs(self) -> dict:
        ee = end_effector(self.q)
        state = np.concatenate([self.q, self.qd, [self.grip], ee]).astype(np.float32)
        front = _draw(0.5 + ee[0] / 0.5, 0.5 + ee[1] / 0.5, (ee[2] - 0.05) / 0.3, self.grip)
        side = _draw(1.0 - (ee[2] - 0.05) / 0.3, 0.5 + ee[0] / 0.5, 0.5 + ee[1], self.grip)
        return {"pixels": {"front": front, "side": side}, "agent_pos": state}

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.q = self.np_random.uniform(-0.5, 0.5, 4).astype(np.float32)
        self.qd = np.zeros(4, dtype=np.float32)
        self.grip, self.t = 1.0, 0
        return self._obs(), {}

    def step(self, action):
        a = np.asarray(action, dtype=np.float32)
        target = np.clip(a[:4], -JOINT_LIMIT, JOINT_LIMIT)
        new = self.q + 0.5 * (target - self.q)
        self.qd, self.q = new - self.q, new
        self.grip = float(self.grip + 0.5 * (np.clip(a[4], 0.0, 1.0) - self.grip))
        self.t += 1
        return self._obs(), 0.0, False, self.t >= self.episode_length, {}


@EnvConfig.register_subclass("advcurio_jointarm")
@dataclass
class JointArmEnvConfig(EnvConfig):
    task: str | None = "JointArm-v0"
    fps: int = 10
    episode_length: int = 20
    state_names: list[str] = field(default_factory=lambda: list(STATE_NAMES))
    action_names: list[str] = field(default_factory=lambda: list(ACTION_NAMES))
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            "action": PolicyFeature(type=FeatureType.ACTION, shape=(5,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(STATE_NAMES),)),
            "pixels/front": PolicyFeature(type=FeatureType.VISUAL, shape=(SIZE, SIZE, 3)),
            "pixels/side": PolicyFeature(type=FeatureType.VISUAL, shape=(SIZE, SIZE, 3)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            "action": "action",
            "agent_pos": "observation.state",
            "pixels/front": "observation.images.front",
            "pixels/side": "observation.images.side",
        }
    )

    @property
    def gym_kwargs(self) -> dict:
        return {"episode_length": self.episode_length}

    @property
    def gym_id(self) -> str:
        return GYM_ID

    def sim_settings(self) -> dict:
        # LeRobot 0.7 builds env plugins from their sim settings: the gym id, absolute joint targets, names
        settings = super().sim_settings()
        settings.update(control_mode="position", state_names=tuple(STATE_NAMES), action_names=tuple(ACTION_NAMES))
        return settings


@RobotConfig.register_subclass("advcurio_jointarm")
@dataclass(kw_only=True)
class JointArmRobotConfig(RobotConfig):
    episode_length: int = 20
    seed: int = 0


class JointArmRobot(Robot):
    """The same arm behind LeRobot's ``Robot`` interface (for ``lerobot-rollout``)."""

    config_class = JointArmRobotConfig
    name = "advcurio_jointarm"

    def __init__(self, config: JointArmRobotConfig):
        super().__init__(config)
        self.config = config
        self.env = None
        self.sent: list[np.ndarray] = []  # every action the robot was sent, for the tests

    @cached_property
    def observation_features(self) -> dict:
        return {**dict.fromkeys(STATE_NAMES, float), "front": (SIZE, SIZE, 3), "side": (SIZE, SIZE, 3)}

    @cached_property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    def connect(self, calibrate: bool = True) -> None:
        self.env = JointArmEnv(self.config.episode_length)
        self._obs, _ = self.env.reset(seed=self.config.seed)

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def get_observation(self) -> dict:
        state = self._obs["agent_pos"]
        return {**{n: float(v) for n, v in zip(STATE_NAMES, state, strict=True)}, **self._obs["pixels"]}

    def send_action(self, action: dict) -> dict:
        vector = np.array([float(action[n]) for n in ACTION_NAMES], dtype=np.float32)
        self.sent.append(vector)
        JointArmRobot.all_sent.append(vector)
        self._obs, _, _, truncated, _ = self.env.step(vector)
        if truncated:
            self._obs, _ = self.env.reset(seed=self.config.seed + len(self.sent))
        return {n: float(v) for n, v in zip(ACTION_NAMES, vector, strict=True)}

    def disconnect(self) -> None:
        self.env = None


JointArmRobot.all_sent = []  # across instances: lerobot-rollout makes its own

if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point=JointArmEnv, max_episode_steps=None)
