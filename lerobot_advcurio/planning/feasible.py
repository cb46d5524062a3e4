"""Candidates the robot will execute as planned (pure torch, state units).

A position-controlled arm clips its target to the workspace after every step, so a commanded
motion through a wall becomes no motion; with RoboNet's autograsp primitive it also sets the
gripper itself from the target height. A planner that scores such commands asks the predictor
for futures that cannot happen (and are easy to call fake). These functions turn sampled
candidates into what the robot will do:

- :func:`project_motion` clips each step's motion so the cumulative target stays in the box;
- :func:`autograsp_grip` is the gripper the autograsp rule gives along each candidate's targets
  (visual_foresight's autograsp sampler derives it from the cumulative height the same way).

The defaults are the bin-arm sim's units (``sim.spec``).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_advcurio.sim.spec import AUTOGRASP_Z, XYZ_PER_UNIT, YAW_PER_UNIT  # noqa: F401  (the defaults)


def project_motion(motion: Tensor, start: Tensor, low: Tensor, high: Tensor) -> tuple[Tensor, Tensor]:
    """The motion each step gets when the target is clipped to ``[low, high]`` after every step.

    Args:
        motion: (N, H, k) commanded motion per step, in state units.
        start: (N, k) the current target (clipped into the box first).
        low, high: (k,) the workspace.

    Returns:
        ``(motion, targets)``: the motion that stays inside (N, H, k) and the target after each
        step (N, H, k). Where no clipping happens the motion is returned unchanged.
    """
    position = torch.maximum(torch.minimum(start, high), low)
    moved, targets = [], []
    for t in range(motion.shape[1]):
        wanted = position + motion[:, t]
        reached = torch.maximum(torch.minimum(wanted, high), low)
        moved.append(torch.where(reached == wanted, motion[:, t], reached - position))
        targets.append(reached)
        position = reached
    return torch.stack(moved, dim=1), torch.stack(targets, dim=1)


def autograsp_grip(target_z: Tensor, z_threshold: float, holding: Tensor) -> Tensor:
    """The autograsp gripper command (+1 closed, -1 open) along targets ``target_z`` (N, H).

    Closed while the target is below ``z_threshold``; above it the gripper reopens unless it holds
    something. ``holding`` (N,) marks candidates that start closed above the threshold (which only
    a held object explains); they stay closed. Whether a closing grasps something is unknown
    before it happens, so a candidate is assumed to reopen when it rises empty.
    """
    closed = (target_z < z_threshold) | holding[:, None]
    return closed.to(target_z.dtype) * 2.0 - 1.0
