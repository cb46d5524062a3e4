"""Candidates are what the robot does: workspace-bounded motion, the autograsp gripper, commanded vs applied."""

import numpy as np
import pytest
import torch

from lerobot_advcurio.planning import feasible
from lerobot_advcurio.planning.cem import CEMConfig, cem_plan, tie_rate
from lerobot_advcurio.planning.feasible import autograsp_grip, project_motion
from lerobot_advcurio.sim import env as sim_env
from lerobot_advcurio.sim.env import BinArmEnv
from lerobot_advcurio.sim.spec import WORKSPACE_HIGH, WORKSPACE_LOW


def test_projection_matches_the_sims_clipping():
    """The sim clips its target after every step; the projection gives the same targets."""
    env = BinArmEnv("B", render_mode=None)
    env.reset(seed=4, options={"ee_start": [0.11, -0.12, 0.05, 0.0]})
    rng = np.random.default_rng(0)
    commands = rng.uniform(-1, 1, (12, 5)) + np.array([1.0, -1.0, -1.0, 0, 0])  # into a corner
    commands = np.clip(commands, -1, 1)
    start = torch.tensor(env.target_pose[:3])[None]
    targets = []
    for a in commands:
        env.step(a)
        targets.append(env.target_pose[:3])
    env.close()
    motion = torch.tensor(commands[None, :, :3] * sim_env.XYZ_PER_UNIT)
    moved, reached = project_motion(motion, start, torch.tensor(WORKSPACE_LOW), torch.tensor(WORKSPACE_HIGH))
    assert torch.allclose(reached[0], torch.tensor(np.array(targets)), atol=1e-12)
    assert torch.allclose(start + moved.cumsum(1), reached)
    inside = (reached[0] > torch.tensor(WORKSPACE_LOW)) & (reached[0] < torch.tensor(WORKSPACE_HIGH))
    # where the target stayed strictly inside, the commanded motion passed unchanged
    assert torch.equal(moved[0][inside], motion[0][inside])


def test_autograsp_rule():
    z = torch.tensor([[0.10, 0.04, 0.05, 0.02], [0.10, 0.10, 0.10, 0.10]])
    grip = autograsp_grip(z, 0.045, holding=torch.tensor([False, True]))
    assert grip.tolist() == [[-1, 1, -1, 1], [1, 1, 1, 1]]


def test_commanded_and_applied_actions_differ_exactly_where_the_sim_clipped():
    env = BinArmEnv("B", render_mode=None)
    env.reset(seed=2, options={"ee_start": [0.12, 0.0, 0.1, 1.5]})
    clipped_steps = free_steps = 0
    for a in ([1, 0, 0, 0, 0], [1, 0.5, -0.3, 1, 0], [-0.5, 0.2, 0.1, -0.4, 1], [0.3, 0.3, 0.3, 0.3, -1]):
        before = env.target_pose
        a = np.array(a, dtype=np.float32)
        _, _, _, _, info = env.step(a)
        wanted = before + a[:4].astype(np.float64) * ([sim_env.XYZ_PER_UNIT] * 3 + [sim_env.YAW_PER_UNIT])
        clipped = np.abs(env.target_pose - wanted) > 1e-12
        assert np.array_equal(info["action"][:4], np.float32(a[:4]))  # the command, clipped to [-1, 1]
        assert np.array_equal(info["action"][:4] != info["applied_action"][:4], clipped)
        assert info["action"][4] == info["applied_action"][4] in (-1.0, 1.0)  # the gripper as applied
        clipped_steps += clipped.any()
        free_steps += not clipped.any()
    env.close()
    assert clipped_steps and free_steps


def test_cem_scores_and_returns_only_feasible_candidates():
    """CEM samples 2 dims, ``feasible`` adds a derived third; every scored candidate has it."""
    seen = []

    def complete(samples, index):
        return torch.cat([samples.clamp(-0.5, 0.5), samples[..., :1].sign()], dim=2)

    def objective(candidates, index):
        seen.append(candidates)
        return (candidates[..., 0] - 0.4).square().sum(1)

    cfg = CEMConfig(samples=32, iterations=3, elites=4, init_std=1.0)
    plan, info = cem_plan(
        objective,
        batch_size=2,
        horizon=4,
        action_dim=2,
        config=cfg,
        feasible=complete,
        generator=torch.Generator().manual_seed(0),
    )
    assert plan.shape == (2, 4, 3) and info["first_candidates"].shape == (2, 32, 4, 3)
    for c in [*seen, plan]:
        assert c.shape[-1] == 3 and c[..., :2].abs().max() <= 0.5
        assert torch.equal(c[..., 2], c[..., 0].sign())


def test_tie_rate():
    scores = torch.tensor([[1.0, 2.0, 2.0, 3.0], [1.0, 1.0, 1.0, 1.0], [4.0, 3.0, 2.0, 1.0]])
    assert tie_rate(scores).tolist() == [0.5, 1.0, 0.0]


@pytest.mark.parametrize("corner", [(0.129, 0.129, 0.2), (-0.129, -0.129, 0.015)])
def test_curious_replan_at_a_wall_keeps_every_candidate_inside(corner):
    """A policy whose state says 'at the wall' plans no candidate whose target leaves the workspace."""
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_advcurio.policy.configuration_advcurio import SIM_NAMES, SIM_SEMANTICS, AdvCurioConfig
    from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy

    cfg = AdvCurioConfig(
        preset="tiny",
        device="cpu",
        cem_samples=32,
        cem_elites=4,
        cem_iterations=2,
        cem_bf16=False,
        **SIM_SEMANTICS,
        **SIM_NAMES,
    )
    cfg.input_features = {
        "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 48, 64)),
        "observation.state": PolicyFeature(FeatureType.STATE, (5,)),
    }
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    low, high = np.array([*WORKSPACE_LOW, -1.5, 0.0]), np.array([*WORKSPACE_HIGH, 1.5, 0.1])
    stats = {
        "observation.state": {"mean": (low + high) / 2, "std": (high - low) / 4, "min": low, "max": high},
        "action": {"min": -np.ones(5), "max": np.ones(5)},
    }
    torch.manual_seed(0)
    policy = AdvCurioPolicy(cfg, dataset_stats=stats).eval()
    raw = torch.tensor([[*corner, 0.0, 0.08]], dtype=torch.float32)
    state = (raw - torch.tensor(stats["observation.state"]["mean"]).float()) / torch.tensor(
        stats["observation.state"]["std"]
    ).float()
    with torch.inference_mode():
        policy.predict_action_chunk({"observation.images.top": torch.rand(1, 3, 48, 64), "observation.state": state})
    candidates = policy.last_plan_info["first_candidates"][0]  # (n, H, A), normalised = raw here
    targets = raw[0, :3] + (candidates[..., :3] * feasible.XYZ_PER_UNIT).cumsum(1)
    eps = 1e-6
    assert (targets >= torch.tensor(WORKSPACE_LOW) - eps).all() and (
        targets <= torch.tensor(WORKSPACE_HIGH) + eps
    ).all()
    # the gripper column is the autograsp rule of each candidate's target height (nothing held)
    rule = torch.where(targets[..., 2] < feasible.AUTOGRASP_Z, 1.0, -1.0)
    clear = (targets[..., 2] - feasible.AUTOGRASP_Z).abs() > 1e-5  # not at the threshold up to rounding
    assert set(candidates[..., 4].unique().tolist()) <= {-1.0, 1.0}
    assert torch.equal(candidates[..., 4][clear], rule[clear])
    # and without the projection the same planner would have pushed through the walls
    policy.config.action_mode, policy.config.autograsp_z = "none", None
    policy.reset()
    with torch.inference_mode():
        policy.predict_action_chunk({"observation.images.top": torch.rand(1, 3, 48, 64), "observation.state": state})
    free = policy.last_plan_info["first_candidates"][0]
    free_targets = raw[0, :3] + (free[..., :3] * feasible.XYZ_PER_UNIT).cumsum(1)
    assert (
        (free_targets < torch.tensor(WORKSPACE_LOW) - eps) | (free_targets > torch.tensor(WORKSPACE_HIGH) + eps)
    ).any()


def test_d_auc_is_one_on_separable_scores_and_half_on_identical():
    from lerobot_advcurio.experiments.transfer.prediction import roc_auc

    assert roc_auc(torch.tensor([3.0, 2.5, 4.0]), torch.tensor([-1.0, 0.0, 2.4, 1.0])) == 1.0
    assert roc_auc(torch.zeros(4), torch.zeros(4)) == 0.5


def test_spearman():
    from lerobot_advcurio.experiments.transfer.oracle import spearman

    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert spearman([1, 2, 2, 3], [1, 2, 3, 4]) == pytest.approx(0.9486833)  # average ranks for the ties
    assert np.isnan(spearman([1, 1, 1], [1, 2, 3]))
