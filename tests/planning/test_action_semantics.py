"""What an action means, declared: the planner keeps candidates to what the robot will do, for the
sim (as before, bit for bit) and for robots whose state and actions are laid out otherwise."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import torch
from fixture_paths import FIXTURES
from lerobot.configs import FeatureType, PolicyFeature

from lerobot_advcurio.policy.configuration_advcurio import SIM_NAMES, SIM_SEMANTICS, AdvCurioConfig
from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy

DATA = FIXTURES
CHECKPOINT = DATA / "tiny_checkpoint_2026_12"

# a joint-space arm (SO-101-like): 5 joint angles, 5 velocities, the gripper, then the end effector's
# position; absolute joint targets and an absolute gripper in [0, 1] with 0 = closed
JOINTS = [f"joint{i}.pos" for i in range(5)]
ARM_STATE = [*JOINTS, *(f"joint{i}.vel" for i in range(5)), "gripper.pos", "ee_x.pos", "ee_y.pos", "ee_z.pos"]
ARM_ACTIONS = [*JOINTS, "gripper.pos"]


def plans_of(policy: AdvCurioPolicy) -> dict:
    """CEM plans at fixed inputs: a state in the middle and one pushed towards the walls (the
    projection acts there), with the gripper closed by the last action."""
    c = policy.config
    c.cem_bf16, c.cem_workers, c.channels_last = False, 1, False
    g = torch.Generator().manual_seed(1)
    out = {}
    for name, shift in (("middle", 0.0), ("wall", 3.0)):
        context = torch.rand(1, c.context_frames, 3, 48, 64, generator=g)
        states = torch.randn(1, c.context_frames, 5, generator=g) * 0.3
        states[..., :3] += shift
        past = torch.rand(1, c.context_frames - 1, 5, generator=g) * 2 - 1
        past[..., -1] = 1.0
        policy.eval()
        torch.manual_seed(0)
        with torch.inference_mode():
            out[name] = policy.plan(context, states, past)[0]
    return out


def test_the_sim_path_plans_as_before_bit_for_bit():
    """The committed checkpoint (sim data, saved before semantics were declarable) plans what it
    planned then; declared as the sim's semantics it plans exactly the same; without the projection
    the plan at the wall differs (the stored plans do test the projection)."""
    from lerobot_advcurio.policy.runner import load_policy

    stored = json.loads((DATA / "tiny_checkpoint_2026_12_plans.json").read_text())
    policy, _, _ = load_policy(CHECKPOINT)
    legacy = plans_of(policy)
    for name in ("middle", "wall"):  # float tolerance across CPU classes; bit-identical on one machine
        torch.testing.assert_close(legacy[name], torch.tensor(stored[name]), rtol=0, atol=1e-5)
    for key, value in {**SIM_SEMANTICS, **SIM_NAMES}.items():
        setattr(policy.config, key, value)
    declared = plans_of(policy)
    assert all(torch.equal(legacy[n], declared[n]) for n in legacy)
    policy.config.action_mode, policy.config.autograsp_z = "none", None
    assert not torch.equal(plans_of(policy)["wall"], legacy["wall"])


def _config(**kw) -> AdvCurioConfig:
    return AdvCurioConfig(preset="tiny", device="cpu", cem_samples=32, cem_elites=4, cem_iterations=2, **kw)


def _with_features(cfg: AdvCurioConfig, state_dim: int, action_dim: int) -> AdvCurioConfig:
    cfg.input_features = {
        "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 48, 64)),
        "observation.state": PolicyFeature(FeatureType.STATE, (state_dim,)),
    }
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (action_dim,))}
    return cfg


class _Meta:
    def __init__(self, state_names, action_names):
        self.features = {
            "observation.state": {"names": list(state_names)},
            "action": {"names": list(action_names)},
        }


def test_the_feature_names_decide_the_defaults(caplog):
    """Sim names give the sim's semantics; other names give none (no clipping of joint angles as if
    they were a Cartesian box), with one log line saying how to declare them."""
    sim = AdvCurioPolicy(_with_features(_config(), 5, 5), dataset_meta=_Meta(*SIM_NAMES.values()))
    assert {k: getattr(sim.config, k) for k in SIM_SEMANTICS} == SIM_SEMANTICS
    with caplog.at_level(logging.WARNING):
        arm = AdvCurioPolicy(
            _with_features(_config(), len(ARM_STATE), len(ARM_ACTIONS)), dataset_meta=_Meta(ARM_STATE, ARM_ACTIONS)
        )
    assert arm.config.action_mode == "none" and arm.config.autograsp_z is None
    assert arm.config.state_names == tuple(ARM_STATE)
    assert sum("--policy.action_mode" in r.getMessage() for r in caplog.records) == 1
    stats = _arm_stats()
    arm.pin_stats(stats)
    assert arm.feasible_candidates(torch.zeros(1, len(ARM_STATE)), None) is None  # bounded to [-1, 1] only


def _arm_stats() -> dict:
    s_low = np.array([-2.0] * 5 + [-5.0] * 5 + [0.0, -0.3, -0.3, 0.0])
    s_high = np.array([2.0] * 5 + [5.0] * 5 + [1.0, 0.3, 0.3, 0.4])
    return {
        "observation.state": {"mean": (s_low + s_high) / 2, "std": (s_high - s_low) / 4, "min": s_low, "max": s_high},
        "action": {"min": np.array([-2.0] * 5 + [0.0]), "max": np.array([2.0] * 5 + [1.0])},
    }


def _normalise_state(raw: torch.Tensor, stats: dict) -> torch.Tensor:
    s = stats["observation.state"]
    return (raw - torch.tensor(s["mean"]).float()) / torch.tensor(s["std"]).float()


def test_absolute_joint_targets_stay_inside_the_declared_box_and_nothing_else_is_clipped():
    limits = (-1.0, 1.0)  # narrower than the data's +-2 rad: clipping must happen
    cfg = _config(
        action_mode="absolute",
        position_features=tuple(JOINTS),
        workspace_low=(limits[0],) * 5,
        workspace_high=(limits[1],) * 5,
        gripper_index=5,
        gripper_range=(1.0, 0.0),
    )
    stats = _arm_stats()
    torch.manual_seed(0)
    policy = AdvCurioPolicy(
        _with_features(cfg, len(ARM_STATE), len(ARM_ACTIONS)),
        dataset_stats=stats,
        dataset_meta=_Meta(ARM_STATE, ARM_ACTIONS),
    ).eval()
    state = _normalise_state(torch.zeros(1, len(ARM_STATE)), stats)
    with torch.inference_mode():
        policy.predict_action_chunk({"observation.images.top": torch.rand(1, 3, 48, 64), "observation.state": state})
    first = policy.last_plan_info["first_candidates"][0]
    (raw,) = policy.to_robot_units(actions=first)
    joints, grip = raw[..., :5], raw[..., 5]
    assert joints.min() >= limits[0] - 1e-5 and joints.max() <= limits[1] + 1e-5
    assert (joints.abs() > limits[1] - 1e-5).any()  # some candidates were clipped at the limit
    # the gripper is sampled over its whole range: not clipped by any box
    assert grip.min() < 0.1 and grip.max() > 0.9


def test_delta_motion_reads_the_declared_state_dims_only():
    """End-effector motion on a joint-space state: the projection reads the EE position at dims
    11-13, keeps every target inside the box, and ignores the joint angles entirely."""
    ee = ("ee_x.pos", "ee_y.pos", "ee_z.pos")
    cfg = _config(
        action_mode="delta",
        position_features=ee,
        motion_per_action=(0.02, 0.02, 0.02),
        workspace_low=(-0.2, -0.2, 0.0),
        workspace_high=(0.2, 0.2, 0.3),
    )
    stats = _arm_stats()
    policy = AdvCurioPolicy(
        _with_features(cfg, len(ARM_STATE), 6),
        dataset_stats=stats,
        dataset_meta=_Meta(ARM_STATE, [*ee, "a3", "a4", "a5"]),
    ).eval()
    raw_state = torch.zeros(1, len(ARM_STATE))
    raw_state[0, 11:14] = torch.tensor([0.19, -0.19, 0.29])  # near a corner of the box
    g = torch.Generator().manual_seed(0)
    samples = torch.rand(64, 10, 6, generator=g) * 2 - 1
    index = torch.zeros(64, dtype=torch.long)
    out = policy.feasible_candidates(_normalise_state(raw_state, stats), None)(samples, index)
    (motion,) = policy.to_robot_units(actions=out)
    targets = raw_state[0, 11:14] + (motion[..., :3] * 0.02).cumsum(1)
    assert (targets >= torch.tensor([-0.2, -0.2, 0.0]) - 1e-5).all()
    assert (targets <= torch.tensor([0.2, 0.2, 0.3]) + 1e-5).all()
    assert not torch.equal(out, samples)  # the corner clipped some motion
    assert torch.equal(out[..., 3:], samples[..., 3:])  # the other action dims untouched
    other = raw_state.clone()
    other[0, :11] = torch.linspace(-1.5, 1.5, 11)  # other joint angles, velocities, gripper
    again = policy.feasible_candidates(_normalise_state(other, stats), None)(samples, index)
    assert torch.equal(out, again)


@pytest.mark.parametrize(
    "kw, names, message",
    [
        ({"action_mode": "sideways"}, None, "unknown action_mode 'sideways'"),
        ({"action_mode": "absolute"}, None, "needs --policy.position_features"),
        ({"action_mode": "delta", "position_features": ("ee_x.pos",)}, None, "needs --policy.motion_per_action"),
        (
            {"action_mode": "absolute", "position_features": ("joint9.pos",)},
            (ARM_STATE, ARM_ACTIONS),
            r"position_features \['joint9.pos'\] are not in the dataset's observation.state names",
        ),
        (
            {
                "action_mode": "absolute",
                "position_features": tuple(JOINTS),
                "gripper_index": 2,
                "gripper_range": (1, 0),
            },
            (ARM_STATE, ARM_ACTIONS),
            "gripper_index 2 is one of the 5 motion dims",
        ),
        (
            {"action_mode": "absolute", "position_features": tuple(JOINTS), "gripper_index": 5},
            (ARM_STATE, ARM_ACTIONS),
            "gripper_index needs --policy.gripper_range",
        ),
        (
            {"action_mode": "absolute", "position_features": tuple(JOINTS), "autograsp_z": 0.05},
            (ARM_STATE, ARM_ACTIONS),
            "autograsp_z needs action_mode=delta",
        ),
        (
            {"action_mode": "absolute", "position_features": tuple(JOINTS), "workspace_low": (0.0,) * 4},
            (ARM_STATE, ARM_ACTIONS),
            "workspace_low needs 5 values",
        ),
    ],
)
def test_inconsistent_semantics_are_one_line_errors(kw, names, message):
    with pytest.raises(ValueError, match=message) as err:
        cfg = _with_features(_config(**kw), len(ARM_STATE), len(ARM_ACTIONS))
        AdvCurioPolicy(cfg, dataset_meta=_Meta(*names) if names else None)
    assert "\n" not in str(err.value)


def test_a_fine_tune_on_another_robots_data_is_refused():
    cfg = _with_features(_config(), 5, 5)
    AdvCurioPolicy(cfg, dataset_meta=_Meta(*SIM_NAMES.values()))
    with pytest.raises(ValueError, match="observation.state names .* differ .* fine-tune on data of the same robot"):
        cfg.resolve_semantics(ARM_STATE[:5], SIM_NAMES["action_names"])


def test_the_semantics_are_cli_flags_and_dict_names_are_read_in_order():
    import draccus

    cfg = draccus.parse(
        AdvCurioConfig,
        args=[
            "--action_mode=absolute",
            "--position_features=[motor_0,motor_1]",
            "--workspace_low=[0,0]",
            "--workspace_high=[512,512]",
        ],
    )
    assert cfg.position_features == ("motor_0", "motor_1") and cfg.workspace_high == (512.0, 512.0)
    _with_features(cfg, 2, 2)
    cfg.resolve_semantics({"motors": ["motor_0", "motor_1"]}, {"motors": ["motor_0", "motor_1"]})
    assert cfg.state_names == ("motor_0", "motor_1") and cfg.position_indices() == [0, 1]
