"""The LeRobot ``advcurio`` policy: config (light), modeling and processors (import on use)."""

from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig

__all__ = ["AdvCurioConfig"]
