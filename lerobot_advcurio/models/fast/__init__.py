"""Fast paths of the predictor M and the discriminator D, for planning (pure PyTorch).

``FastFlowPredictor`` and ``FastTrajectoryDiscriminator`` subclass the reference modules of
``models/predictor.py`` and ``models/discriminator.py``: same submodules, parameters and
state-dict keys (a checkpoint loads into either), same function. Each decides per call whether
its fast path applies (no autograd, or no gradient to D's frames) and otherwise runs the
reference's code. Nothing here is imported by the reference modules.
"""

from lerobot_advcurio.models.fast.discriminator import FastTrajectoryDiscriminator
from lerobot_advcurio.models.fast.layout import PLANNING_LAYOUTS, mixed_layout_convs, set_planning_layout
from lerobot_advcurio.models.fast.predictor import FastContextEncoding, FastFlowPredictor, LowerLevels

__all__ = [
    "PLANNING_LAYOUTS",
    "FastContextEncoding",
    "FastFlowPredictor",
    "FastTrajectoryDiscriminator",
    "LowerLevels",
    "mixed_layout_convs",
    "set_planning_layout",
]
