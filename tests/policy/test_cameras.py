"""Any camera, any size: the policy predicts one chosen camera, at a frame size of its own, and
plans on frames of another size (resized to cover, centre-cropped)."""

from __future__ import annotations

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature

from lerobot_advcurio.policy.configuration_advcurio import SIM_NAMES, SIM_SEMANTICS, AdvCurioConfig
from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy, fit_frames


def _two_camera_config(**kw) -> AdvCurioConfig:
    cfg = AdvCurioConfig(preset="tiny", device="cpu", cem_samples=8, cem_elites=2, cem_iterations=1, **kw)
    cfg.input_features = {
        "observation.images.front": PolicyFeature(FeatureType.VISUAL, (3, 84, 84)),
        "observation.images.wrist": PolicyFeature(FeatureType.VISUAL, (3, 84, 84)),
        "observation.state": PolicyFeature(FeatureType.STATE, (5,)),
    }
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    return cfg


def test_several_cameras_need_image_key_and_the_others_are_not_inputs():
    with pytest.raises(ValueError, match=r"2 cameras .* --policy.image_key=observation.images.front") as err:
        AdvCurioPolicy(_two_camera_config())
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="image_key=observation.images.top is not a camera of the dataset"):
        AdvCurioPolicy(_two_camera_config(image_key="observation.images.top"))
    policy = AdvCurioPolicy(_two_camera_config(image_key="observation.images.wrist"))
    c = policy.config
    assert c.image_key == "observation.images.wrist" and c.image_size == (80, 80)  # 84 rounded down to x8
    assert [k for k, v in c.input_features.items() if v.type is FeatureType.VISUAL] == ["observation.images.wrist"]


def test_fit_frames_keeps_same_size_frames_and_crops_to_the_aspect():
    frames = torch.rand(2, 3, 48, 64)
    assert fit_frames(frames, (48, 64)) is frames  # the sim's path: untouched
    square = torch.zeros(1, 3, 96, 96)
    square[..., :, :48] = 1.0  # left half white
    out = fit_frames(square, (48, 64))
    assert out.shape == (1, 3, 48, 64)
    # resized to 64 x 64 and cropped to 48 rows: columns keep the left/right split
    assert out[..., :, :28].min() > 0.99 and out[..., :, 36:].max() < 0.01
    clip = torch.rand(2, 12, 3, 84, 84)  # a training clip (B, T, 3, H, W)
    assert fit_frames(clip, (80, 80)).shape == (2, 12, 3, 80, 80)


def test_a_model_trained_at_one_size_trains_and_plans_on_frames_of_another():
    cfg = AdvCurioConfig(
        preset="tiny",
        device="cpu",
        cem_samples=8,
        cem_elites=2,
        cem_iterations=1,
        image_size=(48, 64),
        **SIM_SEMANTICS,
        **SIM_NAMES,
    )
    cfg.input_features = {
        "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 96, 96)),
        "observation.state": PolicyFeature(FeatureType.STATE, (5,)),
    }
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    torch.manual_seed(0)
    policy = AdvCurioPolicy(cfg)
    t = cfg.context_frames + cfg.horizon
    batch = {
        "observation.images.top": torch.rand(2, t, 3, 96, 96),
        "observation.state": torch.randn(2, t, 5),
        "action": torch.rand(2, cfg.context_frames - 1 + cfg.horizon, 5) * 2 - 1,
    }
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)
    policy.eval()
    with torch.inference_mode():
        action = policy.select_action(
            {"observation.images.top": torch.rand(1, 3, 120, 90), "observation.state": torch.zeros(1, 5)}
        )
    assert action.shape == (1, 5) and torch.isfinite(action).all()
