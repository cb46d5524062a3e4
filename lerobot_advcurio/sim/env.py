"""``lerobot_advcurio/BinArm-v0``: a Cartesian arm over a bin of random objects, one RGB camera.

Action ``[dx, dy, dz, dyaw, grip]`` in [-1, 1]: ±1 moves the grasp point ±3 cm and turns the wrist
±0.1 rad per step (targets clipped to the workspace); ``grip > 0`` closes the gripper. With
``autograsp=True`` (RoboNet's primitive) the gripper instead closes when the grasp point goes below
``AUTOGRASP_Z`` and reopens above it if nothing is held. ``info["action"]`` is the command as the
robot took it (clipped to [-1, 1], the gripper as applied, ±1): what datasets record as ``action``,
as RoboNet's ``policy/actions`` and ``lerobot-record`` do. ``info["applied_action"]`` is the motion
the arm was given after the workspace clipped its target, in the same units: the two differ exactly
where a command pushed through a wall.

Observation: ``pixels = {"top": uint8 (H, W, 3)}``, ``agent_pos = float32 [ee_x, ee_y, ee_z, yaw,
gripper_aperture]`` (measured, metres / radians). ``info``: ``ee_xy``, ``gripper_force`` (summed
normal force of the finger pads on objects, N), ``grasped`` (both pads press the same object with
more than 1 N each, fingers stopped short of closed), ``is_success`` (always False: this is an
exploration environment without a task goal).
"""

from __future__ import annotations

import copy
import math

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from lerobot_advcurio.sim.domains import get_domain
from lerobot_advcurio.sim.render import OffscreenCamera
from lerobot_advcurio.sim.scene import FINGER_TRAVEL, TIMESTEP, arm_ik, build_mjcf, sample_objects
from lerobot_advcurio.sim.spec import (  # noqa: F401  (re-exported: env.FPS ... as before)
    AUTOGRASP_Z,
    FPS,
    IMAGE_SIZE,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    XYZ_PER_UNIT,
    YAW_LIMIT,
    YAW_PER_UNIT,
)

SUBSTEPS = round(1.0 / (FPS * TIMESTEP))
MOVE_SUBSTEPS = int(SUBSTEPS * 0.6)  # the target glides during the first 60 %, then holds
GRASP_FORCE_N = 1.0
ARM_JOINTS = ("base_yaw", "shoulder_pitch", "elbow_pitch", "wrist_pitch", "wrist_yaw")
SETTLE_SUBSTEPS = 150


class BinArmEnv(gym.Env):
    """The bin-arm sim of one domain (see the module docstring for actions and observations).

    Args:
        domain: ``A`` (Sawyer-like, the pretraining robot) or ``B`` (Baxter-like, the new robot);
            ``domain_spec`` holds its arm, camera and scene (``sim/domains.py``).
        image_size: (height, width) of the camera image (RoboNet: 48 x 64).
        autograsp: RoboNet's autograsp primitive (the gripper follows the grasp point's height).
        episode_length: steps before ``truncated`` (RoboNet: 30).
        render_mode: ``rgb_array`` (camera images in the observation) or None (no rendering: black
            ``pixels``, physics only, for fast scripted checks).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(
        self,
        domain: str = "A",
        image_size: tuple[int, int] = IMAGE_SIZE,
        autograsp: bool = True,
        episode_length: int = 30,
        render_mode: str | None = "rgb_array",
    ):
        self.domain_spec = get_domain(domain)
        height, width = (int(v) for v in image_size)
        if height < 8 or width < 8:
            raise ValueError(f"image_size must be at least (8, 8), got {tuple(image_size)}")
        if episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.domain = domain
        self.image_size = (height, width)
        self.autograsp = bool(autograsp)
        self.episode_length = int(episode_length)
        self._max_episode_steps = self.episode_length  # read by lerobot-eval
        self.render_mode = render_mode
        self.task = self.domain_spec.task
        self.task_description = self.domain_spec.task

        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Dict({"top": spaces.Box(0, 255, (height, width, 3), dtype=np.uint8)}),
                "agent_pos": spaces.Box(
                    low=np.array([-0.3, -0.3, -0.1, -math.pi, -0.01], dtype=np.float32),
                    high=np.array([0.3, 0.3, 0.5, math.pi, 2 * FINGER_TRAVEL + 0.01], dtype=np.float32),
                    dtype=np.float32,
                ),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (5,), dtype=np.float32)
        self._low = np.asarray(WORKSPACE_LOW)
        self._high = np.asarray(WORKSPACE_HIGH)
        self._camera: OffscreenCamera | None = None
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.objects = []
        self._contact_force = np.zeros(6)

    # ------------------------------------------------------------------ build
    def _build(self, start: np.ndarray, closed: bool = False) -> None:
        self.objects = sample_objects(self.domain_spec, self.np_random)
        xml = build_mjcf(self.domain_spec, self.objects, self.image_size)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        name2id = lambda kind, name: mujoco.mj_name2id(m, kind, name)  # noqa: E731
        self._arm_qpos = [m.jnt_qposadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS]
        self._finger_qpos = [m.jnt_qposadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, f"finger_{s}")] for s in ("l", "r")]
        self._hand = name2id(mujoco.mjtObj.mjOBJ_BODY, "hand")
        self._pads = (name2id(mujoco.mjtObj.mjOBJ_GEOM, "pad_l"), name2id(mujoco.mjtObj.mjOBJ_GEOM, "pad_r"))
        self._object_geoms = {name2id(mujoco.mjtObj.mjOBJ_GEOM, f"obj{i}") for i in range(len(self.objects))}
        self._object_bodies = [name2id(mujoco.mjtObj.mjOBJ_BODY, f"obj{i}") for i in range(len(self.objects))]

        d.qpos[self._arm_qpos] = arm_ik(self.domain_spec.arm, *start)
        d.qpos[self._finger_qpos] = 0.0 if closed else FINGER_TRAVEL
        d.ctrl[:] = 0.0 if closed else FINGER_TRAVEL
        self._target = start[:3].copy()
        self._yaw = float(start[3])
        self._set_mocap(self._target, self._yaw)
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, nstep=SETTLE_SUBSTEPS)  # let the objects come to rest

        if self.render_mode is not None:
            if self._camera is None:
                self._camera = OffscreenCamera(*self.image_size)
            self._camera.set_model(m, "top")

    def _set_mocap(self, pos: np.ndarray, yaw: float) -> None:
        self.data.mocap_pos[0] = pos
        self.data.mocap_quat[0] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        # the random start is drawn either way, so a seed gives the same objects with or without ee_start
        xy = self.np_random.uniform(self._low[:2] * 0.8, self._high[:2] * 0.8)
        z = self.np_random.uniform(0.14, self._high[2])
        yaw = self.np_random.uniform(-YAW_LIMIT / 2, YAW_LIMIT / 2)
        start = np.array([xy[0], xy[1], z, yaw])
        if "ee_start" in options:
            start = np.asarray(options["ee_start"], dtype=np.float64)
            if start.shape != (4,):
                raise ValueError(f"options['ee_start'] must be (x, y, z, yaw), got shape {start.shape}")
            if not np.isfinite(start).all():
                raise ValueError(f"options['ee_start'] must be finite, got {start.tolist()}")
            start[:3] = np.clip(start[:3], self._low, self._high)
            start[3] = float(np.clip(start[3], -YAW_LIMIT, YAW_LIMIT))
        # a start under the autograsp height has the gripper closed, as the first step would make it
        closed = self.autograsp and start[2] < AUTOGRASP_Z
        self._build(start, closed)
        self._steps = 0
        self._closed = closed
        force, grasped = self._grasp_state()
        self._grasped = grasped
        zero = np.zeros(5, dtype=np.float32)
        return self._observation(), self._info(force, grasped, zero, zero)

    def step(self, action):
        if self.data is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (5,):
            raise ValueError(f"action must have shape (5,) [dx, dy, dz, dyaw, grip], got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a.tolist()}")
        a = np.clip(a, -1.0, 1.0)

        start, start_yaw = self._target.copy(), self._yaw
        wanted = np.array([*(start + a[:3] * XYZ_PER_UNIT), start_yaw + a[3] * YAW_PER_UNIT])
        reached = np.clip(wanted, [*self._low, -YAW_LIMIT], [*self._high, YAW_LIMIT])
        self._target, self._yaw = reached[:3], float(reached[3])
        if self.autograsp:
            if self._target[2] < AUTOGRASP_Z:
                self._closed = True
            elif self._closed and not self._grasped:
                self._closed = False
        else:
            self._closed = bool(a[4] > 0)
        self.data.ctrl[:] = 0.0 if self._closed else FINGER_TRAVEL

        m, d = self.model, self.data
        chunks = 6
        per_chunk = MOVE_SUBSTEPS // chunks
        for k in range(1, chunks + 1):
            f = k / chunks
            self._set_mocap(start + f * (self._target - start), start_yaw + f * (self._yaw - start_yaw))
            mujoco.mj_step(m, d, nstep=per_chunk)
        mujoco.mj_step(m, d, nstep=SUBSTEPS - chunks * per_chunk)

        self._steps += 1
        force, grasped = self._grasp_state()
        self._grasped = grasped
        grip = 1.0 if self._closed else -1.0
        commanded = np.array([*a[:4], grip], dtype=np.float32)
        # the motion the workspace let through; where nothing was clipped, the command exactly
        moved = (reached - np.array([*start, start_yaw])) / (XYZ_PER_UNIT, XYZ_PER_UNIT, XYZ_PER_UNIT, YAW_PER_UNIT)
        applied = np.array([*np.where(reached == wanted, a[:4], moved), grip], dtype=np.float32)
        truncated = self._steps >= self.episode_length
        return self._observation(), 0.0, False, truncated, self._info(force, grasped, commanded, applied)

    def render(self):
        if self.render_mode is None:
            return None
        return self._require_camera().render(self.data)

    def _require_camera(self):
        if self._camera is None:  # created by the first reset, released by close
            raise RuntimeError("BinArmEnv has no camera: call reset() before step() or render(), not after close()")
        return self._camera

    def close(self):
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict:
        """Everything the next steps depend on (MuJoCo's full integration state and the controller's),
        for :meth:`set_state` within the same episode: what-if rollouts from one moment."""
        if self.data is None:
            raise RuntimeError("call reset() before get_state()")
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        physics = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, physics, spec)
        return {
            "model": id(self.model),
            "physics": physics,
            "target": self._target.copy(),
            "yaw": self._yaw,
            "closed": self._closed,
            "grasped": self._grasped,
            "steps": self._steps,
        }

    def set_state(self, state: dict) -> None:
        """Return to a state from :meth:`get_state` of this episode (a later reset builds a new scene)."""
        if self.data is None or state["model"] != id(self.model):
            raise RuntimeError("set_state needs a state saved by get_state() since the last reset()")
        mujoco.mj_setState(self.model, self.data, state["physics"], mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(self.model, self.data)
        self._target, self._yaw = state["target"].copy(), state["yaw"]
        self._closed, self._grasped, self._steps = state["closed"], state["grasped"], state["steps"]

    def ee_pose(self) -> np.ndarray:
        """Measured grasp-point pose [x, y, z, yaw]."""
        pos = self.data.xpos[self._hand]
        mat = self.data.xmat[self._hand]
        return np.array([pos[0], pos[1], pos[2], math.atan2(mat[3], mat[0])])

    @property
    def target_pose(self) -> np.ndarray:
        """Commanded grasp-point pose [x, y, z, yaw] (the mocap target)."""
        return np.array([*self._target, self._yaw])

    def aperture(self) -> float:
        return float(self.data.qpos[self._finger_qpos].sum())

    def object_positions(self) -> np.ndarray:
        return self.data.xpos[self._object_bodies].copy()

    def object_mask(self) -> np.ndarray:
        """bool (H, W): the camera pixels that show an object in the current state (MuJoCo's
        segmentation rendering of the same camera; the arm in front of an object hides it)."""
        if self.data is None or self.render_mode is None:
            raise RuntimeError("object_mask needs reset() and render_mode='rgb_array'")
        ids = self._require_camera().render_geom_ids(self.data)
        return np.isin(ids, sorted(self._object_geoms))

    def finger_contact(self) -> bool:
        """Whether a finger pad touches an object in the current state: a pad-object pair in MuJoCo's
        contact list (``data.contact``, the same one :attr:`info`'s gripper force sums over), whatever
        the force; the palm and the arm links do not count."""
        if self.data is None:
            raise RuntimeError("finger_contact needs reset()")
        d = self.data
        for i in range(d.ncon):
            c = d.contact[i]
            if (c.geom1 in self._pads and c.geom2 in self._object_geoms) or (
                c.geom2 in self._pads and c.geom1 in self._object_geoms
            ):
                return True
        return False

    def render_with_objects(
        self, xy: dict[int, tuple[float, float]], ee: tuple[float, ...] | None = None
    ) -> np.ndarray:
        """The camera image with object ``i`` moved to ``xy[i]`` (same height and orientation) and,
        with ``ee = (x, y, z, yaw)``, the arm at that grasp pose (fingers as the gripper would hold
        them there: closed below the autograsp height, open above).

        The episode's simulation state is not touched, so this renders e.g. the goal image of a
        push task without changing the episode.
        """
        if self.data is None or self.render_mode is None:
            raise RuntimeError("render_with_objects needs reset() and render_mode='rgb_array'")
        m = self.model
        d = copy.copy(self.data)  # the episode's own data stays exactly as it was, derived poses included
        for i, (x, y) in xy.items():
            adr = m.jnt_qposadr[m.body_jntadr[self._object_bodies[i]]]  # free joint: x, y, z, quat
            d.qpos[adr : adr + 2] = (x, y)
        if ee is not None:
            pose = np.clip(np.asarray(ee, dtype=np.float64), [*self._low, -YAW_LIMIT], [*self._high, YAW_LIMIT])
            d.qpos[self._arm_qpos] = arm_ik(self.domain_spec.arm, *pose)
            closed = self.autograsp and pose[2] < AUTOGRASP_Z
            d.qpos[self._finger_qpos] = 0.0 if closed else FINGER_TRAVEL
        mujoco.mj_kinematics(m, d)
        return self._require_camera().render(d)

    def _grasp_state(self) -> tuple[float, bool]:
        m, d = self.model, self.data
        per_pad: list[dict[int, float]] = [{}, {}]
        total = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            for side, pad in enumerate(self._pads):
                if pad in (c.geom1, c.geom2):
                    other = c.geom2 if c.geom1 == pad else c.geom1
                    if other in self._object_geoms:
                        mujoco.mj_contactForce(m, d, i, self._contact_force)
                        normal = abs(float(self._contact_force[0]))
                        per_pad[side][other] = per_pad[side].get(other, 0.0) + normal
                        total += normal
        shared = set(per_pad[0]) & set(per_pad[1])
        grasped = (
            any(per_pad[0][g] > GRASP_FORCE_N and per_pad[1][g] > GRASP_FORCE_N for g in shared)
            and self.aperture() > 0.004
        )
        return total, bool(grasped)

    def _observation(self) -> dict:
        pose = self.ee_pose()
        agent_pos = np.array([*pose, self.aperture()], dtype=np.float32)
        if self.render_mode is None:
            pixels = np.zeros((*self.image_size, 3), dtype=np.uint8)
        else:
            pixels = self._require_camera().render(self.data)
        return {"pixels": {"top": pixels}, "agent_pos": agent_pos}

    def _info(self, force: float, grasped: bool, commanded: np.ndarray, applied: np.ndarray) -> dict:
        pose = self.ee_pose()
        return {
            "ee_xy": pose[:2].astype(np.float32),
            "gripper_force": float(force),
            "grasped": bool(grasped),
            "action": commanded,
            "applied_action": applied,
            "is_success": False,
        }
