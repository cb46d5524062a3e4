"""The LeRobot ``advcurio`` policy: config (light), modeling and processors (import on use)."""

from .configuration_advcurio import AdvCurioConfig

__all__ = ["AdvCurioConfig"]
