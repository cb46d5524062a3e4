"""Planning objectives: scores to *minimise* over candidate action sequences (pure torch).

Each takes tensors the caller produced with its models, so this module knows nothing of them:

- :func:`curiosity` — the discriminator's logit of the predicted futures, which its realism
  score is monotone in (adversarial curiosity: prefer futures D finds least realistic).
- :func:`disagreement` — minus the variance of K ensemble members' predicted frames (the video
  analogue of MAX/TVAX: prefer futures the ensemble disagrees on); 0 for identical members.
- :func:`goal_distance` — pixel distance of the predicted frames to a goal image (Finn & Levine
  2016), for control.
- :func:`random_scores` — i.i.d. uniform scores: CEM then samples actions without preference.
"""

from __future__ import annotations

import torch
from torch import Tensor

OBJECTIVES = ("curiosity", "disagreement", "goal_distance", "random")


def curiosity(logits: Tensor) -> Tensor:
    """D's ``logits`` (N,), or any score monotone in its realism; lower = less realistic = more
    interesting. The logit, not ``sigmoid(logit)``: the sigmoid rounds to 1.0 for every candidate a
    confident D calls real, and the ranking would be ties."""
    return logits.float()


def disagreement(predictions: Tensor) -> Tensor:
    """``predictions`` (K, N, H, 3, h, w) of K ensemble members -> minus their variance (N,)."""
    if predictions.ndim != 6:
        raise ValueError(f"predictions must be (K, N, H, 3, h, w), got {tuple(predictions.shape)}")
    if predictions.shape[0] < 2:
        raise ValueError("disagreement needs an ensemble of at least 2 predictors (ensemble_size >= 2)")
    x = predictions.float()
    # Variance over the members, shifted by member 0 (exactly 0 when members agree), with
    # elementwise ops: torch's var over a leading dim of size K is a slow strided reduction on CPU
    # (~3x the cost of the K rollouts themselves).
    k = x.shape[0]
    diffs = [member - x[0] for member in x[1:]]
    mean_diff = sum(diffs) / k
    var = sum(d.square() for d in diffs) / k - mean_diff.square()  # (N, H, 3, h, w)
    return -var.clamp_min(0).mean(dim=(1, 2, 3, 4))


def goal_distance(predictions: Tensor, goal: Tensor) -> Tensor:
    """Mean squared pixel distance of predictions (N, H, 3, h, w) to ``goal`` (N, 3, h, w)."""
    return (predictions.float() - goal[:, None].float()).square().mean(dim=(1, 2, 3, 4))


def random_scores(n: int, device: torch.device | str = "cpu", generator: torch.Generator | None = None) -> Tensor:
    return torch.rand(n, device=device, generator=generator)
