"""Fast paths of the trajectory discriminator: :class:`FastTrajectoryDiscriminator`.

A :class:`~lerobot_advcurio.models.discriminator.TrajectoryDiscriminator` (same modules,
parameters and state-dict keys) with two methods that take a faster route where autograd does not
need the reference's; the logits agree up to float rounding (``tests/test_models_fast.py``):

- :meth:`~FastTrajectoryDiscriminator.frame_features`, whenever no gradient has to reach the
  frames (planning, and training D on real or detached clips): the shift [0, 1] -> [-1, 1] is
  folded into the first conv instead of making a pass over the frames; fp32 and the default
  layout even under autocast (on 3-channel frames a bf16 conv saves less than the cast costs).
  It also takes a list of clips, with the layer's weights prepared once.
- :meth:`~FastTrajectoryDiscriminator.score_features`, without autograd: the first 3-D conv is
  summed frame by frame from 2-D convs and the tiled actions are never built (see
  :func:`_action_term`); features may be passed as parts along time, a part as a broadcast view
  of one sample (the context shared by the candidates of a replan, convolved once).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from lerobot_advcurio.models.discriminator import TrajectoryDiscriminator


class FastTrajectoryDiscriminator(TrajectoryDiscriminator):
    """:class:`TrajectoryDiscriminator` with the fast paths of this module (see its docstring)."""

    def frame_features(self, frames: Tensor | list[Tensor]) -> Tensor | list[Tensor]:
        """:meth:`TrajectoryDiscriminator.frame_features` of a clip (B, T, 3, h, w), or of each
        clip of a list (giving a list); folded unless a gradient has to reach the frames."""
        clips = [frames] if isinstance(frames, Tensor) else list(frames)
        if torch.is_grad_enabled() and any(c.requires_grad for c in clips):
            reference = super().frame_features
            out = [reference(c) for c in clips]
        else:
            out = _folded_frame_features(self, clips)
        return out[0] if isinstance(frames, Tensor) else out

    def score_features(self, features: Tensor | list[Tensor], actions: Tensor) -> Tensor:
        """:meth:`TrajectoryDiscriminator.score_features`; without autograd the parts of
        ``features`` are never joined and the actions never tiled."""
        if torch.is_grad_enabled():
            return super().score_features(features, actions)
        return _framewise_score(self, [features] if isinstance(features, Tensor) else list(features), actions)


def _folded_frame_features(disc: TrajectoryDiscriminator, clips: list[Tensor]) -> list[Tensor]:
    """The per-frame first layer of each clip with the input shift folded into the conv:
    ``conv(2x - 1) = conv(x, 2W) - sum(W) + conv(P, W)``, where ``P`` marks the zero padding (it
    pads the shifted frame with 0, i.e. x with 1/2)."""
    conv = disc.frame_conv
    weight = conv.weight[:, :, 0]  # the per-frame conv as a 2-D conv over the B*T frames
    stride, padding = conv.stride[1:], conv.padding[1:]
    with torch.autocast(weight.device.type, enabled=False):
        weight = weight.float()
        folded_weight, folded_bias = weight * 2.0, _folded_bias(disc, weight, stride, padding)
        out = []
        for c in clips:
            x = F.conv2d(c.flatten(0, 1).float(), folded_weight, None, stride=stride, padding=padding)
            out.append(F.leaky_relu_(x.add_(folded_bias), 0.2).unflatten(0, c.shape[:2]))
    return out


def _folded_bias(disc: TrajectoryDiscriminator, weight: Tensor, stride, padding) -> Tensor:
    """``bias - sum(W) + conv(P, W)`` (ndf, h/2, w/2) for :func:`_folded_frame_features`."""
    h, w = disc.cfg.image_size
    pad = F.pad(weight.new_zeros(1, 3, h, w), (padding[1], padding[1], padding[0], padding[0]), value=1.0)
    bias = -weight.sum(dim=(1, 2, 3))
    if disc.frame_conv.bias is not None:
        bias = bias + disc.frame_conv.bias
    return (F.conv2d(pad, weight, None, stride=stride) + bias[:, None, None])[0]


def _framewise_score(disc: TrajectoryDiscriminator, parts: list[Tensor], actions: Tensor) -> Tensor:
    """Logits (B,) from frame-feature parts (B, T_i, ndf, h/2, w/2) joined along time, without
    autograd.

    The first 3-D conv is computed frame by frame, as 2-D convs of each frame's features with the
    temporal taps that frame meets, summed into the output: no (B, ndf, T, h/2, w/2) buffer of all
    the features, and a part given as a broadcast view of one sample is convolved once. The tiled
    actions are never built: they are constant over space, so their share of the conv is a small
    product of the actions with its spatially summed action weights (:func:`_action_term`), which
    with the bias starts the sum.
    """
    first = parts[0]
    ndf = first.shape[2]
    conv = disc.convs[0]
    weight = conv.weight
    (st, sh, sw), (pt, ph, pw) = conv.stride, conv.padding
    o, kt = weight.shape[0], weight.shape[2]
    term = _action_term(disc, weight[:, ndf:], actions, first.shape[3:])  # (B, o, T', h', w')
    x = torch.add(term, conv.bias[:, None, None, None], out=term.new_empty(term.shape))
    t_out = x.shape[2]
    features_weight = weight[:, :ndf]
    stacked: dict[tuple[int, ...], Tensor] = {}  # the taps' weights as one 2-D conv's
    frame = 0
    for part in parts:
        if part.shape[0] > 1 and part.stride(0) == 0:
            part = part[:1]  # the same sample for all: convolve it once, broadcast the sum
        for j in range(part.shape[1]):
            # output step u reads frames st * u - pt + k for the taps k
            taps = [
                (k, (frame + pt - k) // st)
                for k in range(kt)
                if (frame + pt - k) % st == 0 and 0 <= (frame + pt - k) // st < t_out
            ]
            frame += 1
            if not taps:
                continue
            key = tuple(k for k, _ in taps)
            if key not in stacked:
                stacked[key] = torch.cat([features_weight[:, :, k] for k in key])
            y = F.conv2d(part[:, j], stacked[key], None, (sh, sw), (ph, pw))
            for n, (_, u) in enumerate(taps):
                x[:, :, u] += y[:, n * o : (n + 1) * o]
    x = F.leaky_relu_(x, 0.2)
    for conv in disc.convs[1:]:
        x = F.leaky_relu(conv(x), 0.2)
    return disc._logit(x)


def _action_term(disc: TrajectoryDiscriminator, weight: Tensor, actions: Tensor, in_hw) -> Tensor:
    """The tiled actions' part of the first 3-D conv, (B, out, T', h', w'), without tiling.

    ``weight`` (out, A, kt, kh, kw) are the conv's action-channel weights, ``in_hw`` the size
    of its input maps. Action ``a_c(t)`` is constant over space, so its part of output
    (t', y, x) is ``sum_{c, k} a_c(s t' + k - p) * S[c, k](y, x)``, where ``S[c, k]`` sums the
    spatial taps of ``weight[:, c, k]`` that land inside the map (the zero padding drops the
    others): a 2-D conv of a ones map. Frames past either end (the temporal zero padding) and
    the last frame (no outgoing action) contribute 0.
    """
    conv = disc.convs[0]
    (st, sh, sw), (pt, ph, pw) = conv.stride, conv.padding
    o, a, kt, kh, kw = weight.shape
    b, steps = actions.shape[0], actions.shape[1] + 1  # T frames, T - 1 actions
    t_out = (steps + 2 * pt - kt) // st + 1
    with torch.autocast(actions.device.type, enabled=False):
        ones = weight.new_ones(1, 1, *in_hw, dtype=torch.float32)
        taps = weight.float().reshape(o * a * kt, 1, kh, kw)
        spatial = F.conv2d(ones, taps, stride=(sh, sw), padding=(ph, pw))  # (1, o A kt, h', w')
        out_hw = spatial.shape[2:]
        spatial = spatial.view(o, a * kt, -1).transpose(0, 1).reshape(a * kt, -1)  # (A kt, o h'w')
        padded = actions.new_zeros(b, a, pt + steps + pt + st, dtype=torch.float32)
        padded[:, :, pt : pt + steps - 1] = actions.transpose(1, 2)
        windows = padded.unfold(2, kt, st)[:, :, :t_out]  # (B, A, T', kt): the taps of output t'
        windows = windows.permute(0, 2, 1, 3).reshape(b * t_out, a * kt)
        term = windows @ spatial  # (B T', o h' w')
    return term.view(b, t_out, o, *out_hw).transpose(1, 2)


__all__ = ["FastTrajectoryDiscriminator"]
