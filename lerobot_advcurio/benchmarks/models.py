"""The untrained policies and synthetic batches the benchmarks time (no dataset needed)."""

from __future__ import annotations


def _policy(preset: str, device, **overrides):
    """An untrained advcurio policy for 48x64 frames, 5-D state and actions (no dataset needed)."""
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_advcurio.policy.configuration_advcurio import SIM_NAMES, SIM_SEMANTICS, AdvCurioConfig
    from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy

    # the planning rows keep one CEM budget across presets and history (200 x 3, 10 elites), not
    # the preset defaults
    # the sim's action semantics (what a policy trained on sim data resolves them to)
    overrides = {"cem_samples": 200, "cem_iterations": 3, "cem_elites": 10, **SIM_SEMANTICS, **SIM_NAMES, **overrides}
    cfg = AdvCurioConfig(preset=preset, device=str(device), **overrides)
    cfg.input_features = {
        "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 48, 64)),
        "observation.state": PolicyFeature(FeatureType.STATE, (5,)),
    }
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    return AdvCurioPolicy(cfg, dataset_stats=_sim_stats()).to(device)


def _sim_stats() -> dict:
    """Stats like a sim dataset's (the workspace as the state range, actions in [-1, 1]), so that
    planning runs with its workspace projection and autograsp rule, as on real data."""
    import numpy as np

    from lerobot_advcurio.sim.spec import WORKSPACE_HIGH, WORKSPACE_LOW

    low, high = np.array([*WORKSPACE_LOW, -1.57, 0.0]), np.array([*WORKSPACE_HIGH, 1.57, 0.09])
    return {
        "observation.state": {"mean": (low + high) / 2, "std": (high - low) / 4, "min": low, "max": high},
        "action": {"min": -np.ones(5), "max": np.ones(5)},
    }


def _synthetic_batch(policy, batch_size: int, device) -> dict:
    import torch

    c = policy.config
    t = c.context_frames + c.horizon
    g = torch.Generator().manual_seed(0)
    return {
        "observation.images.top": torch.rand(batch_size, t, 3, 48, 64, generator=g).to(device),
        "observation.state": torch.randn(batch_size, t, 5, generator=g).to(device),
        "action": torch.rand(batch_size, c.context_frames - 1 + c.horizon, 5, generator=g).to(device) * 2 - 1,
    }
