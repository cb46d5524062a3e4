"""lerobot-advcurio: adversarial curiosity for LeRobot.

Importing this package registers the gym id ``lerobot_advcurio/BinArm-v0`` (lazily, by entry
point) and, when LeRobot is installed, the ``advcurio`` policy, env and robot configs
(:mod:`.integrations.registration`). MuJoCo and the models are imported only when used.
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

from lerobot_advcurio.integrations.registration import FALLBACK_LINE, register  # noqa: E402  (after the env vars)

register()
