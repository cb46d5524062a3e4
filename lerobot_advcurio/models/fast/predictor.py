"""Planning fast path of the flow predictor: :class:`FastFlowPredictor`.

A :class:`~lerobot_advcurio.models.predictor.FlowPredictor` (same modules, parameters and
state-dict keys, so checkpoints load into either class) whose calls *without autograd* run the
code below; with autograd (training) every call is the reference's. The function is the same;
the outputs agree up to float rounding (``tests/test_models_fast.py``). What this path does
differently, for planning, which rolls out hundreds of candidates from each context:

- The context is encoded once per replan and shared by its rollouts (broadcast views, no
  copies). The first prediction step's input frame and recurrent state are the context's, so
  its levels below the action input are computed once per context
  (:attr:`FastContextEncoding.first_step`, a :class:`LowerLevels`).
- Every conv input is written in the dtype and memory format the conv computes in
  (:mod:`.layout`): bf16 casts under autocast are folded into the concatenations and into the
  LSTMs' ``h``, and :meth:`FastFlowPredictor.set_planning_layout` picks channels-last convs.
- The first, 3-channel conv runs in fp32 and the default layout whatever the autocast / weight
  format: on the frame, a bf16 / channels-last conv saves less than the reorder costs.
- On a CPU the conv-LSTM gates compute ``tanh(z)`` as ``2 sigmoid(2 z) - 1`` (torch's CPU tanh
  is ~3x slower than its sigmoid), with the candidate gate's factor 2 folded into the norm's
  affine, so one sigmoid gives all four gates.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from lerobot_advcurio.models.fast.layout import (
    cat_for_conv,
    conv_format,
    is_channels_last,
    set_planning_layout,
    to_conv_format,
)
from lerobot_advcurio.models.predictor import (
    ContextEncoding,
    ConvBlock,
    ConvLSTMCell,
    FlowPredictor,
    upsample_nearest2x,
)


@dataclass
class LowerLevels:
    """The action-independent part of one predictor step: the two lower conv-LSTM levels' new
    ``(h, c)`` and the bottleneck features before the action is tiled in."""

    lstm1: tuple[Tensor, Tensor]
    lstm2: tuple[Tensor, Tensor]
    x3: Tensor

    def map(self, fn) -> LowerLevels:
        """``fn`` applied to every tensor."""
        return LowerLevels(
            lstm1=(fn(self.lstm1[0]), fn(self.lstm1[1])),
            lstm2=(fn(self.lstm2[0]), fn(self.lstm2[1])),
            x3=fn(self.x3),
        )


@dataclass
class FastContextEncoding(ContextEncoding):
    """A :class:`ContextEncoding` with the first prediction step's action-independent levels.

    ``first_step`` is :meth:`FastFlowPredictor.lower` of ``frame`` and ``lstm_states``: the same
    for every rollout from this context, so :meth:`FastFlowPredictor.rollout` reuses it.
    """

    first_step: LowerLevels | None = None

    def select(self, index: Tensor) -> FastContextEncoding:
        """The encoding of batch elements ``index`` (repeats allowed): one per rollout.

        With a single encoded context (B = 1) and no autograd, the rollouts share it as broadcast
        views (no copies); every consumer (convolution inputs, gate math) only reads them.
        """
        n = index.shape[0]

        def pick(t: Tensor) -> Tensor:
            if self.frame.shape[0] == 1 and not torch.is_grad_enabled():
                return t.expand(n, *t.shape[1:])
            return t[index]

        lstm = [None if s is None else (pick(s[0]), pick(s[1])) for s in self.lstm_states]
        return FastContextEncoding(
            lstm_states=lstm,
            frame=pick(self.frame),
            first_frame=pick(self.first_frame),
            last_state=pick(self.last_state),
            first_step=None if self.first_step is None else self.first_step.map(pick),
        )


class FastFlowPredictor(FlowPredictor):
    """:class:`FlowPredictor` whose calls without autograd take the planning fast path.

    ``encode_context``, ``rollout`` and ``step`` (and so ``forward``) check
    ``torch.is_grad_enabled()``: with autograd they are the reference's methods, without it the
    fast ones below. :meth:`set_planning_layout` chooses the convs' layout for the latter.
    """

    def set_planning_layout(self, layout: str) -> None:
        """Which convolutions run channels-last without autograd: see :func:`.layout.set_planning_layout`."""
        set_planning_layout(self, layout)

    def encode_context(
        self, context_frames: Tensor, past_actions: Tensor, states: Tensor | None = None
    ) -> ContextEncoding:
        """:meth:`FlowPredictor.encode_context`; without autograd a :class:`FastContextEncoding`."""
        # the reference's loop over the context; its steps are this class's (fast without autograd)
        encoding = super().encode_context(context_frames, past_actions, states)
        if torch.is_grad_enabled():
            return encoding
        return FastContextEncoding(
            lstm_states=encoding.lstm_states,
            frame=encoding.frame,
            first_frame=encoding.first_frame,
            last_state=encoding.last_state,
            first_step=self.lower(encoding.frame, encoding.lstm_states),
        )

    def rollout(
        self,
        encoding: ContextEncoding,
        future_actions: Tensor,
        index: Tensor | None = None,
        future_frames: Tensor | None = None,
        use_truth: Tensor | None = None,
        stack: bool = True,
    ) -> Tensor | list[Tensor]:
        """:meth:`FlowPredictor.rollout`; without autograd its first step reuses the encoding's
        ``first_step`` (when it has one)."""
        if torch.is_grad_enabled():
            return super().rollout(encoding, future_actions, index, future_frames, use_truth, stack)
        if index is not None:
            encoding = encoding.select(index)
        n = future_actions.shape[0]
        if n != encoding.frame.shape[0]:
            raise ValueError(
                f"got {n} action sequences for {encoding.frame.shape[0]} encoded contexts; pass "
                "index to map rollouts to contexts"
            )
        lstm_states = encoding.lstm_states
        frame = encoding.frame
        predictions: list[Tensor] = []
        for t in range(future_actions.shape[1]):
            if t > 0:
                frame = predictions[-1]
                if use_truth is not None:
                    truth = future_frames[:, t - 1].to(frame.dtype)
                    frame = torch.where(use_truth[t - 1][:, None, None, None], truth, frame)
            cond = torch.cat((future_actions[:, t], encoding.last_state), dim=1)
            # the first step's input frame and states are the context's: its lower levels too
            lower = getattr(encoding, "first_step", None) if t == 0 else None
            prediction, lstm_states = self.step(frame, cond, encoding.first_frame, lstm_states, lower)
            predictions.append(prediction)
        return torch.stack(predictions, dim=1) if stack else predictions

    def step(
        self,
        frame: Tensor,
        cond: Tensor,
        first_frame: Tensor,
        states: list[tuple[Tensor, Tensor] | None],
        lower: LowerLevels | None = None,
    ) -> tuple[Tensor, list[tuple[Tensor, Tensor]]]:
        """:meth:`FlowPredictor.step`; without autograd ``lower`` may pass :meth:`lower` of
        ``frame`` and ``states`` if already computed (with autograd it is recomputed)."""
        if torch.is_grad_enabled():
            return super().step(frame, cond, first_frame, states)
        if lower is None:
            lower = self.lower(frame, states)
        (h1, c1), (h2, c2), x3 = lower.lstm1, lower.lstm2, lower.x3
        tiled = cond[:, :, None, None].expand(-1, -1, *x3.shape[2:]).to(x3.dtype)
        h3, c3 = _lstm_step(self.lstm3, cat_for_conv([x3, tiled], self.lstm3.conv), states[2])

        d2 = self.dec2(cat_for_conv([_upsample(h3), h2], self.dec2.conv))
        d1 = self.dec1(cat_for_conv([_upsample(d2), h1], self.dec1.conv))
        head = self.head(to_conv_format(d1, self.head))
        return self._next_frame(head, frame, first_frame), [(h1, c1), (h2, c2), (h3, c3)]

    def lower(self, frame: Tensor, states: list[tuple[Tensor, Tensor] | None]) -> LowerLevels:
        """The part of :meth:`step` that does not depend on the action, without autograd: encoder
        levels 1, 2 and the bottleneck convolution, for input frame ``frame`` (B, 3, h, w)."""
        h1, c1 = _lstm_step(self.lstm1, _first_block_fp32(self.enc1, frame), states[0])
        h2, c2 = _lstm_step(self.lstm2, self.enc2(h1), states[1])
        return LowerLevels(lstm1=(h1, c1), lstm2=(h2, c2), x3=self.enc3(h2))


# --------------------------------------------------------------------------------------------
# The building blocks without autograd


def _first_block_fp32(block: ConvBlock, x: Tensor) -> Tensor:
    """``block(x)`` in float32 and the default layout whatever the autocast / weight format."""
    with torch.autocast(x.device.type, enabled=False):
        conv = block.conv
        y = F.conv2d(
            x.float().contiguous(), conv.weight.float().contiguous(), conv.bias.float(), conv.stride, conv.padding
        )
        return F.leaky_relu(block.norm(y), 0.2)


def _lstm_step(cell: ConvLSTMCell, x: Tensor, state: tuple[Tensor, Tensor] | None) -> tuple[Tensor, Tensor]:
    """``cell(x, state)`` without autograd: ``[x, h]`` and the new ``h`` are written in the conv's
    input format; on a CPU the gates go through :func:`_sigmoid_gates`."""
    if state is None:
        zeros = x.new_zeros(x.shape[0], cell.hidden_channels, *x.shape[2:], dtype=torch.float32)
        state = (zeros, zeros)
    h, c = state
    pre = cell.conv(cat_for_conv([x, h], cell.conv))
    if pre.device.type == "cpu":
        o, tanh_c, c = _sigmoid_gates(cell, pre, c)
    else:  # on a GPU torch's tanh is as fast as its sigmoid: the reference's gate math
        n = cell.hidden_channels
        gates = cell.norm(pre)
        sig = torch.sigmoid(gates[:, : 3 * n])
        i, f, o = sig[:, :n], sig[:, n : 2 * n], sig[:, 2 * n :]
        g = torch.tanh(gates[:, 3 * n :])
        c = f * c + i * g
        tanh_c = torch.tanh(c)
    return _write_h(cell, o, tanh_c, c), c


def _sigmoid_gates(cell: ConvLSTMCell, pre: Tensor, c: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """The gate math of :meth:`ConvLSTMCell.forward` on the conv's output ``pre``, with every tanh
    computed as ``tanh(z) = 2 sigmoid(2 z) - 1`` and the candidate gate's factor 2 folded into the
    norm's affine, so that one sigmoid gives all four gates. Returns ``(o, tanh(c'), c')``; same
    values up to float rounding (~1e-7)."""
    n = cell.hidden_channels
    norm = cell.norm
    scale = pre.new_ones(4 * n, dtype=torch.float32)
    scale[3 * n :] = 2.0
    pre = pre.to(torch.float32, memory_format=torch.contiguous_format)
    sig = torch.sigmoid_(F.group_norm(pre, 4, norm.weight.float() * scale, norm.bias.float() * scale, norm.eps))
    i, f, o, s = sig[:, :n], sig[:, n : 2 * n], sig[:, 2 * n : 3 * n], sig[:, 3 * n :]
    # c' = f c + i g with g = 2 s - 1
    c = torch.mul(f, c).addcmul_(i, s, value=2.0).sub_(i)
    tanh_c = torch.mul(c, 2.0).sigmoid_().mul_(2.0).sub_(1.0)
    return o, tanh_c, c


def _write_h(cell: ConvLSTMCell, o: Tensor, tanh_c: Tensor, c: Tensor) -> Tensor:
    """``h = o * tanh(c)``. h is read only by convolutions (this cell's next step, the next
    encoder level, the decoder), so it is written in their input format (the convs share one)."""
    fmt = conv_format(cell.conv, c)
    if fmt == (c.dtype, torch.contiguous_format):
        return o * tanh_c
    h = torch.empty_like(c, dtype=fmt[0], memory_format=fmt[1])
    return torch.mul(o, tanh_c, out=h)


def _upsample(x: Tensor) -> Tensor:
    """Nearest-neighbour x2 that keeps a channels-last layout (``F.interpolate``); otherwise the
    reference's :func:`upsample_nearest2x`."""
    if is_channels_last(x):
        return F.interpolate(x, scale_factor=2.0, mode="nearest")
    return upsample_nearest2x(x)


__all__ = ["FastContextEncoding", "FastFlowPredictor", "LowerLevels"]
