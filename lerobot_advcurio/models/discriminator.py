"""Trajectory discriminator D and the GAN losses.

D scores a trajectory -- context frames, actions, future frames -- as real (the true future) or
imagined (the predictor's output). It is a small SAVP-style video discriminator: spectrally
normalised 3-D convolutions over (time, height, width), LeakyReLU(0.2), no normalisation layers,
global average pooling and a spectrally normalised linear layer to one logit.

Pure PyTorch: nothing in this module knows about LeRobot.

The losses take raw logits. Each logit goes through exactly one with-logits loss; nothing here
applies a sigmoid before a loss.

Calling D with detached parameters (for the predictor's adversarial loss inside one optimizer
step) works through the spectral-norm parametrizations; see :func:`call_detached`.

This file is the reference: the architecture and the plain autograd code path.
``models/fast/discriminator.py`` holds a subclass with faster paths for planning (and for D's
passes that need no gradient to the frames); it computes the same logits (tests compare the two).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.nn.utils.parametrizations import spectral_norm

LOSS_KINDS = ("log", "lsgan")

DISCRIMINATOR_PRESETS: dict[str, dict] = {
    "tiny": {"ndf": 4},  # tests and smoke runs
    "small": {"ndf": 16},  # CPU-hours experiments
    "paper": {"ndf": 32},  # SAVP's discriminator width
}


@dataclass
class DiscriminatorConfig:
    """Configuration of :class:`TrajectoryDiscriminator`.

    Usually changed: ``ndf`` (through a preset), ``loss``, and ``horizon`` to match the clips.

    Args:
        image_size: (height, width) of the frames.
        action_dim: dimension of one action.
        context_frames: number of context frames ``C`` at the start of each trajectory.
        horizon: number of future frames ``H`` per trajectory (RoboNet clips: 15 frames = 2
            context + 13 future). ``None`` accepts any horizon (the network itself does not
            depend on it: it pools globally over time).
        ndf: channels of the first conv; the layers use ndf, 2 ndf, 4 ndf, 8 ndf.
        loss: "log" (the GAN log-loss of the paper) or "lsgan" (least squares).
    """

    image_size: tuple[int, int] = (48, 64)
    action_dim: int = 5
    context_frames: int = 2
    horizon: int | None = 13
    ndf: int = 32
    loss: str = "log"

    def __post_init__(self) -> None:
        self.image_size = tuple(int(v) for v in self.image_size)
        if len(self.image_size) != 2 or min(self.image_size) < 8:
            raise ValueError(f"image_size must be (h, w) with both >= 8, got {self.image_size}")
        if self.loss not in LOSS_KINDS:
            raise ValueError(f"loss must be one of {LOSS_KINDS}, got {self.loss!r}")
        if self.context_frames < 1 or (self.horizon is not None and self.horizon < 1):
            raise ValueError(
                f"need context_frames >= 1 and horizon >= 1 (or None), got {self.context_frames}, {self.horizon}"
            )
        if self.ndf < 1 or self.action_dim < 1:
            raise ValueError(f"need ndf >= 1 and action_dim >= 1, got {self.ndf}, {self.action_dim}")

    @classmethod
    def from_preset(cls, name: str, **overrides) -> DiscriminatorConfig:
        """A config from a named preset (``tiny``, ``small``, ``paper``) plus field overrides."""
        if name not in DISCRIMINATOR_PRESETS:
            raise ValueError(f"unknown discriminator preset {name!r}; valid presets: {sorted(DISCRIMINATOR_PRESETS)}")
        unknown = set(overrides) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown DiscriminatorConfig fields {sorted(unknown)}")
        return cls(**{**DISCRIMINATOR_PRESETS[name], **overrides})


def _sn_conv3d(in_ch: int, out_ch: int, kernel, stride) -> nn.Module:
    # k=3 keeps the size at stride 1; k=4 (or 3) halves it at stride 2
    padding = tuple((k - 1) // 2 for k in kernel)
    return spectral_norm(nn.Conv3d(in_ch, out_ch, kernel, stride=stride, padding=padding))


class TrajectoryDiscriminator(nn.Module):
    """Video discriminator over (frames, actions) trajectories.

    Input layout: frames are shifted from [0, 1] to [-1, 1]; a per-frame (spatial-only) conv
    first halves the resolution, then action ``t`` is tiled over space and concatenated to frame
    ``t``'s features (the last frame has no outgoing action and gets zeros). Tiling the actions
    after the first layer instead of onto the full-resolution pixels gives the same conditioning
    at a fraction of the cost. Layers (time, height, width)::

        conv k(1,4,4) s(1,2,2)  -> ndf      LeakyReLU(0.2)   per frame
        [+ A action channels]
        conv k(3,4,4) s(2,2,2)  -> 2 ndf    LeakyReLU(0.2)
        conv k(3,4,4) s(2,2,2)  -> 4 ndf    LeakyReLU(0.2)
        conv k(3,3,3) s(1,1,1)  -> 8 ndf    LeakyReLU(0.2)
        global average pool -> linear -> 1 logit

    All convs and the linear layer are spectrally normalised.
    """

    def __init__(self, cfg: DiscriminatorConfig):
        super().__init__()
        self.cfg = cfg
        ndf = cfg.ndf
        self.frame_conv = _sn_conv3d(3, ndf, (1, 4, 4), (1, 2, 2))
        self.convs = nn.ModuleList(
            [
                _sn_conv3d(ndf + cfg.action_dim, 2 * ndf, (3, 4, 4), (2, 2, 2)),
                _sn_conv3d(2 * ndf, 4 * ndf, (3, 4, 4), (2, 2, 2)),
                _sn_conv3d(4 * ndf, 8 * ndf, (3, 3, 3), (1, 1, 1)),
            ]
        )
        self.head = spectral_norm(nn.Linear(8 * ndf, 1))

    def forward(self, frames: Tensor, actions: Tensor) -> Tensor:
        """Logits (B,) for frames (B, C + H, 3, h, w) in [0, 1] and actions (B, C - 1 + H, A)."""
        self._check_inputs(frames, actions)
        return self.score_features(self.frame_features(frames), actions)

    def frame_features(self, frames: Tensor) -> Tensor:
        """The per-frame first layer: (B, T, 3, h, w) in [0, 1] -> (B, T, ndf, h/2, w/2).

        Frames are independent here, so the features of a clip's parts (e.g. context and
        predicted frames) can be computed separately and joined in :meth:`score_features`.
        """
        conv = self.frame_conv
        weight = conv.weight[:, :, 0]  # the per-frame conv as a 2-D conv over the B*T frames
        x = frames.flatten(0, 1) * 2.0 - 1.0  # [0, 1] -> [-1, 1]
        x = F.conv2d(x, weight, conv.bias, stride=conv.stride[1:], padding=conv.padding[1:])
        return F.leaky_relu(x, 0.2).unflatten(0, frames.shape[:2])

    def score_features(self, features: Tensor | list[Tensor], actions: Tensor) -> Tensor:
        """Logits (B,) from :meth:`frame_features` (B, T, ndf, h/2, w/2) and actions (B, T - 1, A).

        ``features`` may be a list of such tensors, joined along time.
        """
        parts = [features] if isinstance(features, Tensor) else list(features)
        x = torch.cat(parts, dim=1).transpose(1, 2)  # (B, ndf, T, h/2, w/2)
        b, a = x.shape[0], actions.shape[2]
        # action t tiled over frame t's map; the last frame has no outgoing action (zeros)
        per_frame_actions = torch.cat((actions, actions.new_zeros(b, 1, a)), dim=1).to(x.dtype).transpose(1, 2)
        tiled = per_frame_actions[:, :, :, None, None].expand(-1, -1, -1, *x.shape[3:])  # (B, A, T, h/2, w/2)
        x = torch.cat((x, tiled), dim=1)
        for conv in self.convs:
            x = F.leaky_relu(conv(x), 0.2)
        return self._logit(x)  # x: (B, 8 ndf, T', h', w')

    def _logit(self, x: Tensor) -> Tensor:
        """Pool and the linear head, in fp32 even under autocast: a planner ranks candidates by
        small differences of this logit, which bf16 would round to ties (resolution ~0.03 at 4-16)."""
        with torch.autocast(x.device.type, enabled=False):
            return self.head(x.float().mean(dim=(2, 3, 4))).squeeze(1)

    def _check_inputs(self, frames: Tensor, actions: Tensor) -> None:
        cfg = self.cfg
        if frames.ndim != 5 or frames.shape[2] != 3:
            raise ValueError(f"frames must be (B, C + H, 3, h, w), got {tuple(frames.shape)}")
        b, t = frames.shape[:2]
        if tuple(frames.shape[3:]) != cfg.image_size:
            raise ValueError(
                f"frames are {tuple(frames.shape[3:])} but the discriminator was built for image size {cfg.image_size}"
            )
        expected_t = None if cfg.horizon is None else cfg.context_frames + cfg.horizon
        if expected_t is not None and t != expected_t:
            raise ValueError(
                f"got {t} frames but the discriminator was built for C + H = "
                f"{cfg.context_frames} + {cfg.horizon} = {expected_t}"
            )
        if t <= cfg.context_frames:
            raise ValueError(
                f"got {t} frames: need the {cfg.context_frames} context frames plus at least one future frame"
            )
        if actions.ndim != 3 or actions.shape[0] != b or actions.shape[1] != t - 1:
            raise ValueError(
                f"actions must be (B, T - 1, A) = ({b}, {t - 1}, {cfg.action_dim}) for {t} frames, "
                f"got {tuple(actions.shape)}"
            )
        if actions.shape[2] != cfg.action_dim:
            raise ValueError(
                f"actions have dimension {actions.shape[2]} but the discriminator was built for {cfg.action_dim}"
            )


def call_detached(module: nn.Module, *args, **kwargs):
    """Call ``module`` with its parameters detached from the autograd graph.

    Gradients flow to the inputs but never to the module's parameters. Used for the predictor's
    adversarial loss so that one backward pass gives D no gradient from M's loss. Buffers are
    passed as they are (spectral norm's power-iteration vectors keep updating in train mode).
    """
    tensors = {name: p.detach() for name, p in module.named_parameters()}
    tensors.update(dict(module.named_buffers()))
    return torch.func.functional_call(module, tensors, args, kwargs)


# --------------------------------------------------------------------------------------------
# Losses (all on raw logits)


def _check_kind(kind: str) -> None:
    if kind not in LOSS_KINDS:
        raise ValueError(f"loss kind must be one of {LOSS_KINDS}, got {kind!r}")


def _weighted_mean(values: Tensor, weight: Tensor | None) -> Tensor:
    """Mean of per-sample ``values`` (B,); with ``weight`` (B,), the weighted mean.

    All-zero weights give 0 (not NaN), so a batch of only padded samples contributes nothing.
    """
    if weight is None:
        return values.mean()
    weight = weight.to(values.dtype).reshape(values.shape)
    return (values * weight).sum() / weight.sum().clamp_min(torch.finfo(values.dtype).tiny)


def discriminator_loss(
    real_logits: Tensor,
    fake_logits: Tensor,
    kind: str = "log",
    real_weight: Tensor | None = None,
    fake_weight: Tensor | None = None,
    real_target: float = 1.0,
) -> Tensor:
    """Loss that D minimises.

    ``log``: BCE-with-logits(real, 1) + BCE-with-logits(fake, 0), i.e. -[log D(real) +
    log(1 - D(fake))]. ``lsgan``: mean((real - 1)^2) + mean(fake^2). Optional per-sample weights
    (B,) mask out padded samples (weighted means). ``real_target`` < 1 is one-sided label
    smoothing (the real clips' target; Salimans et al. 2016), which keeps D from growing
    arbitrarily confident.
    """
    _check_kind(kind)
    if kind == "log":
        real = F.binary_cross_entropy_with_logits(
            real_logits, torch.full_like(real_logits, real_target), reduction="none"
        )
        fake = F.binary_cross_entropy_with_logits(fake_logits, torch.zeros_like(fake_logits), reduction="none")
    else:
        real = (real_logits - real_target).square()
        fake = fake_logits.square()
    return _weighted_mean(real, real_weight) + _weighted_mean(fake, fake_weight)


def generator_adversarial_loss(fake_logits: Tensor, kind: str = "log", weight: Tensor | None = None) -> Tensor:
    """Adversarial loss that the predictor minimises (it tries to make D call its output real).

    ``log``: the non-saturating BCE-with-logits(fake, 1) = -log D(fake). ``lsgan``:
    mean((fake - 1)^2). Optional per-sample weights (B,).
    """
    _check_kind(kind)
    if kind == "log":
        per_sample = F.binary_cross_entropy_with_logits(fake_logits, torch.ones_like(fake_logits), reduction="none")
    else:
        per_sample = (fake_logits - 1.0).square()
    return _weighted_mean(per_sample, weight)


def realism(logits: Tensor, kind: str = "log") -> Tensor:
    """Realism score of trajectories for the curiosity planner (higher = looks more real).

    ``log``: ``sigmoid(logits)`` = D's probability that the trajectory is real. ``lsgan``: the
    raw output, which D regresses to 1 for real and 0 for imagined; it is not clamped, so that
    the planner's ranking keeps all its information (values may leave [0, 1]).
    Not a loss input: losses take the raw logits.
    """
    _check_kind(kind)
    return torch.sigmoid(logits) if kind == "log" else logits


__all__ = [
    "DISCRIMINATOR_PRESETS",
    "LOSS_KINDS",
    "DiscriminatorConfig",
    "TrajectoryDiscriminator",
    "call_detached",
    "discriminator_loss",
    "generator_adversarial_loss",
    "realism",
]
