"""Model-predictive control with a trained predictor: push an object to a goal shown as an image.

The paper's control check (visual foresight style): CEM with the ``goal_distance`` objective picks
the action sequences whose predicted frames come closest (pixel MSE) to a goal image; a better
predictor should reach more goals. A task: reset the sim with a seed, pick an object and a push
direction that keeps the goal ``distance`` metres away inside the workspace, and start the gripper
low, right behind the object (``PUSH_HEIGHT``, fingers across the push direction), so that the task
is the push itself, not the search for the object. The goal image is the scene a straight push
ends in: the object at the goal and the gripper moved by the same distance. Success: after
``steps`` steps the object's centre is within ``success_radius`` of the goal.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from lerobot_advcurio.sim.spec import WORKSPACE_HIGH, WORKSPACE_LOW

SUCCESS_RADIUS = 0.03  # metres
PUSH_HEIGHT = 0.02  # grasp-point height of the start pose (pads reach 1 cm above the floor)
PUSH_CLEARANCE = 0.027  # grasp point to the object's footprint at the start (pad half-depth + 1.5 cm)


@dataclass(frozen=True)
class PushTask:
    seed: int
    object_index: int
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    ee_start: tuple[float, float, float, float]  # gripper start pose (x, y, z, yaw)
    ee_goal: tuple[float, float, float, float]  # gripper pose the goal image shows

    @property
    def reset_options(self) -> dict:
        return {"ee_start": self.ee_start}


def _push_yaw(angle: float) -> float:
    """Hand yaw whose finger axis lies across the push direction ``angle`` (within +-pi/2)."""
    return float((angle + math.pi / 2) % math.pi - math.pi / 2)


def make_push_tasks(env, n: int, seed: int, distance: float = 0.06) -> list[PushTask]:
    """``n`` tasks; task ``i`` uses the scene ``env.reset(seed=seed + i)`` makes (so tasks are
    reproducible): a random object with a random direction in which both the goal (1 cm inside the
    workspace) and the gripper start behind the object (inside the workspace) fit.

    ``distance`` must be at most half the workspace's width less a 1 cm margin: then from any
    start inside the workspace some direction (at least the one towards the centre) keeps the goal
    inside it.
    """
    rng = np.random.default_rng(seed)
    margin = 0.01
    low = np.asarray(WORKSPACE_LOW[:2]) + margin
    high = np.asarray(WORKSPACE_HIGH[:2]) - margin
    ws_low, ws_high = np.asarray(WORKSPACE_LOW[:2]), np.asarray(WORKSPACE_HIGH[:2])
    centre, half_width = (low + high) / 2, float(np.min(high - low)) / 2
    if not 0 < distance <= half_width:
        raise ValueError(
            f"push distance {distance} m must be in (0, {half_width:.3f}] m (half the workspace less a "
            "1 cm margin) so that every goal stays inside the workspace"
        )
    tasks = []
    for i in range(n):
        env.reset(seed=seed + i)
        positions = env.object_positions()[:, :2]
        order = [int(j) for j in rng.permutation(len(positions))]
        for k in order:  # a random object with a direction whose goal and gripper start both fit
            start = positions[k]
            back = env.objects[k].footprint + PUSH_CLEARANCE
            for _ in range(100):
                angle = rng.uniform(0, 2 * math.pi)
                u = np.array([math.cos(angle), math.sin(angle)])
                goal, behind = start + distance * u, start - back * u
                if (
                    np.all(goal >= low)
                    and np.all(goal <= high)
                    and np.all(behind >= ws_low)
                    and np.all(behind <= ws_high)
                ):
                    break
            else:
                continue
            break
        else:  # nothing fitted (every object at or past the border): the first towards the centre
            k = order[0]
            start = positions[k]
            back = env.objects[k].footprint + PUSH_CLEARANCE
            to_centre = centre - start
            u = to_centre / max(np.linalg.norm(to_centre), 1e-9)
            angle = math.atan2(u[1], u[0])
            goal = np.clip(start + distance * u, low, high)
            behind = np.clip(start - back * u, ws_low, ws_high)
        yaw = _push_yaw(angle)
        ee_goal = behind + (goal - start)
        tasks.append(
            PushTask(
                seed + i,
                k,
                tuple(map(float, start)),
                tuple(map(float, goal)),
                (float(behind[0]), float(behind[1]), PUSH_HEIGHT, yaw),
                (float(ee_goal[0]), float(ee_goal[1]), PUSH_HEIGHT, yaw),
            )
        )
    return tasks


def goal_image(env, task: PushTask) -> np.ndarray:
    """The goal image of ``task`` in ``env``'s current scene (reset for the task)."""
    return env.render_with_objects({task.object_index: task.goal_xy}, ee=task.ee_goal)


def goal_tensor(image: np.ndarray, device: str | torch.device = "cpu") -> torch.Tensor:
    """uint8 (h, w, 3) -> float (1, 3, h, w) in [0, 1], the predictor's frame format."""
    return torch.from_numpy(image).permute(2, 0, 1).float().div(255.0).unsqueeze(0).to(device)


def run_push_task(env, policy, task: PushTask, steps: int) -> dict:
    """Run one task with ``policy`` (an ``EnvPolicy`` whose planner uses ``goal_distance``)."""
    obs, _ = env.reset(seed=task.seed, options=task.reset_options)
    policy.reset(seed=task.seed)
    device = next(policy.policy.parameters()).device
    policy.policy.set_goal(goal_tensor(goal_image(env, task), device))
    goal = np.asarray(task.goal_xy)
    initial = float(np.linalg.norm(env.object_positions()[task.object_index, :2] - goal))
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            break
    final = float(np.linalg.norm(env.object_positions()[task.object_index, :2] - goal))
    return {**asdict(task), "initial_distance": initial, "final_distance": final, "success": final < SUCCESS_RADIUS}


def evaluate_control(
    env, policy, tasks: list[PushTask], steps: int, progress: bool = True, desc: str = "control"
) -> dict:
    """Success rate and mean distances over ``tasks``."""
    results = [run_push_task(env, policy, t, steps) for t in tqdm(tasks, desc=desc, unit="task", disable=not progress)]
    return {
        "success_rate": float(np.mean([r["success"] for r in results])) if results else 0.0,
        "mean_final_distance": float(np.mean([r["final_distance"] for r in results])) if results else 0.0,
        "mean_initial_distance": float(np.mean([r["initial_distance"] for r in results])) if results else 0.0,
        "tasks": results,
    }


class _PushTaskPerEpisode:
    """A fresh push task every episode, for collection (``data.collect``): ``reset_options(seed)``
    makes the task of that seed (``make_push_tasks`` with ``distance``) and gives the collector its
    reset options (the gripper start pose); ``reset(seed)`` comes after the collector's reset."""

    def __init__(self, env, distance: float):
        self.env, self.distance = env, distance
        self._task: PushTask | None = None

    def reset_options(self, seed: int) -> dict:
        self._task = make_push_tasks(self.env, 1, seed=int(seed), distance=self.distance)[0]
        return self._task.reset_options

    def reset(self, seed: int | None = None) -> None:
        if self._task is None or self._task.seed != int(seed):
            raise RuntimeError(f"{type(self).__name__}.reset(seed) needs reset_options(seed) before the env's reset")


class GoalPerEpisode(_PushTaskPerEpisode):
    """An ``EnvPolicy`` planning with ``goal_distance`` towards each episode's push task: ``reset(seed)``
    sets the task's goal image. The frames are the push-to-goal rollouts the control evaluates."""

    def __init__(self, policy, env, distance: float):
        super().__init__(env, distance)
        self.policy = policy

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        device = next(self.policy.policy.parameters()).device
        self.policy.reset(seed=seed)
        self.policy.policy.set_goal(goal_tensor(goal_image(self.env, self._task), device))

    def __call__(self, observation):
        return self.policy(observation)


class ScriptedPushPerEpisode(_PushTaskPerEpisode):
    """Each episode's push task solved by a fixed procedure, no model: the held-out ``task`` set that
    is the same bytes whichever model runs the experiment. Each step moves the commanded gripper pose
    in a straight line towards the pose the goal image shows (the object pushed ``distance`` along
    it), at most one action unit per step on each axis, and holds it there. No noise: the episode is
    a function of its seed."""

    def __call__(self, observation) -> np.ndarray:
        from lerobot_advcurio.sim.spec import XYZ_PER_UNIT

        target = self.env.target_pose[:3]
        goal = np.asarray(self._task.ee_goal[:3])
        action = np.zeros(5, dtype=np.float32)
        action[:3] = np.clip((goal - target) / XYZ_PER_UNIT, -1.0, 1.0)
        return action


__all__ = [
    "PUSH_CLEARANCE",
    "PUSH_HEIGHT",
    "SUCCESS_RADIUS",
    "GoalPerEpisode",
    "PushTask",
    "ScriptedPushPerEpisode",
    "goal_image",
    "evaluate_control",
    "goal_tensor",
    "make_push_tasks",
    "run_push_task",
]
