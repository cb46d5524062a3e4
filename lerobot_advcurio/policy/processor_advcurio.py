"""Pre/post-processors of the ``advcurio`` policy: LeRobot's defaults.

In: rename -> add batch dim -> device -> normalise (images IDENTITY, state MEAN_STD, action MIN_MAX,
so the planner works in [-1, 1] action units bounded by the dataset's action range).
Out: unnormalise the action -> cpu.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from .configuration_advcurio import AdvCurioConfig


def make_advcurio_pre_post_processors(
    config: AdvCurioConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats)
