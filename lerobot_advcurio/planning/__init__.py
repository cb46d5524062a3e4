"""Planning over action sequences (pure torch, no models, no LeRobot): batched bounded CEM and objectives."""

from lerobot_advcurio.planning.cem import CEMConfig, cem_plan
from lerobot_advcurio.planning.objectives import OBJECTIVES, curiosity, disagreement, goal_distance, random_scores

__all__ = ["OBJECTIVES", "CEMConfig", "cem_plan", "curiosity", "disagreement", "goal_distance", "random_scores"]
