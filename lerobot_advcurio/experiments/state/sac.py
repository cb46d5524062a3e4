"""A compact soft actor-critic (Haarnoja et al. 2018): tanh-Gaussian actor, twin Q critics with
Polyak-averaged targets, learned temperature. MAX plans with SAC in the imagined MDP; here it
learns from any batch of (s, a, r, s') tensors, imagined or real."""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import nn


def mlp(inp: int, out: int, hidden: int, layers: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    for i in range(layers):
        mods += [nn.Linear(inp if i == 0 else hidden, hidden), nn.ReLU()]
    mods.append(nn.Linear(hidden if layers else inp, out))
    return nn.Sequential(*mods)


class SAC(nn.Module):
    """``act(obs)`` in [-1, 1]^act_dim (scale to the env's bounds outside); ``update(batch)`` one step."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: int = 256,
        layers: int = 2,
        lr: float = 3e-4,
        gamma: float = 0.99,
        tau: float = 0.005,
    ):
        super().__init__()
        self.gamma, self.tau, self.act_dim = gamma, tau, act_dim
        self.actor = mlp(obs_dim, 2 * act_dim, hidden, layers)
        self.q1 = mlp(obs_dim + act_dim, 1, hidden, layers)
        self.q2 = mlp(obs_dim + act_dim, 1, hidden, layers)
        self.q1_target, self.q2_target = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        for p in [*self.q1_target.parameters(), *self.q2_target.parameters()]:
            p.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(()))
        self.target_entropy = -float(act_dim)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.critic_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=lr)
        self.obs_mean = nn.Parameter(torch.zeros(obs_dim), requires_grad=False)
        self.obs_std = nn.Parameter(torch.ones(obs_dim), requires_grad=False)

    def set_obs_normalization(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.obs_mean.data.copy_(mean)
        self.obs_std.data.copy_(std.clamp_min(1e-6))

    def _norm(self, s: torch.Tensor) -> torch.Tensor:
        return (s - self.obs_mean) / self.obs_std

    def sample(self, s: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.actor(self._norm(s)).chunk(2, dim=-1)
        log_std = log_std.clamp(-5.0, 2.0)
        if deterministic:
            return torch.tanh(mean), torch.zeros(s.shape[:-1])
        u = mean + log_std.exp() * torch.randn_like(mean)
        a = torch.tanh(u)
        logp = (-0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * torch.log(torch.tensor(2 * torch.pi))).sum(
            -1
        )
        logp = logp - (2 * (torch.log(torch.tensor(2.0)) - u - F.softplus(-2 * u))).sum(-1)
        return a, logp

    @torch.no_grad()
    def act(self, s: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        return self.sample(s, deterministic)[0]

    def _q(self, q: nn.Module, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return q(torch.cat([self._norm(s), a], -1)).squeeze(-1)

    def update(
        self, s: torch.Tensor, a: torch.Tensor, r: torch.Tensor, s_next: torch.Tensor, done: torch.Tensor | None = None
    ) -> dict:
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            a2, logp2 = self.sample(s_next)
            q_next = torch.min(self._q(self.q1_target, s_next, a2), self._q(self.q2_target, s_next, a2))
            notdone = 1.0 if done is None else 1.0 - done
            target = r + self.gamma * notdone * (q_next - alpha * logp2)
        critic_loss = F.mse_loss(self._q(self.q1, s, a), target) + F.mse_loss(self._q(self.q2, s, a), target)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        a_new, logp = self.sample(s)
        q_new = torch.min(self._q(self.q1, s, a_new), self._q(self.q2, s, a_new))
        actor_loss = (alpha * logp - q_new).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()

        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()

        with torch.no_grad():
            for net, tgt in ((self.q1, self.q1_target), (self.q2, self.q2_target)):
                for p, pt in zip(net.parameters(), tgt.parameters(), strict=True):
                    pt.lerp_(p, self.tau)
        return {
            "critic_loss": float(critic_loss.detach()),
            "actor_loss": float(actor_loss.detach()),
            "alpha": float(alpha),
        }


__all__ = ["SAC"]
