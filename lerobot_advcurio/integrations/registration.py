"""Registration of the plugin with gymnasium and LeRobot, run on ``import lerobot_advcurio``.

LeRobot's stock CLIs import every installed ``lerobot_policy_*`` distribution before they parse
their configs (``register_third_party_plugins``); ours imports :mod:`lerobot_advcurio`, which calls
:func:`register`.
"""

from __future__ import annotations

import logging


def register() -> None:
    """Register the gym id and, when LeRobot is installed, the policy, env and robot configs."""
    from lerobot_advcurio.sim import register_gym_id

    register_gym_id()
    try:
        from lerobot_advcurio.integrations import (
            lerobot_env,  # noqa: F401  (registers EnvConfig type "advcurio")
            lerobot_robot,  # noqa: F401  (registers RobotConfig type "advcurio_sim")
        )
        from lerobot_advcurio.policy import (
            configuration_advcurio,  # noqa: F401  (registers policy type "advcurio")
            processor_advcurio,  # noqa: F401  (registers the pinned (un)normaliser steps)
        )
    except ImportError:  # lerobot not installed: the sim and gym id still work
        return
    _shorten_torchcodec_fallback()
    _quiet_ffmpeg()


def _quiet_ffmpeg() -> None:
    """FFmpeg's global log level to WARNING: LeRobot's video writers hand FFmpeg's log back to
    its terminal callback after each video, which then prints an INFO line per file ("moving the
    moov atom ..."); stock tools (lerobot-record, lerobot-rollout) import this plugin first."""
    try:
        import av
    except ImportError:
        return
    av.logging.set_libav_level(av.logging.WARNING)


FALLBACK_LINE = "torchcodec cannot load (no system FFmpeg libraries): LeRobot decodes videos with PyAV"


class _TorchcodecFallbackFilter:
    """Shortens LeRobot's warning that torchcodec is installed but cannot load (a ~110-line
    traceback of every FFmpeg version it tried) to :data:`FALLBACK_LINE`, once per process; other
    records pass."""

    said = False

    def filter(self, record) -> bool:
        if "'torchcodec' is installed but cannot" in str(record.msg):  # "be loaded" (0.6), "decode videos" (0.7)
            if self.said:  # LeRobot probes once per config it builds: say it once
                return False
            self.said = True
            record.msg, record.args = FALLBACK_LINE, ()
        return True


def _shorten_torchcodec_fallback() -> None:
    # LeRobot's video-backend probe logs on this logger; every stock CLI imports this plugin
    # (register_third_party_plugins) before it parses its config, which runs the probe.
    logger = logging.getLogger("lerobot.utils.import_utils")
    if not any(isinstance(f, _TorchcodecFallbackFilter) for f in logger.filters):
        logger.addFilter(_TorchcodecFallbackFilter())
