"""Pure-PyTorch models: the flow video predictor M and the trajectory discriminator D.

``predictor`` and ``discriminator`` are the reference architectures (and the training code path);
``fast`` holds their subclasses with the planning fast paths, which the policy instantiates.
Nothing in this package imports LeRobot; ``lerobot_advcurio.policy`` adapts these modules.
"""

from lerobot_advcurio.models.discriminator import (
    DISCRIMINATOR_PRESETS,
    DiscriminatorConfig,
    TrajectoryDiscriminator,
    call_detached,
    discriminator_loss,
    generator_adversarial_loss,
    realism,
)
from lerobot_advcurio.models.predictor import (
    PREDICTOR_PRESETS,
    ContextEncoding,
    FlowPredictor,
    PredictorConfig,
    scheduled_sampling_prob,
    warp,
)

__all__ = [
    "DISCRIMINATOR_PRESETS",
    "PREDICTOR_PRESETS",
    "ContextEncoding",
    "DiscriminatorConfig",
    "FlowPredictor",
    "PredictorConfig",
    "TrajectoryDiscriminator",
    "call_detached",
    "discriminator_loss",
    "generator_adversarial_loss",
    "realism",
    "scheduled_sampling_prob",
    "warp",
]
