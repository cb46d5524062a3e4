"""lerobot-advcurio: adversarial curiosity for LeRobot.

Importing this package is light: it registers the gym id ``lerobot_advcurio/BinArm-v0`` (lazily,
by entry point) and, when LeRobot is installed, the ``advcurio`` policy and env configs. MuJoCo and the torch
models are imported only when used.
"""

from __future__ import annotations

import os

__version__ = "0.1.0"

# OpenMP threads that spin while waiting make torch 10-20x slower as soon as another process
# competes for the cores (measured here: a CEM replan 13-20 s instead of 1 s on 2 busy cores).
# Sleeping waits cost nothing measurable alone. Only takes effect if set before torch starts its
# thread pool, i.e. for our CLIs and the lerobot-train runs they start; set it yourself otherwise.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# The AV1 encoder (SVT-AV1, through PyAV) prints ~50 info lines per encoded video unless told to
# report errors only; every LeRobot tool that imports this plugin (lerobot-record, -rollout ...) too.
os.environ.setdefault("SVT_LOG", "1")


def _register() -> None:
    import gymnasium as gym

    from .sim import GYM_ID

    if GYM_ID not in gym.registry:
        gym.register(id=GYM_ID, entry_point="lerobot_advcurio.sim.env:BinArmEnv")
    try:
        from .policy import (
            configuration_advcurio,  # noqa: F401  (registers policy type "advcurio")
            processor_advcurio,  # noqa: F401  (registers the pinned (un)normaliser steps)
        )
        from .sim import (
            lerobot_env,  # noqa: F401  (registers EnvConfig type "advcurio")
            lerobot_robot,  # noqa: F401  (registers RobotConfig type "advcurio_sim")
        )
    except ImportError:  # lerobot not installed: the sim and gym id still work
        return
    _shorten_torchcodec_fallback()


FALLBACK_LINE = "torchcodec cannot load (no system FFmpeg libraries): LeRobot decodes videos with PyAV"


class _TorchcodecFallbackFilter:
    """Shortens LeRobot's warning that torchcodec is installed but cannot load (a ~110-line
    traceback of every FFmpeg version it tried) to :data:`FALLBACK_LINE`, once per process; other
    records pass."""

    said = False

    def filter(self, record) -> bool:
        if "'torchcodec' is installed but cannot be loaded" in str(record.msg):
            if self.said:  # LeRobot probes once per config it builds: say it once
                return False
            self.said = True
            record.msg, record.args = FALLBACK_LINE, ()
        return True


def _shorten_torchcodec_fallback() -> None:
    # LeRobot's video-backend probe logs on this logger; every stock CLI imports this plugin
    # (register_third_party_plugins) before it parses its config, which runs the probe.
    import logging

    logger = logging.getLogger("lerobot.utils.import_utils")
    if not any(isinstance(f, _TorchcodecFallbackFilter) for f in logger.filters):
        logger.addFilter(_TorchcodecFallbackFilter())


_register()
