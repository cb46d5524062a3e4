"""A scripted policy that interacts with the objects: the held-out ``interaction`` episodes.

Random collection rarely touches an object; a model fine-tuned on it may still predict the empty
arm well and contact badly. These episodes are what a reviewer would test contact on: each one
picks an object and one of three scripts,

* ``grasp_lift``: go above the object, descend (autograsp closes the gripper below its height),
  lift, and carry it towards another point of the bin;
* ``push_across``: descend behind the object and push it across the bin in a random direction;
* ``push_wall``: push it to the nearest wall, then along that wall.

The policy reads the object poses from the env (the sim knows them), moves towards each waypoint
at up to one action unit per step, with a little Gaussian noise so that episodes differ, and
leaves the gripper to autograsp. Episode ``i`` seeded ``seed + i`` is reproducible.
"""

from __future__ import annotations

import numpy as np

from lerobot_advcurio.sim.spec import AUTOGRASP_Z, XYZ_PER_UNIT

MODES = ("grasp_lift", "push_across", "push_wall")
HOVER_Z = 0.15  # above every object
PRE_GRASP_Z = AUTOGRASP_Z + 0.005  # just above: the fingers close only on the last step down
GRASP_Z = 0.02  # grasp-point height to close around an object (autograsp closes below AUTOGRASP_Z)
PUSH_Z = 0.03  # fingers low enough to push an object, closed by autograsp
PUSH_DISTANCE = 0.15  # how far past its start a pushed object is driven
REACHED_M = 0.01  # a waypoint counts as reached within this distance of the commanded target
MAX_STEPS_PER_WAYPOINT = 12
GRASP_HOLD_STEPS = 3
NOISE_STD = 0.1  # action units
assert PUSH_Z < AUTOGRASP_Z and GRASP_Z < AUTOGRASP_Z


class InteractionPolicy:
    """``observation -> action`` for a :class:`~lerobot_advcurio.sim.env.BinArmEnv` with autograsp."""

    def __init__(self, env, seed: int = 0, modes: tuple[str, ...] = MODES):
        unknown = set(modes) - set(MODES)
        if unknown or not modes:
            raise ValueError(f"modes must be some of {MODES}, got {modes}")
        self.env, self.modes = env, tuple(modes)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(None if seed is None else [seed, 11])
        self.mode: str | None = None
        self.object: int | None = None
        self._waypoints: list[tuple[np.ndarray, int]] = []  # (x, y, z), steps to stay there at least
        self._steps_here = 0

    def _plan(self) -> None:
        """Waypoints (x, y, z) for this episode, from the object poses at its first step."""
        env = self.env
        low, high = np.asarray(env._low), np.asarray(env._high)
        self.mode = str(self.rng.choice(self.modes))
        positions = env.object_positions()
        self.object = int(self.rng.integers(len(positions)))
        p = positions[self.object, :2]
        footprint = env.objects[self.object].footprint

        def at(xy, z, hold: int = 0) -> tuple[np.ndarray, int]:
            return np.clip(np.array([xy[0], xy[1], z]), low, high), hold

        if self.mode == "grasp_lift":  # stay low for the fingers to close
            goal = self.rng.uniform(low[:2] * 0.7, high[:2] * 0.7)
            self._waypoints = [
                at(p, HOVER_Z),
                at(p, PRE_GRASP_Z),
                at(p, GRASP_Z, hold=GRASP_HOLD_STEPS),
                at(p, HOVER_Z),
                at(goal, HOVER_Z),
            ]
            return
        if self.mode == "push_across":
            angle = self.rng.uniform(-np.pi, np.pi)
            directions = [np.array([np.cos(angle), np.sin(angle)])]
        else:  # push_wall: towards the nearest wall, then along it
            axis = int(np.argmax(np.abs(p) / high[:2]))
            to_wall = np.zeros(2)
            to_wall[axis] = 1.0 if p[axis] >= 0 else -1.0
            along = np.zeros(2)
            along[1 - axis] = 1.0 if self.rng.random() < 0.5 else -1.0
            directions = [to_wall, along]
        behind = p - directions[0] * (footprint + 0.04)
        self._waypoints = [at(behind, HOVER_Z), at(behind, PUSH_Z)]
        point = p.copy()
        for d in directions:
            point = point + d * PUSH_DISTANCE
            self._waypoints.append(at(point, PUSH_Z))
        self._waypoints.append(at(point, HOVER_Z))

    def __call__(self, observation) -> np.ndarray:
        if self.mode is None:
            self._plan()
        target = self.env.target_pose[:3]
        while len(self._waypoints) > 1:
            point, hold = self._waypoints[0]
            reached = np.linalg.norm(point - target) < REACHED_M and self._steps_here >= hold
            if not reached and self._steps_here < MAX_STEPS_PER_WAYPOINT:
                break
            self._waypoints.pop(0)
            self._steps_here = 0
        self._steps_here += 1
        move = np.clip((self._waypoints[0][0] - target) / XYZ_PER_UNIT, -1.0, 1.0)
        action = np.zeros(5, dtype=np.float32)
        action[:3] = np.clip(move + self.rng.normal(0.0, NOISE_STD, size=3), -1.0, 1.0)
        return action


class InteractionPolicies:
    """One :class:`InteractionPolicy` per env, for collection side by side (``data.collect``'s slot
    protocol: slot ``k`` acts in ``envs[k]``); each is reseeded with its episode's seed."""

    def __init__(self, envs: list, seed: int = 0, modes: tuple[str, ...] = MODES):
        self.policies = [InteractionPolicy(env, seed, modes) for env in envs]

    def batched(self, slots: int) -> InteractionPolicies:
        if slots != len(self.policies):
            raise ValueError(f"made for {len(self.policies)} envs, asked to act in {slots}")
        return self

    def reset(self, slot: int, seed: int) -> None:
        self.policies[slot].reset(seed)

    def __call__(self, observations: dict) -> dict:
        return {k: self.policies[k](obs) for k, obs in observations.items()}
