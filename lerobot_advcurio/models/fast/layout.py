"""Dtypes and memory formats in which the fast predictor writes its convolutions' inputs.

Without autograd, an activation that only a convolution reads can be written directly in the dtype
that conv computes in (the autocast dtype) and in the memory format it runs in: the values the
conv's own cast and reorder would give, without their extra passes over the tensor. oneDNN runs a
conv channels-last when its input (or its weight) is channels-last, so choosing the layout of the
inputs chooses the layout of the convs; the parameters are never converted.

Which convs run channels-last is a flag on each ``nn.Conv2d``, ``channels_last_input``, set by
:func:`set_planning_layout` from module references (:func:`mixed_layout_convs`), not from layer
names. Nothing here changes what a state dict holds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

if TYPE_CHECKING:
    from lerobot_advcurio.models.predictor import FlowPredictor

# Convolution layouts for planning (see set_planning_layout).
PLANNING_LAYOUTS = ("default", "channels_last", "mixed")


def mixed_layout_convs(model: FlowPredictor) -> list[nn.Conv2d]:
    """The convolutions that the ``"mixed"`` layout runs channels-last.

    The decoder's and the h/4 and h/8 conv-LSTMs' convs: their inputs are concatenations that are
    written for them anyway, and their outputs are small enough to convert back cheaply. Not the
    h/2 conv-LSTM: converting its gate map back for the GroupNorm costs more than its conv saves.
    The h/4 conv-LSTM writes its ``h`` in its own conv's format, so the conv that reads it next,
    ``enc3``'s, runs channels-last too. Measured on 2 AVX2 cores in fp32 (AMD EPYC): tiny replans
    0.91x, small 0.94x of the default layout; every conv channels-last gave 0.96x and 0.99x.
    """
    return [model.dec1.conv, model.dec2.conv, model.lstm2.conv, model.lstm3.conv]


def set_planning_layout(model: FlowPredictor, layout: str) -> None:
    """Which of ``model``'s convolutions run channels-last in the fast path.

    ``"default"``: none (torch's default layout); ``"channels_last"``: all (the first, 3-channel
    one still runs in fp32 and the default layout); ``"mixed"``: :func:`mixed_layout_convs`.
    Only the layout in which activations are written changes, not the parameters: saving and
    training are unaffected. Outputs are the same up to float rounding.
    """
    if layout not in PLANNING_LAYOUTS:
        raise ValueError(f"unknown planning layout {layout!r}; valid: {', '.join(PLANNING_LAYOUTS)}")
    mixed = {id(conv) for conv in mixed_layout_convs(model)}
    for module in model.modules():
        if isinstance(module, nn.Conv2d):
            module.channels_last_input = layout == "channels_last" or (layout == "mixed" and id(module) in mixed)


def is_channels_last(x: Tensor) -> bool:
    """Whether ``x`` is laid out channels-last (and not also plain contiguous, as 1x1 maps are)."""
    return x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous()


def conv_format(conv: nn.Conv2d, like: Tensor) -> tuple[torch.dtype, torch.memory_format]:
    """(dtype, memory format) in which ``conv`` reads its input, for an activation like ``like``.

    The dtype is the autocast dtype where autocast is on, else ``like``'s; the format is
    channels-last if :func:`set_planning_layout` chose it for this conv or its weight is
    channels-last (a channels-last input makes oneDNN run channels-last).
    """
    device = like.device.type
    dtype = torch.get_autocast_dtype(device) if torch.is_autocast_enabled(device) else like.dtype
    channels_last = getattr(conv, "channels_last_input", False) or is_channels_last(conv.weight)
    return dtype, torch.channels_last if channels_last else torch.contiguous_format


def to_conv_format(x: Tensor, conv: nn.Conv2d) -> Tensor:
    """``x`` in ``conv``'s input format (see :func:`conv_format`), in one pass (or none)."""
    dtype, memory_format = conv_format(conv, x)
    return x.to(dtype, memory_format=memory_format)


def cat_for_conv(tensors: list[Tensor], conv: nn.Conv2d) -> Tensor:
    """``torch.cat(tensors, dim=1)`` as ``conv``'s input, written in its input format."""
    first = tensors[0]
    dtype, memory_format = conv_format(conv, first)
    if memory_format == torch.contiguous_format and all(t.dtype == dtype for t in tensors):
        return torch.cat(tensors, dim=1)
    shape = (first.shape[0], sum(t.shape[1] for t in tensors), *first.shape[2:])
    out = torch.empty(shape, dtype=dtype, device=first.device, memory_format=memory_format)
    return torch.cat(tensors, dim=1, out=out)
