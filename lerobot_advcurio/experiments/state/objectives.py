"""Exploration utilities: how much an agent should want to visit (s, a).

All functions take the ensemble's predictions ``mu``, ``var`` of shape (K, B, d) (diagonal Gaussians
over the normalised state change) and return one value per sample, shape (B,).

- ``max``: MAX's Jensen-Renyi divergence, the Renyi entropy of order 2 of the equally weighted
  mixture minus the mean Renyi-2 entropy of the members; both have closed forms for Gaussians.
- ``tvax``: trajectory variance, the variance of the members' means (summed over dimensions).
- ``jdrx`` / ``perx``: the reactive baselines; the same JRD, or the ensemble-mean prediction error,
  computed on transitions already experienced (a model-free learner maximises it).
- ``adversarial`` (ours): how unrealistic the discriminator finds the model's prediction,
  ``-log D(s, a, s_hat)`` = ``softplus(-logit)``: high where D is sure the prediction is fake.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

METHODS = ("adversarial", "max", "tvax", "jdrx", "perx", "random")
PROACTIVE = ("adversarial", "max", "tvax")  # planned in the imagined MDP
REACTIVE = ("jdrx", "perx")  # rewarded after the fact, on real transitions
# one line per method, for reports
DESCRIPTIONS = {
    "adversarial": "ours: plans where a discriminator finds the ensemble's predictions least realistic (-log D)",
    "max": "MAX: plans where the ensemble members disagree most (Jensen-Renyi divergence)",
    "tvax": "plans where the members' mean predictions vary most (trajectory variance)",
    "jdrx": "reactive: rewards real transitions by the members' disagreement (JRD), after the fact",
    "perx": "reactive: rewards real transitions by the ensemble's prediction error, after the fact",
    "random": "uniform random actions (no model)",
}


def gaussian_renyi2_entropy(var: torch.Tensor) -> torch.Tensor:
    """Renyi entropy of order 2 of N(mu, diag(var)): d/2 log(4 pi) + 1/2 sum log var (over the last dim)."""
    d = var.shape[-1]
    return 0.5 * d * math.log(4 * math.pi) + 0.5 * var.log().sum(-1)


def mixture_renyi2_entropy(mu: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """Renyi-2 entropy of the equal-weight mixture of K diagonal Gaussians, -log integral p(x)^2 dx.

    integral N_i N_j = N(mu_i; mu_j, var_i + var_j), so the integral is the mean over all K^2 pairs.
    ``mu``, ``var``: (K, B, d) -> (B,).
    """
    k, d = mu.shape[0], mu.shape[-1]
    diff = mu.unsqueeze(0) - mu.unsqueeze(1)  # (K, K, B, d)
    s = var.unsqueeze(0) + var.unsqueeze(1)
    log_n = -0.5 * (d * math.log(2 * math.pi) + s.log().sum(-1) + (diff * diff / s).sum(-1))  # (K, K, B)
    return -(torch.logsumexp(log_n.reshape(k * k, -1), dim=0) - 2 * math.log(k))


def jensen_renyi_divergence(mu: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """MAX's utility: H2(mixture) - mean_k H2(member k); >= 0, and 0 when all members agree.

    Exactly 0 for K = 1 (one member agrees with itself): computed, the difference of the two
    entropies is float32 rounding noise (~1e-6), which the explorers' reward scaling to unit std
    would turn into an O(1) random reward.
    """
    if mu.shape[0] < 2:
        return torch.zeros(mu.shape[1], dtype=mu.dtype, device=mu.device)
    return mixture_renyi2_entropy(mu, var) - gaussian_renyi2_entropy(var).mean(0)


def trajectory_variance(mu: torch.Tensor) -> torch.Tensor:
    """TVAX's per-step utility: variance of the members' means, summed over dimensions (0 for K = 1)."""
    if mu.shape[0] < 2:
        return torch.zeros(mu.shape[1], dtype=mu.dtype, device=mu.device)
    return mu.var(0, unbiased=False).sum(-1)


def prediction_error(mu: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """PERX: squared error of the ensemble-mean prediction against the observed (normalised) change."""
    return ((mu.mean(0) - target) ** 2).sum(-1)


def adversarial_utility(logits: torch.Tensor) -> torch.Tensor:
    """Ours: -log D(s, a, s_hat) from D's raw logits (one log-sigmoid, no sigmoid before it)."""
    return F.softplus(-logits)


def imagined_reward(method: str, world, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """The proactive utility of (s, a) under the current model ``world`` (a :class:`WorldModel`).

    ``adversarial`` scores with ``world.discriminator`` itself, the network being trained, never a copy.
    """
    mu, var = world.ensemble(s, a)
    if method == "max":
        return jensen_renyi_divergence(mu, var)
    if method == "tvax":
        return trajectory_variance(mu)
    if method == "adversarial":
        s_hat = world.ensemble.next_state(s, mu).mean(0)
        return adversarial_utility(world.disc_logits(s, a, s_hat))
    raise ValueError(f"{method!r} is not a proactive method ({', '.join(PROACTIVE)})")


def reactive_reward(method: str, world, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
    """The reactive bonus of an experienced transition (s, a, s') under the current model."""
    mu, var = world.ensemble(s, a)
    if method == "jdrx":
        return jensen_renyi_divergence(mu, var)
    if method == "perx":
        return prediction_error(mu, world.ensemble.delta_norm(s_next - s))
    raise ValueError(f"{method!r} is not a reactive method ({', '.join(REACTIVE)})")


__all__ = [
    "DESCRIPTIONS",
    "METHODS",
    "PROACTIVE",
    "REACTIVE",
    "adversarial_utility",
    "gaussian_renyi2_entropy",
    "imagined_reward",
    "jensen_renyi_divergence",
    "mixture_renyi2_entropy",
    "prediction_error",
    "reactive_reward",
    "trajectory_variance",
]
