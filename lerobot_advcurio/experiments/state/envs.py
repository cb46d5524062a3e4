"""The state-based tasks: HalfCheetah (with action noise, running / flipping rewards) and an Ant
in a 7-cell U maze (coverage).

Both are small gymnasium MuJoCo envs written directly on ``mujoco`` with gymnasium's own model
files (``gymnasium/envs/mujoco/assets``): ``gymnasium.make("HalfCheetah-v5")`` needs ``imageio``
for its renderer, which this environment does not ship, and we never render. ``HalfCheetahEnv``
follows HalfCheetah-v5 (frame skip 5, dt 0.05, observation ``qpos[1:] ++ qvel`` (17), reward
forward velocity - 0.1 ||a||^2, reset noise U(+-0.1) on qpos and 0.1 N(0, 1) on qvel).
``AntMazeEnv`` is Ant-v5's body (frame skip 5, observation ``qpos ++ qvel`` (29) including the
torso's x, y, no contact forces, no termination) with maze walls added to gymnasium's ``ant.xml``.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import torch
from gymnasium import spaces

ENVS = ("half_cheetah", "ant_maze")
ACTION_NOISE_STD = 0.02  # the seed paper's N(0, 0.02) on HalfCheetah actions (taken as the std)

# HalfCheetah observation indices: qpos[1:] = [rootz, rooty, 6 joints], then qvel = [vx, vz, vy_ang, ...]
HC_X_VELOCITY = 8
HC_ANGULAR_VELOCITY = 10

# The U maze on a 3 x 3 grid of cells (column, row); (1, 0) and (1, 1) are wall. Cell 0 is the start.
U_MAZE_CELLS = ((0, 0), (0, 1), (0, 2), (1, 2), (2, 2), (2, 1), (2, 0))


def gymnasium_asset(name: str) -> Path:
    spec = importlib.util.find_spec("gymnasium")
    path = Path(spec.submodule_search_locations[0]) / "envs" / "mujoco" / "assets" / name
    if not path.is_file():
        raise FileNotFoundError(f"gymnasium's MuJoCo asset {path} is missing")
    return path


class _MujocoEnv(gym.Env):
    """Shared step/reset plumbing: frame skip, reset noise, seeding."""

    metadata = {"render_modes": []}

    def __init__(self, xml: str, frame_skip: int = 5, reset_noise_scale: float = 0.1, max_episode_steps: int = 1000):
        # MuJoCo >= 3.3 deprecates <compiler settotalmass>; apply it after compiling instead (same
        # masses, and no warning written to ./MUJOCO_LOG.TXT on every env construction)
        mass = re.search(r'\ssettotalmass="([^"]+)"', xml)
        xml = re.sub(r'\ssettotalmass="[^"]+"', "", xml)
        self.model = mujoco.MjModel.from_xml_string(xml)
        if mass:
            mujoco.mj_setTotalmass(self.model, float(mass.group(1)))
            mujoco.mj_setConst(self.model, mujoco.MjData(self.model))
        self.data = mujoco.MjData(self.model)
        self.frame_skip = frame_skip
        self.dt = self.model.opt.timestep * frame_skip
        self.reset_noise_scale = reset_noise_scale
        self.max_episode_steps = max_episode_steps
        self.init_qpos = self.data.qpos.copy()
        self.init_qvel = self.data.qvel.copy()
        low, high = self.model.actuator_ctrlrange.T.astype(np.float32)
        self.action_space = spaces.Box(low, high, dtype=np.float32)
        obs = self._get_obs()
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=obs.shape, dtype=np.float64)
        self._t = 0

    def _get_obs(self) -> np.ndarray:
        raise NotImplementedError

    def _reset_state(self) -> None:
        c = self.reset_noise_scale
        self.data.qpos[:] = self.init_qpos + self.np_random.uniform(-c, c, self.model.nq)
        self.data.qvel[:] = self.init_qvel + c * self.np_random.standard_normal(self.model.nv)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        self._reset_state()
        mujoco.mj_forward(self.model, self.data)
        self._t = 0
        return self._get_obs(), self._info()

    def _simulate(self, action: np.ndarray) -> None:
        self.data.ctrl[:] = np.clip(action, self.action_space.low, self.action_space.high)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        self._t += 1

    def _info(self) -> dict:
        return {}


class HalfCheetahEnv(_MujocoEnv):
    """HalfCheetah-v5's dynamics and observation; ``step`` reward is the running reward."""

    def __init__(self, max_episode_steps: int = 1000):
        super().__init__(gymnasium_asset("half_cheetah.xml").read_text(), max_episode_steps=max_episode_steps)

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[1:], self.data.qvel]).astype(np.float64)

    def step(self, action):
        x_before = self.data.qpos[0]
        self._simulate(action)
        reward = (self.data.qpos[0] - x_before) / self.dt - 0.1 * float(np.square(action).sum())
        return self._get_obs(), reward, False, self._t >= self.max_episode_steps, self._info()


def u_maze_xml(cell_size: float, wall_height: float = 1.0, thickness: float = 0.25) -> str:
    """gymnasium's ``ant.xml`` with the U maze's walls: an outer box around the 3 x 3 grid and an
    inner block over cells (1, 0) and (1, 1). Cell (c, r) is centred at (c, r) * cell_size."""
    s, h, t = cell_size, wall_height / 2, thickness / 2
    lo, hi, mid = -s / 2, 2.5 * s, s
    boxes = {
        "wall_south": ((mid, lo - t), (1.5 * s + 2 * t, t)),
        "wall_north": ((mid, hi + t), (1.5 * s + 2 * t, t)),
        "wall_west": ((lo - t, mid), (t, 1.5 * s)),
        "wall_east": ((hi + t, mid), (t, 1.5 * s)),
        "wall_inner": ((s, 0.5 * s), (s / 2, s)),  # covers cells (1, 0) and (1, 1)
    }
    geoms = "".join(
        f'<geom name="{n}" type="box" pos="{x:.4f} {y:.4f} {h:.4f}" size="{sx:.4f} {sy:.4f} {h:.4f}" '
        f'conaffinity="1" condim="3" rgba="0.5 0.5 0.6 1"/>'
        for n, ((x, y), (sx, sy)) in boxes.items()
    )
    xml = gymnasium_asset("ant.xml").read_text()
    return re.sub(r"(<worldbody>)", r"\1" + geoms, xml, count=1)


class AntMazeEnv(_MujocoEnv):
    """Ant-v5's body in MAX's U maze of 7 cells; ``info["cell"]`` is the torso's cell (-1 outside).

    ``coverage`` (MAX's metric) is the number of distinct cells the torso has visited; 7 is all.
    """

    def __init__(self, cell_size: float = 2.5, max_episode_steps: int = 1000):
        self.cell_size = cell_size
        super().__init__(u_maze_xml(cell_size), max_episode_steps=max_episode_steps)

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel]).astype(np.float64)

    def cell(self, x: float, y: float) -> int:
        return maze_cell(x, y, self.cell_size)

    def _info(self) -> dict:
        x, y = self.data.qpos[:2]
        return {"xy": np.array([x, y]), "cell": self.cell(x, y)}

    def step(self, action):
        self._simulate(action)
        return self._get_obs(), 0.0, False, self._t >= self.max_episode_steps, self._info()


def maze_cell(x: float, y: float, cell_size: float) -> int:
    """Index of the U-maze cell holding (x, y) (0 = start, 6 = the far end), -1 if none."""
    key = (int(np.floor(x / cell_size + 0.5)), int(np.floor(y / cell_size + 0.5)))
    return U_MAZE_CELLS.index(key) if key in U_MAZE_CELLS else -1


class ActionNoise(gym.ActionWrapper):
    """Adds N(0, std^2) to every executed action (clipped to the bounds), seeded by ``reset(seed=...)``."""

    def __init__(self, env: gym.Env, std: float = ACTION_NOISE_STD):
        super().__init__(env)
        self.std = std
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed + 7919)
        return self.env.reset(seed=seed, options=options)

    def action(self, action):
        noisy = np.asarray(action, dtype=np.float64) + self.std * self._rng.standard_normal(np.shape(action))
        return np.clip(noisy, self.action_space.low, self.action_space.high)


def make_env(name: str, max_episode_steps: int = 1000, **kwargs) -> gym.Env:
    if name == "half_cheetah":
        return ActionNoise(HalfCheetahEnv(max_episode_steps=max_episode_steps, **kwargs))
    if name == "ant_maze":
        return AntMazeEnv(max_episode_steps=max_episode_steps, **kwargs)
    raise ValueError(f"unknown env {name!r}; valid envs: {', '.join(ENVS)}")


# -- exploitation tasks (MAX's rewards), as functions of (s, a, s') tensors --------------------


def running_reward(s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
    """HalfCheetah running: forward velocity - 0.1 ||a||^2."""
    return s_next[..., HC_X_VELOCITY] - 0.1 * (a**2).sum(-1)


def flipping_reward(s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
    """HalfCheetah flipping: angular velocity of the torso - 0.1 ||a||^2."""
    return s_next[..., HC_ANGULAR_VELOCITY] - 0.1 * (a**2).sum(-1)


TASKS = {"half_cheetah": {"running": running_reward, "flipping": flipping_reward}, "ant_maze": {}}

__all__ = [
    "ACTION_NOISE_STD",
    "ENVS",
    "TASKS",
    "U_MAZE_CELLS",
    "ActionNoise",
    "AntMazeEnv",
    "HalfCheetahEnv",
    "flipping_reward",
    "make_env",
    "maze_cell",
    "running_reward",
    "u_maze_xml",
]
