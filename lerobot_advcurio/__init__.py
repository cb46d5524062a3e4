"""lerobot-advcurio: adversarial curiosity for LeRobot.

Importing this package registers the gym id ``lerobot_advcurio/BinArm-v0`` (lazily, by entry
point) and, when LeRobot is installed, the ``advcurio`` policy, env and robot configs
(:mod:`.integrations.registration`). MuJoCo and the models are imported only when used.
"""

from __future__ import annotations

import os

__version__ = "0.2.0"

# Torch's thread count is not set here: the policy and the CLIs fix it once per process from the
# cores that are free (lerobot_advcurio.threads), so that jobs side by side do not stall each other.
# (OMP_WAIT_POLICY=PASSIVE, set here before, did not prevent the stall and halved training speed
# with two threads: 0.95 against 2.18 `small` steps/s on 2 idle cores.)
# The AV1 encoder (SVT-AV1, through PyAV) prints ~50 info lines per encoded video unless told to
# report errors only; every LeRobot tool that imports this plugin (lerobot-record, -rollout ...) too.
os.environ.setdefault("SVT_LOG", "1")

from lerobot_advcurio.integrations.registration import FALLBACK_LINE, register  # noqa: E402  (after the env vars)

register()
