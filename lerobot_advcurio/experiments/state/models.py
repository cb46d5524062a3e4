"""State-space world model: a probabilistic MLP ensemble (MAX's dynamics model) trained jointly with
an MLP discriminator on (s, a, s').

Every member predicts a diagonal Gaussian over the normalised state change ``(s' - s)``. The
discriminator D sees ``(s, a, s')`` for real next states and for the ensemble-mean prediction; both
pass through :meth:`WorldModel.disc_logits`, i.e. the same :class:`Normalizer`, so they are scaled
identically (one of the defects of the paper's public code was scaling them differently). D returns
raw logits; they go to ``binary_cross_entropy_with_logits`` once, with no sigmoid before it.

The K members run as one batched matmul: :class:`EnsembleLinear` keeps weights of shape
(K, in, out) and every layer is one ``torch.baddbmm``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class Normalizer(nn.Module):
    """Per-dimension standardisation, ``(x - mean) / std``, fitted on data (buffers, so saved with the model)."""

    def __init__(self, dim: int, eps: float = 1e-6):
        super().__init__()
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    @torch.no_grad()
    def fit(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).float()
        self.mean.copy_(x.mean(0))
        self.std.copy_(x.std(0, unbiased=False).clamp_min(self.eps) if len(x) > 1 else torch.ones_like(self.std))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def inverse(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.std + self.mean


class EnsembleLinear(nn.Module):
    """K independent linear layers applied as one batched matmul: (K, B, in) -> (K, B, out)."""

    def __init__(self, ensemble_size: int, in_features: int, out_features: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(ensemble_size, in_features, out_features))
        self.bias = nn.Parameter(torch.zeros(ensemble_size, 1, out_features))
        bound = 1.0 / math.sqrt(in_features)  # nn.Linear's default scale, per member
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    @property
    def in_features(self) -> int:
        return self.weight.shape[1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class DynamicsEnsemble(nn.Module):
    """K probabilistic MLPs, ``(s, a) -> N(mu, var)`` over the normalised state change (MAX: 4 x 512, swish).

    Inputs are normalised with ``state_norm`` / ``action_norm``, targets with ``delta_norm``. The
    log-variance is softly bounded between learned limits (``max_logvar`` / ``min_logvar``, as in
    PETS and MAX), so the NLL cannot run off to infinitely confident predictions.
    """

    def __init__(self, obs_dim: int, act_dim: int, ensemble_size: int = 32, hidden: int = 512, layers: int = 4):
        super().__init__()
        if ensemble_size < 1:
            raise ValueError(f"ensemble_size must be >= 1, got {ensemble_size}")
        self.obs_dim, self.act_dim, self.ensemble_size = obs_dim, act_dim, ensemble_size
        widths = [obs_dim + act_dim] + [hidden] * layers
        self.hidden = nn.ModuleList(
            EnsembleLinear(ensemble_size, i, o) for i, o in zip(widths[:-1], widths[1:], strict=True)
        )
        self.head = EnsembleLinear(ensemble_size, widths[-1], 2 * obs_dim)
        self.max_logvar = nn.Parameter(torch.full((obs_dim,), 0.5))
        self.min_logvar = nn.Parameter(torch.full((obs_dim,), -10.0))
        self.state_norm = Normalizer(obs_dim)
        self.action_norm = Normalizer(act_dim)
        self.delta_norm = Normalizer(obs_dim)

    def fit_normalizers(self, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> None:
        self.state_norm.fit(s)
        self.action_norm.fit(a)
        self.delta_norm.fit(s_next - s)

    def _expand(self, x: torch.Tensor) -> torch.Tensor:
        return x.unsqueeze(0).expand(self.ensemble_size, *x.shape) if x.dim() == 2 else x

    def forward(self, s: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``s`` (B, obs) or (K, B, obs), ``a`` likewise -> ``mu``, ``var`` (K, B, obs), normalised delta space."""
        x = torch.cat([self.state_norm(self._expand(s)), self.action_norm(self._expand(a))], dim=-1)
        for layer in self.hidden:
            x = F.silu(layer(x))  # swish
        mu, raw = self.head(x).chunk(2, dim=-1)
        logvar = self.max_logvar - F.softplus(self.max_logvar - raw)
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return mu, logvar.exp()

    def nll(self, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        """Gaussian NLL of the normalised state change (per member batches allowed: (K, B, .))."""
        mu, var = self(s, a)
        target = self.delta_norm(self._expand(s_next) - self._expand(s))
        nll = 0.5 * (((mu - target) ** 2) / var + var.log()).mean()
        return nll + 0.01 * (self.max_logvar.sum() - self.min_logvar.sum()) / self.obs_dim

    def next_state(self, s: torch.Tensor, mu: torch.Tensor) -> torch.Tensor:
        """Raw next states from normalised delta means ``mu`` (K, B, obs)."""
        return self._expand(s) + self.delta_norm.inverse(mu)


class Discriminator(nn.Module):
    """MLP on (s, a, s') -> one raw logit (real > 0). LeakyReLU, no BatchNorm, no sigmoid."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 256, layers: int = 2):
        super().__init__()
        widths = [2 * obs_dim + act_dim] + [hidden] * layers
        mods: list[nn.Module] = []
        for i, o in zip(widths[:-1], widths[1:], strict=True):
            mods += [nn.Linear(i, o), nn.LeakyReLU(0.2)]
        mods.append(nn.Linear(widths[-1], 1))
        self.net = nn.Sequential(*mods)

    @property
    def in_features(self) -> int:
        return self.net[0].in_features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


def discriminator_metrics(logits_real: torch.Tensor, logits_fake: torch.Tensor) -> dict[str, float]:
    """Threshold metrics of D at logit 0 (probability 0.5); every value is a fraction in [0, 1].

    ``accuracy`` divides the correct decisions by the number of decisions made (real + fake), the
    count the paper's code got wrong.
    """
    real_ok = (logits_real > 0).float()
    fake_ok = (logits_fake <= 0).float()
    n = real_ok.numel() + fake_ok.numel()
    return {
        "d_accuracy": float((real_ok.sum() + fake_ok.sum()) / max(n, 1)),
        "d_real_accuracy": float(real_ok.mean()) if real_ok.numel() else 0.0,
        "d_fake_accuracy": float(fake_ok.mean()) if fake_ok.numel() else 0.0,
        "d_fooled_fraction": float(1.0 - fake_ok.mean()) if fake_ok.numel() else 0.0,
    }


class WorldModel(nn.Module):
    """The ensemble and the discriminator, with their joint training step.

    Input widths come from the environment's spaces (``obs_dim``, ``act_dim``), never hard-coded.
    ``adv_weight`` scales the adversarial term of the ensemble's loss (the ensemble tries to fool D;
    the NLL dominates, as the L1 dominates in the video model). ``d_gate``: D skips its update on
    a batch it already classifies with accuracy above the gate (keeps D from overpowering M).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        ensemble_size: int = 32,
        hidden: int = 512,
        layers: int = 4,
        disc_hidden: int = 256,
        disc_layers: int = 2,
        lr: float = 1e-3,
        disc_lr: float = 2e-4,
        adv_weight: float = 0.01,
        d_gate: float = 0.95,
        weight_decay: float = 1e-5,
    ):
        super().__init__()
        self.ensemble = DynamicsEnsemble(obs_dim, act_dim, ensemble_size, hidden, layers)
        self.discriminator = Discriminator(obs_dim, act_dim, disc_hidden, disc_layers)
        self.adv_weight, self.d_gate = adv_weight, d_gate
        self.model_opt = torch.optim.Adam(self.ensemble.parameters(), lr=lr, weight_decay=weight_decay)
        self.disc_opt = torch.optim.Adam(self.discriminator.parameters(), lr=disc_lr, betas=(0.5, 0.999))
        self.d_updates = 0
        self.d_skipped = 0

    @property
    def ensemble_size(self) -> int:
        return self.ensemble.ensemble_size

    # -- the one path into D --------------------------------------------------------------------
    def disc_input(self, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        """D's input for real *and* predicted next states: the same normalisers for both."""
        norm = self.ensemble.state_norm
        return torch.cat([norm(s), self.ensemble.action_norm(a), norm(s_next)], dim=-1)

    def disc_logits(self, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor, params: dict | None = None):
        x = self.disc_input(s, a, s_next)
        if params is None:
            return self.discriminator(x)
        return torch.func.functional_call(self.discriminator, params, (x,))

    def mean_prediction(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """The ensemble-mean next state (raw units), what D judges as the model's imagination."""
        mu, _ = self.ensemble(s, a)
        return self.ensemble.next_state(s, mu).mean(0)

    # -- training ---------------------------------------------------------------------------------
    def train_step(self, member_batch: tuple[torch.Tensor, ...], disc_batch: tuple[torch.Tensor, ...]) -> dict:
        """One joint step. ``member_batch``: bootstrap (s, a, s') of shape (K, B, .); ``disc_batch``: (B, .).

        D's loss sees detached predictions; the ensemble's adversarial term evaluates D through
        detached parameters; so each optimiser receives exactly its own network's gradient.
        """
        s, a, s_next = member_batch
        ds, da, ds_next = disc_batch
        nll = self.ensemble.nll(s, a, s_next)
        fake = self.mean_prediction(ds, da)

        logits_real = self.disc_logits(ds, da, ds_next)
        logits_fake = self.disc_logits(ds, da, fake.detach())
        d_loss = F.binary_cross_entropy_with_logits(
            logits_real, torch.ones_like(logits_real)
        ) + F.binary_cross_entropy_with_logits(logits_fake, torch.zeros_like(logits_fake))
        metrics = discriminator_metrics(logits_real.detach(), logits_fake.detach())

        loss = nll
        if self.adv_weight > 0:
            frozen = {k: v.detach() for k, v in self.discriminator.named_parameters()}
            logits_adv = self.disc_logits(ds, da, fake, params=frozen)
            adv = F.binary_cross_entropy_with_logits(logits_adv, torch.ones_like(logits_adv))
            loss = loss + self.adv_weight * adv
            metrics["adv_loss"] = float(adv.detach())

        self.model_opt.zero_grad(set_to_none=True)
        self.disc_opt.zero_grad(set_to_none=True)
        (loss + d_loss).backward()
        self.model_opt.step()
        if metrics["d_accuracy"] <= self.d_gate:
            self.disc_opt.step()
        else:
            self.d_skipped += 1
        self.d_updates += 1
        metrics.update(
            nll=float(nll.detach()), d_loss=float(d_loss.detach()), d_skipped_fraction=self.d_skipped / self.d_updates
        )
        return metrics

    def fit(
        self,
        s: torch.Tensor,
        a: torch.Tensor,
        s_next: torch.Tensor,
        iterations: int,
        batch_size: int,
        generator: torch.Generator | None = None,
    ) -> dict:
        """Refit the normalisers on all data, then ``iterations`` joint steps on bootstrap batches."""
        self.ensemble.fit_normalizers(s, a, s_next)
        n, k = len(s), self.ensemble_size
        metrics: dict = {}
        self.train()
        for _ in range(iterations):
            idx = torch.randint(0, n, (k, batch_size), generator=generator)  # per-member bootstrap
            didx = torch.randint(0, n, (batch_size,), generator=generator)
            metrics = self.train_step((s[idx], a[idx], s_next[idx]), (s[didx], a[didx], s_next[didx]))
        self.eval()
        return metrics


__all__ = ["DynamicsEnsemble", "Discriminator", "EnsembleLinear", "Normalizer", "WorldModel", "discriminator_metrics"]
