"""Planning over action sequences (pure torch, no models, no LeRobot): batched bounded CEM."""

from .cem import CEMConfig, cem_plan

__all__ = ["CEMConfig", "cem_plan"]
