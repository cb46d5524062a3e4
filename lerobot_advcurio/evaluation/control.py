"""Model-predictive control with a trained predictor: push an object to a goal shown as an image.

The paper's control check (visual foresight style): CEM with the ``goal_distance`` objective picks
the action sequences whose predicted frames come closest (pixel MSE) to a goal image; a better
predictor should reach more goals. A task: reset the sim with a seed, pick an object, and render
the goal image with that object moved ``distance`` metres in a random direction that stays inside
the workspace (the arm at its start pose). Success: after ``steps`` steps the object's centre is
within ``success_radius`` of the goal.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from ..sim.domains import WORKSPACE_HIGH, WORKSPACE_LOW

SUCCESS_RADIUS = 0.03  # metres


@dataclass(frozen=True)
class PushTask:
    seed: int
    object_index: int
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]


def make_push_tasks(env, n: int, seed: int, distance: float = 0.06) -> list[PushTask]:
    """``n`` tasks; task ``i`` resets the env with ``seed + i`` (so tasks are reproducible).

    ``distance`` must be at most half the workspace's width less a 1 cm margin: then from any
    start inside the workspace some direction (at least the one towards the centre) keeps the goal
    inside it.
    """
    rng = np.random.default_rng(seed)
    margin = 0.01
    low = np.asarray(WORKSPACE_LOW[:2]) + margin
    high = np.asarray(WORKSPACE_HIGH[:2]) - margin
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
        k = int(rng.integers(len(positions)))
        start = positions[k]
        for _ in range(100):
            angle = rng.uniform(0, 2 * math.pi)
            goal = start + distance * np.array([math.cos(angle), math.sin(angle)])
            if np.all(goal >= low) and np.all(goal <= high):
                break
        else:  # no random direction fitted (an object at or past the border): towards the centre
            to_centre = centre - start
            goal = np.clip(start + distance * to_centre / max(np.linalg.norm(to_centre), 1e-9), low, high)
        tasks.append(PushTask(seed + i, k, tuple(map(float, start)), tuple(map(float, goal))))
    return tasks


def goal_tensor(image: np.ndarray, device: str | torch.device = "cpu") -> torch.Tensor:
    """uint8 (h, w, 3) -> float (1, 3, h, w) in [0, 1], the predictor's frame format."""
    return torch.from_numpy(image).permute(2, 0, 1).float().div(255.0).unsqueeze(0).to(device)


def run_push_task(env, policy, task: PushTask, steps: int) -> dict:
    """Run one task with ``policy`` (an ``EnvPolicy`` whose planner uses ``goal_distance``)."""
    obs, _ = env.reset(seed=task.seed)
    policy.reset(seed=task.seed)
    device = next(policy.policy.parameters()).device
    policy.policy.set_goal(goal_tensor(env.render_with_objects({task.object_index: task.goal_xy}), device))
    goal = np.asarray(task.goal_xy)
    initial = float(np.linalg.norm(env.object_positions()[task.object_index, :2] - goal))
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            break
    final = float(np.linalg.norm(env.object_positions()[task.object_index, :2] - goal))
    return {**asdict(task), "initial_distance": initial, "final_distance": final,
            "success": final < SUCCESS_RADIUS}


def evaluate_control(env, policy, tasks: list[PushTask], steps: int, progress: bool = True, desc: str = "control") -> dict:
    """Success rate and mean distances over ``tasks``."""
    results = [run_push_task(env, policy, t, steps) for t in tqdm(tasks, desc=desc, unit="task", disable=not progress)]
    return {
        "success_rate": float(np.mean([r["success"] for r in results])) if results else 0.0,
        "mean_final_distance": float(np.mean([r["final_distance"] for r in results])) if results else 0.0,
        "mean_initial_distance": float(np.mean([r["initial_distance"] for r in results])) if results else 0.0,
        "tasks": results,
    }


class GoalPerEpisode:
    """An ``EnvPolicy`` planning with ``goal_distance`` towards a fresh push task every episode, for
    collection (``data.collect``): ``reset(seed)`` makes the task of that seed (``make_push_tasks``
    with ``distance``; it resets ``env`` with the seed, the state the collector's own reset gave)
    and sets its goal image. The frames are the push-to-goal rollouts the control evaluates."""

    def __init__(self, policy, env, distance: float):
        self.policy, self.env, self.distance = policy, env, distance

    def reset(self, seed: int | None = None) -> None:
        task = make_push_tasks(self.env, 1, seed=int(seed), distance=self.distance)[0]
        device = next(self.policy.policy.parameters()).device
        goal = self.env.render_with_objects({task.object_index: task.goal_xy})
        self.env.reset(seed=task.seed)  # the scene the episode starts from, as the collector reset it
        self.policy.reset(seed=seed)
        self.policy.policy.set_goal(goal_tensor(goal, device))

    def __call__(self, observation):
        return self.policy(observation)


__all__ = ["SUCCESS_RADIUS", "GoalPerEpisode", "PushTask", "evaluate_control", "goal_tensor", "make_push_tasks", "run_push_task"]
