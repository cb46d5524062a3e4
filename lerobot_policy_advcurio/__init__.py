"""Discovery shim.

LeRobot imports every installed distribution whose name starts with ``lerobot_policy_``; importing
this package registers the ``advcurio`` policy/env configs and the gym id by importing
:mod:`lerobot_advcurio`.
"""

import lerobot_advcurio  # noqa: F401
