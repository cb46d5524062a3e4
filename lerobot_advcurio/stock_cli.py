"""What the plugin does for LeRobot's own command-line tools (``lerobot-train``, ``-eval``,
``-rollout``, ``-record`` ...), which build its configs through draccus.

draccus reports a config that refuses its values as "Couldn't instantiate class ..." (the policy)
or as a long traceback (the env, the robot) with the reason hidden or buried. :func:`announce`
prints the reason first, as one ``PROG: error: MESSAGE`` line, when a stock tool is the program;
draccus' own lines still follow it (it owns the exit). The plugin's ``advcurio-*`` commands word
their errors themselves and are left alone.
"""

from __future__ import annotations

import os
import sys


def stock_program() -> str | None:
    """The stock LeRobot tool this process runs (``lerobot-train``, ``lerobot_eval.py`` ...), else None."""
    prog = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    return prog if prog.startswith("lerobot") else None


def announce(error: Exception) -> None:
    """Print ``error`` as one line on stderr if a stock LeRobot tool is running (see the module)."""
    prog = stock_program()
    if prog is not None:
        print(f"{prog}: error: {' '.join(str(error).split())}", file=sys.stderr, flush=True)


__all__ = ["announce", "stock_program"]
