"""Checks of the assumptions the exploration utilities rest on, measured during a run.

- :func:`spearman`: does a utility rank transitions the way the model's true error ranks them?
- :func:`auc`: can the discriminator tell real next states from the model's predictions (D's
  health: 0.5 = chance, 1 = saturated, every prediction recognised)?
- :func:`simulated_next_states`: the true outcome of (state, action) pairs the explorer never
  executed, by setting a separate simulator to each state (the state envs' observations hold the
  full MuJoCo state, except HalfCheetah's x position, which the dynamics do not depend on).

:func:`utility_check` combines them on one batch of transitions for an explorer's current model.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import torch

from lerobot_advcurio.experiments.state.objectives import PROACTIVE, REACTIVE, imagined_reward, reactive_reward


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 0 .. n-1, ties given their average rank."""
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x), dtype=np.float64)
    ranks[order] = np.arange(len(x), dtype=np.float64)
    values, inverse = np.unique(x, return_inverse=True)
    if len(values) < len(x):  # average the ranks within each group of ties
        sums = np.bincount(inverse, weights=ranks)
        counts = np.bincount(inverse)
        ranks = (sums / counts)[inverse]
    return ranks


def spearman(x, y) -> float | None:
    """Spearman's rank correlation of two equally long 1-D sequences; None where it is undefined
    (fewer than 3 values, or one side constant)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if len(x) != len(y):
        raise ValueError(f"spearman needs equally long inputs, got {len(x)} and {len(y)}")
    if len(x) < 3:
        return None
    rx, ry = _ranks(x), _ranks(y)
    rx, ry = rx - rx.mean(), ry - ry.mean()
    denom = math.sqrt(float((rx * rx).sum() * (ry * ry).sum()))
    return None if denom == 0.0 else float((rx * ry).sum() / denom)


def auc(positive, negative) -> float | None:
    """Area under the ROC curve of scores that should be higher for ``positive`` than for
    ``negative``: P(pos > neg) + P(pos = neg) / 2 (Mann-Whitney); None if a side is empty."""
    pos = np.asarray(positive, dtype=np.float64).reshape(-1)
    neg = np.asarray(negative, dtype=np.float64).reshape(-1)
    if len(pos) == 0 or len(neg) == 0:
        return None
    ranks = _ranks(np.concatenate([pos, neg]))
    u = ranks[: len(pos)].sum() - len(pos) * (len(pos) - 1) / 2
    return float(u / (len(pos) * len(neg)))


def simulated_next_states(env, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The observation after each (state, action), simulated from that exact state (no action noise).

    ``env`` is a state env of :mod:`.envs` (its wrapper is looked through); it is used as a
    simulator only: its episode is lost, so never pass the env an explorer is running in.
    """
    sim = env.unwrapped
    nq, nv = sim.model.nq, sim.model.nv
    out = np.empty_like(np.asarray(states, dtype=np.float64))
    for i, (s, a) in enumerate(zip(np.asarray(states, dtype=np.float64), np.asarray(actions), strict=True)):
        mujoco.mj_resetData(sim.model, sim.data)
        if len(s) == nq + nv:  # the whole state (ant maze)
            sim.data.qpos[:], sim.data.qvel[:] = s[:nq], s[nq:]
        elif len(s) == nq - 1 + nv:  # all but the x position (HalfCheetah): the dynamics ignore it
            sim.data.qpos[0] = 0.0
            sim.data.qpos[1:], sim.data.qvel[:] = s[: nq - 1], s[nq - 1 :]
        else:
            raise ValueError(f"an observation of {len(s)} values is not a MuJoCo state of nq={nq}, nv={nv}")
        mujoco.mj_forward(sim.model, sim.data)
        sim._simulate(a)
        out[i] = sim._get_obs()
    return out


def model_error(world, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
    """The model's true error per transition: ||mean prediction - truth|| of the state change, in
    the ensemble's normalised units (the space its NLL and PERX work in)."""
    mu, _ = world.ensemble(s, a)
    return (mu.mean(0) - world.ensemble.delta_norm(s_next - s)).norm(dim=-1)


def utility(method: str, world, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor | None:
    """The utility ``method`` gives (s, a) (reactive methods: given the outcome s'); None for random."""
    if method in PROACTIVE:
        return imagined_reward(method, world, s, a)
    if method in REACTIVE:
        return reactive_reward(method, world, s, a, s_next)
    return None


@torch.no_grad()
def utility_check(method: str, world, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> dict:
    """On transitions (s, a, s') the model was not trained on: Spearman rho of ``method``'s utility
    with the model's true error, the mean error, and D's AUC (real s' vs the model's prediction)."""
    error = model_error(world, s, a, s_next)
    u = utility(method, world, s, a, s_next)
    real = world.disc_logits(s, a, s_next)
    fake = world.disc_logits(s, a, world.mean_prediction(s, a))
    return {
        "n": len(s),
        "rho": None if u is None else spearman(u.numpy(), error.numpy()),
        "error_mean": float(error.mean()),
        "d_auc": auc(real.numpy(), fake.numpy()),
    }


__all__ = ["auc", "model_error", "simulated_next_states", "spearman", "utility", "utility_check"]
