"""Planning while the robot moves: LeRobot's RTC engine calls the policy in the background with
the actions still to execute; the plan keeps them and scores every candidate from where they
leave the robot."""

from __future__ import annotations

import torch

from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy
from lerobot_advcurio.sim.spec import WORKSPACE_HIGH, WORKSPACE_LOW, XYZ_PER_UNIT


def _policy() -> tuple[AdvCurioPolicy, dict]:
    """An untrained tiny policy with the sim's semantics and workspace stats (the benchmarks')."""
    from lerobot_advcurio.benchmarks.models import _policy as sim_policy, _sim_stats

    torch.manual_seed(0)
    policy = sim_policy("tiny", "cpu", cem_samples=32, cem_elites=4, cem_iterations=2, cem_bf16=False)
    return policy.eval(), _sim_stats()


def test_lerobot_sees_rtc_support():
    from lerobot.inference import supports_rtc_inference

    policy, _ = _policy()
    assert supports_rtc_inference(policy)


def test_the_committed_actions_are_kept_and_the_rest_is_planned_from_where_they_leave_the_robot():
    policy, stats = _policy()
    raw = torch.tensor([[0.10, 0.10, 0.15, 0.0, 0.08]])  # 3 cm from two walls
    s = stats["observation.state"]
    state = (raw - torch.tensor(s["mean"]).float()) / torch.tensor(s["std"]).float()
    obs = {"observation.images.top": torch.rand(1, 3, 48, 64), "observation.state": state}
    # the previous chunk's left-over: three committed steps of +1 cm in x and y, to the walls
    left = torch.zeros(10, 5)
    left[:3, :2] = 0.01 / XYZ_PER_UNIT
    left[:, 4] = -1.0
    with torch.inference_mode():
        plan = policy.predict_action_chunk(obs, inference_delay=3, prev_chunk_left_over=left)
    assert plan.shape == (1, 10, 5)
    assert torch.equal(plan[0, :3], left[:3])
    candidates = policy.last_plan_info["first_candidates"][0]  # (n, H, A), normalised = raw units here
    assert torch.equal(candidates[:, :3], left[:3].expand(candidates.shape[0], -1, -1))
    # every candidate's later targets start from where the committed steps end (at the walls in x
    # and y): none goes further out, though the planner, unaware of the prefix, would allow 3 cm
    targets = raw[0, :3] + (candidates[..., :3] * XYZ_PER_UNIT).cumsum(1)
    eps = 1e-6
    assert (targets <= torch.tensor(WORKSPACE_HIGH) + eps).all() and (
        targets >= torch.tensor(WORKSPACE_LOW) - eps
    ).all()
    # without the prefix the first steps are free
    with torch.inference_mode():
        free = policy.predict_action_chunk(obs, inference_delay=0, prev_chunk_left_over=None)
    assert not torch.equal(free[0, :3], left[:3])
