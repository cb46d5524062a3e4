"""Pre/post-processors of the ``advcurio`` policy, with normalisation stats pinned at pretraining.

In: rename -> add batch dim -> device -> LeRobot's normaliser -> the pinned normaliser.
Out: the pinned unnormaliser -> LeRobot's unnormaliser -> cpu.

``lerobot-train --policy.path=...`` rebuilds LeRobot's own (un)normaliser steps with the
fine-tuning dataset's stats. A curious and a random fine-tune would then see the same state or
action through different scalings, and both would drift from the pretrained model's inputs. So
LeRobot's steps are left as identities (``config.normalization_mapping``) and the normalisation
(``config.pinned_normalization_mapping``: state MEAN_STD, action MIN_MAX, so the planner works in
[-1, 1] action units) is done by two steps of their own names, which no stock override reaches:
they keep the stats of the data the model was first trained on through every fine-tune.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.processor import (
    NormalizerProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    UnnormalizerProcessorStep,
)
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines

from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig


@ProcessorStepRegistry.register(name="advcurio_pinned_normalizer")
@dataclass
class PinnedNormalizerStep(NormalizerProcessorStep):
    """LeRobot's normaliser under a name of its own: its stats are the pretraining data's for good."""


@ProcessorStepRegistry.register(name="advcurio_pinned_unnormalizer")
@dataclass
class PinnedUnnormalizerStep(UnnormalizerProcessorStep):
    """LeRobot's unnormaliser under a name of its own (see :class:`PinnedNormalizerStep`)."""


def make_advcurio_pre_post_processors(
    config: AdvCurioConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    s = make_default_policy_processor_steps(config, dataset_stats)
    pinned = config.pinned_normalization_mapping
    normalize = PinnedNormalizerStep(
        features={**config.input_features, **config.output_features}, norm_map=pinned, stats=dataset_stats
    )
    unnormalize = PinnedUnnormalizerStep(features=config.output_features, norm_map=pinned, stats=dataset_stats)
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, s.to_device, s.normalize, normalize],
        output_steps=[unnormalize, s.unnormalize, s.to_cpu],
    )
