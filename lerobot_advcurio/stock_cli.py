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


def refuse(error: Exception) -> None:
    """Raise ``error``; under a stock LeRobot tool, print it as one line and exit 2 instead (the
    tool would print a traceback whose last line is the reason)."""
    if stock_program() is not None:
        announce(error)
        raise SystemExit(2) from None
    raise error


def mismatch_advice(trained_dim: int) -> str:
    """What to do about a checkpoint of ``trained_dim``-D actions, worded for the running command."""
    prog = stock_program() or ""
    if any(word in prog for word in ("eval", "rollout", "record", "server")):
        return (
            f"use it with an env or robot of {trained_dim}-D actions (the one its training data came from), "
            "or train a policy on this env's data"
        )
    if "train" in prog:
        return "fine-tune on data with the same action space (RoboNet data: advcurio-convert-robonet --target_adim)"
    return "collect or evaluate with the robot or env it was trained on"


__all__ = ["announce", "mismatch_advice", "refuse", "stock_program"]
