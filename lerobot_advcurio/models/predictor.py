"""Action-conditioned video predictor M: a conv-LSTM encoder-decoder that predicts flow fields.

This is the deterministic flow model of the RoboNet / SAVP family. Each step takes one frame,
updates a stack of conv-LSTMs, and predicts ``K`` flow fields plus ``K + 1`` compositing masks.
The next frame is a per-pixel convex combination of the current frame warped by each flow and of
the first context frame (the extra mask lets the model copy back pixels that were occluded, e.g.
background behind the arm). Predictions are fed back as the next input over the horizon.

This file is the reference: the architecture and the only code path autograd (training) runs.
``models/fast/predictor.py`` holds a subclass with faster no-autograd paths for planning; it
computes the same function (tests compare the two).

Pure PyTorch: nothing in this module knows about LeRobot.

Shapes (``C`` context frames, ``H`` predicted frames, ``A`` action dim, ``S`` state dim)::

    context_frames  (B, C, 3, h, w)   float in [0, 1]
    actions         (B, C - 1 + H, A) action t drives frame t -> t + 1
    states          (B, C, S)         states of the context frames
    future_frames   (B, H, 3, h, w)   ground truth, only for scheduled sampling
    returns         (B, H, 3, h, w)   predicted frames C .. C + H - 1, in [0, 1]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch
import torch.nn.functional as F
from torch import Tensor, nn

# Width presets. `widths` are the channels of the three resolution levels (h/2, h/4, h/8).
PREDICTOR_PRESETS: dict[str, dict] = {
    # Unit tests and CLI smoke runs: a few hundred training steps on CPU in a few minutes, and a CEM
    # replan (600 rollouts of 10 frames) in ~1.0-1.3 s on 2 cores.
    "tiny": {"widths": (4, 8, 16), "num_flows": 2},
    # CPU-hours experiments on the sim domains. Narrow at the high-resolution levels: the conv-LSTM
    # at h/2 dominates the cost (its FLOPs grow with the square of its width).
    "small": {"widths": (16, 32, 64), "num_flows": 4},
    # Roughly the scale of the RoboNet / SAVP deterministic predictors (our estimate of their size,
    # not a copy of their layer list); meant for a GPU.
    "paper": {"widths": (64, 128, 128), "num_flows": 4},
}

# Initial logit of the "copy the first context frame" mask, relative to 0 for the flow masks.
# Negative so that an untrained model starts close to copying the last frame.
_CONTEXT_MASK_INIT_LOGIT = -2.0
# Std of the initial weights of the flow / mask heads: initial flows are ~1e-2 pixels.
_HEAD_INIT_STD = 1e-3


@dataclass
class PredictorConfig:
    """Configuration of :class:`FlowPredictor`.

    Usually changed: ``widths`` (through a preset), ``image_size``, ``action_dim``, ``state_dim``.

    Args:
        image_size: (height, width) of the frames; both must be divisible by 8.
        action_dim: dimension of one action (RoboNet: 4-D Cartesian deltas + imputed gripper).
        state_dim: dimension of the robot state; 0 means the model takes no state.
        context_frames: number of ground-truth frames ``C`` the model sees before predicting.
        widths: channels of the encoder/decoder at resolutions h/2, h/4, h/8 (one conv-LSTM each).
        num_flows: number of flow fields ``K`` predicted per step (plus ``K + 1`` masks).
        lstm_kernel: kernel size of the conv-LSTM cells.
    """

    image_size: tuple[int, int] = (48, 64)
    action_dim: int = 5
    state_dim: int = 5
    context_frames: int = 2
    widths: tuple[int, int, int] = (32, 64, 64)
    num_flows: int = 4
    lstm_kernel: int = 3

    def __post_init__(self) -> None:
        self.image_size = tuple(int(v) for v in self.image_size)
        self.widths = tuple(int(v) for v in self.widths)
        if len(self.image_size) != 2 or any(v <= 0 or v % 8 for v in self.image_size):
            raise ValueError(
                f"image size {self.image_size} must be divisible by 8 (the predictor downsamples "
                "3 times); use e.g. 48x64"
            )
        if len(self.widths) != 3 or min(self.widths) < 1:
            raise ValueError(f"widths must be three positive channel counts, got {self.widths}")
        if self.context_frames < 1:
            raise ValueError(f"context_frames must be >= 1, got {self.context_frames}")
        if self.action_dim < 1 or self.state_dim < 0:
            raise ValueError(f"need action_dim >= 1 and state_dim >= 0, got {self.action_dim}, {self.state_dim}")
        if self.num_flows < 1:
            raise ValueError(f"num_flows must be >= 1, got {self.num_flows}")
        if self.lstm_kernel % 2 != 1:
            raise ValueError(f"lstm_kernel must be odd, got {self.lstm_kernel}")

    @classmethod
    def from_preset(cls, name: str, **overrides) -> PredictorConfig:
        """A config from a named preset (``tiny``, ``small``, ``paper``) plus field overrides."""
        if name not in PREDICTOR_PRESETS:
            raise ValueError(f"unknown predictor preset {name!r}; valid presets: {sorted(PREDICTOR_PRESETS)}")
        valid = {f.name for f in fields(cls)}
        unknown = set(overrides) - valid
        if unknown:
            raise ValueError(f"unknown PredictorConfig fields {sorted(unknown)}")
        return cls(**{**PREDICTOR_PRESETS[name], **overrides})


# --------------------------------------------------------------------------------------------
# The predictor


class FlowPredictor(nn.Module):
    """Conv-LSTM flow predictor (see the module docstring for shapes).

    One step, for input frame ``x_t``::

        e1 = LSTM1(conv_s2(x_t))                       h/2   widths[0]
        e2 = LSTM2(conv_s2(e1))                        h/4   widths[1]
        e3 = LSTM3([conv_s2(e2), tile(a_t, s_last)])   h/8   widths[2]
        d2 = conv([up(e3), e2]); d1 = conv([up(d2), e1])                       h/2
        flows (2K ch), masks (K + 1 ch) = head(d1), upsampled bilinearly to h; softmax over masks
        x_{t+1} = sum_k mask_k * warp(x_t, flow_k) + mask_K * context_frame_0

    Conditioning: the bottleneck sees the action ``a_t`` and the state of the *last context
    frame* ``s_last``, tiled over space. Future states are unknown at planning time and actions
    are Cartesian deltas, so the action history (carried by the LSTMs) and the last known state
    determine where the arm goes.
    """

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        self.cfg = cfg
        w1, w2, w3 = cfg.widths
        k = cfg.lstm_kernel
        cond_dim = cfg.action_dim + cfg.state_dim

        self.enc1 = ConvBlock(3, w1, stride=2)
        self.lstm1 = ConvLSTMCell(w1, w1, k)
        self.enc2 = ConvBlock(w1, w2, stride=2)
        self.lstm2 = ConvLSTMCell(w2, w2, k)
        self.enc3 = ConvBlock(w2, w3, stride=2)
        self.lstm3 = ConvLSTMCell(w3 + cond_dim, w3, k)

        self.dec2 = ConvBlock(w3 + w2, w2)
        self.dec1 = ConvBlock(w2 + w1, w1)

        # One conv for both heads at half resolution (flows and masks are smooth; a full-resolution
        # decoder level costs ~30 % of the FLOPs): channels [0, 2K) are flows (x, y per flow, in
        # full-resolution pixels), [2K, 3K + 1) the mask logits (K flow masks, then the
        # first-context-frame mask). Both are upsampled bilinearly before warping/compositing.
        self.head = nn.Conv2d(w1, 3 * cfg.num_flows + 1, 3, padding=1)
        with torch.no_grad():
            nn.init.normal_(self.head.weight, std=_HEAD_INIT_STD)
            self.head.bias.zero_()
            self.head.bias[-1] = _CONTEXT_MASK_INIT_LOGIT

        # The head's bilinear x2 upsampling as two small matrix products (see ``_composite``), which
        # also write the flows straight into grid_sample's layout, in its units, around the base grid.
        h, w = cfg.image_size
        k = cfg.num_flows
        up_rows = bilinear_upsample_matrix(h // 2)  # (h, h/2)
        up_cols = bilinear_upsample_matrix(w // 2)  # (w, w/2)
        # flow in pixels -> grid_sample's normalised units (the image spans 2 units per axis)
        pixel_to_grid = torch.tensor((2.0 / w, 2.0 / h))
        # (x, y) flow columns (c, j) of one half-resolution row -> (x_out, c) grid columns, scaled
        flow_cols = torch.zeros(2, w // 2, w, 2)
        for c in range(2):
            flow_cols[c, :, :, c] = up_cols.T * pixel_to_grid[c]
        base = make_base_grid(h, w)[0]  # (h, w, 2)
        self.register_buffer("up_rows", up_rows, persistent=False)
        self.register_buffer("up_cols_t", up_cols.T.contiguous(), persistent=False)
        self.register_buffer("flow_cols", flow_cols.reshape(w, 2 * w), persistent=False)
        # the base grid repeated for the K flows, side by side along the width: (h, K * w * 2)
        self.register_buffer(
            "base_grid_k",
            base.unsqueeze(1).expand(h, k, w, 2).reshape(h, k * w * 2).contiguous(),
            persistent=False,
        )

    # ---- one step ---------------------------------------------------------------------------

    def step(
        self,
        frame: Tensor,
        cond: Tensor,
        first_frame: Tensor,
        states: list[tuple[Tensor, Tensor] | None],
    ) -> tuple[Tensor, list[tuple[Tensor, Tensor]]]:
        """Predict the frame after ``frame`` (B, 3, h, w) and the new conv-LSTM states.

        ``cond`` (B, A + S) is the action that drives this step and the last context state;
        ``states`` has one ``(h, c)`` per conv-LSTM level, or None before the first step.
        Shapes below for widths ``(w1, w2, w3)``.
        """
        h1, c1 = self.lstm1(self.enc1(frame), states[0])  # (B, w1, h/2, w/2)
        h2, c2 = self.lstm2(self.enc2(h1), states[1])  # (B, w2, h/4, w/4)
        x3 = self.enc3(h2)  # (B, w3, h/8, w/8)
        tiled = cond[:, :, None, None].expand(-1, -1, *x3.shape[2:]).to(x3.dtype)  # (B, A + S, h/8, w/8)
        h3, c3 = self.lstm3(torch.cat([x3, tiled], dim=1), states[2])  # (B, w3, h/8, w/8)

        d2 = self.dec2(torch.cat([upsample_nearest2x(h3), h2], dim=1))  # (B, w2, h/4, w/4)
        d1 = self.dec1(torch.cat([upsample_nearest2x(d2), h1], dim=1))  # (B, w1, h/2, w/2)
        head = self.head(d1)  # (B, 3K + 1, h/2, w/2): K (x, y) flows, K + 1 mask logits
        return self._next_frame(head, frame, first_frame), [(h1, c1), (h2, c2), (h3, c3)]

    def _next_frame(self, head: Tensor, frame: Tensor, first_frame: Tensor) -> Tensor:
        """:meth:`_composite` in float32 (sub-pixel sampling coordinates and the composite need
        the precision, also under autocast), returned in ``frame``'s dtype and memory format."""
        head = head.to(torch.float32, memory_format=torch.contiguous_format)
        if torch.is_autocast_enabled(frame.device.type):
            with torch.autocast(frame.device.type, enabled=False):
                next_frame = self._composite(head, frame, first_frame)
        else:
            next_frame = self._composite(head, frame, first_frame)
        next_frame = next_frame.to(frame.dtype)
        if frame.is_contiguous(memory_format=torch.channels_last):
            next_frame = next_frame.contiguous(memory_format=torch.channels_last)
        return next_frame

    def _composite(self, head: Tensor, frame: Tensor, first_frame: Tensor) -> Tensor:
        """The next frame from the half-resolution head output (B, 3K + 1, h/2, w/2), float32.

        The function: upsample ``head`` bilinearly to (h, w); warp ``frame`` by each flow
        (:func:`warp`); softmax over the K + 1 mask logits; composite the K warped frames and
        ``first_frame``; clamp to [0, 1] (``tests/test_models.py`` checks it against exactly
        that). Computed with fewer passes over full-resolution tensors: the upsampling is
        ``U_h @ x @ U_w.T`` (two small GEMMs); the flows' GEMMs write the sampling grid directly,
        in grid units, with the K grids side by side along the width so that one ``grid_sample``
        call warps the frame by all K flows (no K copies of the frame).
        """
        b, k = head.shape[0], self.cfg.num_flows
        h, w = self.cfg.image_size
        h2, w2 = h // 2, w // 2
        # flows: rows (b, i, k) x columns (c, j) -> (b, i, [k, x, c]) -> U_h -> (b, y, [k, x, c])
        flows = head[:, : 2 * k].unflatten(1, (k, 2)).permute(0, 3, 1, 2, 4).reshape(b * h2 * k, 2 * w2)
        cols = (flows @ self.flow_cols).view(b, h2, k * w * 2)
        grid = torch.baddbmm(self.base_grid_k, self.up_rows.expand(b, h, h2), cols)
        warped = F.grid_sample(
            frame.float(),
            grid.view(b, h, k * w, 2),
            mode="bilinear",
            padding_mode="border",
            align_corners=False,
        ).unflatten(3, (k, w))  # (B, 3, h, K, w)
        masks = torch.softmax(torch.matmul(self.up_rows, head[:, 2 * k :] @ self.up_cols_t), dim=1)
        # composite: sum_k mask_k * warped_k + mask_K * first frame, accumulated in place
        next_frame = warped[:, :, :, 0] * masks[:, None, 0]
        for j in range(1, k):
            next_frame.addcmul_(warped[:, :, :, j], masks[:, None, j])
        next_frame.addcmul_(first_frame.float(), masks[:, None, k])
        return next_frame.clamp_(0.0, 1.0)

    # ---- rollout ----------------------------------------------------------------------------

    def encode_context(
        self, context_frames: Tensor, past_actions: Tensor, states: Tensor | None = None
    ) -> ContextEncoding:
        """Run the model over the context: everything a rollout needs before its first new action.

        :meth:`forward` is this followed by :meth:`rollout`. A planner encodes a context once
        and rolls out many candidate action sequences from it (:meth:`rollout` with ``index``).

        Args:
            context_frames: (B, C, 3, h, w) in [0, 1].
            past_actions: (B, C - 1, A): the actions between the context frames.
            states: (B, C, S) context states (None allowed only when ``state_dim == 0``).
        """
        cfg = self.cfg
        c = cfg.context_frames
        b = context_frames.shape[0]
        if past_actions.ndim != 3 or tuple(past_actions.shape[:2]) != (b, c - 1):
            raise ValueError(f"past_actions must be (B={b}, C - 1={c - 1}, A), got {tuple(past_actions.shape)}")
        # one dummy future action makes the shared shape checks apply to the context inputs
        dummy = past_actions.new_zeros(b, 1, past_actions.shape[2])
        self._check_inputs(context_frames, torch.cat((past_actions, dummy), dim=1), states, None, 0.0)
        last_state = states[:, -1] if cfg.state_dim > 0 else past_actions.new_zeros(b, 0)
        first_frame = context_frames[:, 0]
        lstm_states: list = [None, None, None]
        for t in range(c - 1):
            cond = torch.cat((past_actions[:, t], last_state), dim=1)
            _, lstm_states = self.step(context_frames[:, t], cond, first_frame, lstm_states)
        return ContextEncoding(
            lstm_states=lstm_states,
            frame=context_frames[:, -1],
            first_frame=first_frame,
            last_state=last_state,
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
        """Predict ``H = future_actions.shape[1]`` frames after an encoded context.

        Args:
            encoding: from :meth:`encode_context` on B batch elements.
            future_actions: (N, H, A): action ``i`` drives frame ``C - 1 + i`` to ``C + i``.
            index: (N,) batch element of each rollout (None: N == B, one rollout each).
            future_frames, use_truth: scheduled sampling: where ``use_truth[i, n]`` (H - 1, N) is
                True, rollout ``n`` is fed ground-truth frame ``i`` instead of its own prediction.
            stack: False returns the H frames as a list of (N, 3, h, w) tensors (saves a copy of
                all predictions for a consumer that reads them frame by frame).

        Returns:
            (N, H, 3, h, w) predicted frames in [0, 1] (a list of H (N, 3, h, w) if not ``stack``).
        """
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
            prediction, lstm_states = self.step(frame, cond, encoding.first_frame, lstm_states)
            predictions.append(prediction)
        return torch.stack(predictions, dim=1) if stack else predictions

    def forward(
        self,
        context_frames: Tensor,
        actions: Tensor,
        states: Tensor | None = None,
        future_frames: Tensor | None = None,
        sample_prob: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Roll the model out over ``H = actions.shape[1] - (C - 1)`` future frames.

        Args:
            context_frames: (B, C, 3, h, w) in [0, 1].
            actions: (B, C - 1 + H, A); action t drives frame t -> t + 1.
            states: (B, C, S) context states (None allowed only when ``state_dim == 0``).
            future_frames: (B, H, 3, h, w) ground truth, used for scheduled sampling.
            sample_prob: probability, per sample and per step, of feeding the ground-truth future
                frame instead of the model's own previous prediction (training only).
            generator: random generator for the scheduled-sampling draws (on the input device).

        Returns:
            (B, H, 3, h, w) predicted frames C .. C + H - 1, in [0, 1].
        """
        c = self.cfg.context_frames
        horizon = self._check_inputs(context_frames, actions, states, future_frames, sample_prob)
        b = context_frames.shape[0]
        use_truth = None
        if future_frames is not None and sample_prob > 0.0 and horizon > 1:
            draws = torch.rand(horizon - 1, b, generator=generator, device=context_frames.device)
            use_truth = draws < sample_prob  # (H - 1, B): inputs for steps C .. C + H - 2
        encoding = self.encode_context(context_frames, actions[:, : c - 1], states)
        return self.rollout(encoding, actions[:, c - 1 :], future_frames=future_frames, use_truth=use_truth)

    def _check_inputs(
        self,
        context_frames: Tensor,
        actions: Tensor,
        states: Tensor | None,
        future_frames: Tensor | None,
        sample_prob: float,
    ) -> int:
        """Validate shapes; return the horizon H."""
        cfg = self.cfg
        c = cfg.context_frames
        h, w = cfg.image_size
        if context_frames.ndim != 5 or context_frames.shape[2] != 3:
            raise ValueError(f"context_frames must be (B, C, 3, h, w), got {tuple(context_frames.shape)}")
        b = context_frames.shape[0]
        if context_frames.shape[1] != c:
            raise ValueError(f"got {context_frames.shape[1]} context frames but the predictor was built for {c}")
        if tuple(context_frames.shape[3:]) != (h, w):
            raise ValueError(
                f"frames are {tuple(context_frames.shape[3:])} but the predictor was built for image size {(h, w)}"
            )
        if actions.ndim != 3 or actions.shape[0] != b:
            raise ValueError(f"actions must be (B={b}, C - 1 + H, A), got {tuple(actions.shape)}")
        if actions.shape[2] != cfg.action_dim:
            raise ValueError(
                f"actions have dimension {actions.shape[2]} but the predictor was built for {cfg.action_dim}"
            )
        horizon = actions.shape[1] - (c - 1)
        if horizon < 1:
            raise ValueError(
                f"need at least C = {c} actions (C - 1 for the context, one per predicted frame), "
                f"got {actions.shape[1]}"
            )
        if cfg.state_dim > 0:
            if states is None:
                raise ValueError(f"the predictor was built for state_dim={cfg.state_dim}; pass states")
            if tuple(states.shape) != (b, c, cfg.state_dim):
                raise ValueError(f"states must be (B, C, S) = {(b, c, cfg.state_dim)}, got {tuple(states.shape)}")
        if not 0.0 <= sample_prob <= 1.0:
            raise ValueError(f"sample_prob must be in [0, 1], got {sample_prob}")
        if future_frames is not None:
            if tuple(future_frames.shape) != (b, horizon, 3, h, w):
                raise ValueError(
                    f"future_frames must be (B, H, 3, h, w) = {(b, horizon, 3, h, w)}, got {tuple(future_frames.shape)}"
                )
        elif sample_prob > 0.0:
            raise ValueError("sample_prob > 0 needs future_frames (the ground truth to sample)")
        return horizon


@dataclass
class ContextEncoding:
    """The predictor's recurrent state after the context frames (see ``encode_context``)."""

    lstm_states: list  # per conv-LSTM level (h, c), or None before any step (C = 1)
    frame: Tensor  # the last context frame: the input of the first prediction step
    first_frame: Tensor  # the frame the extra mask copies from
    last_state: Tensor  # robot state of the last context frame (B, S)

    def select(self, index: Tensor) -> ContextEncoding:
        """The encoding of batch elements ``index`` (repeats allowed): one per rollout."""
        lstm = [None if s is None else (s[0][index], s[1][index]) for s in self.lstm_states]
        return ContextEncoding(
            lstm_states=lstm,
            frame=self.frame[index],
            first_frame=self.first_frame[index],
            last_state=self.last_state[index],
        )


# --------------------------------------------------------------------------------------------
# Building blocks


class ConvBlock(nn.Module):
    """3x3 conv (optionally stride 2) -> GroupNorm -> LeakyReLU."""

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=1)
        self.norm = _group_norm(out_channels)

    def forward(self, x: Tensor) -> Tensor:
        return F.leaky_relu(self.norm(self.conv(x)), 0.2)


class ConvLSTMCell(nn.Module):
    """A convolutional LSTM cell: one conv over ``[x, h]`` gives the four gates.

    The gate pre-activations are normalised per gate (GroupNorm with 4 groups = layer norm per
    gate, as SAVP normalises its conv-LSTMs); the forget gate starts biased open.
    """

    def __init__(self, in_channels: int, hidden_channels: int, kernel_size: int = 3):
        super().__init__()
        self.hidden_channels = hidden_channels
        self.conv = nn.Conv2d(
            in_channels + hidden_channels,
            4 * hidden_channels,
            kernel_size,
            padding=kernel_size // 2,
        )
        self.norm = GroupNorm32(4, 4 * hidden_channels)
        with torch.no_grad():  # gate order: input, forget, output, candidate
            self.norm.bias[hidden_channels : 2 * hidden_channels].fill_(1.0)

    def forward(self, x: Tensor, state: tuple[Tensor, Tensor] | None) -> tuple[Tensor, Tensor]:
        """One step; ``state`` is ``(h, c)`` or None (zeros). Returns the new ``(h, c)``."""
        if state is None:
            zeros = x.new_zeros(x.shape[0], self.hidden_channels, *x.shape[2:], dtype=torch.float32)
            state = (zeros, zeros)
        h, c = state
        n = self.hidden_channels
        gates = self.norm(self.conv(torch.cat([x, h], dim=1)))  # (B, 4n, ...)
        sig = torch.sigmoid(gates[:, : 3 * n])  # input, forget and output gates in one call
        i, f, o = sig[:, :n], sig[:, n : 2 * n], sig[:, 2 * n :]
        g = torch.tanh(gates[:, 3 * n :])
        c = f * c + i * g
        return o * torch.tanh(c), c


class GroupNorm32(nn.GroupNorm):
    """GroupNorm computed in float32; the output is float32 in the default memory format.

    Per-sample normalisation (no running statistics), so batch elements stay independent.
    Float32 statistics are the usual mixed-precision practice: under bf16 autocast only the
    convolutions run in bf16, and the gate and activation math after each norm stays float32.
    """

    def forward(self, x: Tensor) -> Tensor:
        weight = None if self.weight is None else self.weight.float()
        bias = None if self.bias is None else self.bias.float()
        x = x.to(torch.float32, memory_format=torch.contiguous_format)
        return F.group_norm(x, self.num_groups, weight, bias, self.eps)


def _group_norm(channels: int, groups: int = 4) -> GroupNorm32:
    return GroupNorm32(math.gcd(channels, groups), channels)


# --------------------------------------------------------------------------------------------
# Warping and upsampling


def make_base_grid(height: int, width: int) -> Tensor:
    """Normalised (x, y) sampling coordinates of the pixel centres, shape (1, h, w, 2).

    Matches ``F.grid_sample(..., align_corners=False)``: pixel ``i`` sits at ``(2 i + 1) / n - 1``.
    """
    ys = (torch.arange(height, dtype=torch.float32) * 2 + 1) / height - 1
    xs = (torch.arange(width, dtype=torch.float32) * 2 + 1) / width - 1
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack((grid_x, grid_y), dim=-1).unsqueeze(0)


def warp(image: Tensor, flow: Tensor, base_grid: Tensor | None = None) -> Tensor:
    """Backward-warp ``image`` (N, ch, h, w) by ``flow`` (N, 2, h, w) given in pixels.

    ``out[y, x] = image[y + flow_y, x + flow_x]`` (bilinear, borders repeated). So a constant
    flow of ``(+1, 0)`` moves the content one pixel to the left. The definition of the warp in
    :meth:`FlowPredictor._composite`, which computes it for all K flows at once.
    """
    n, _, h, w = image.shape
    if base_grid is None:
        base_grid = make_base_grid(h, w).to(image.device)
    # pixels -> normalised units (the image spans 2 units along each axis)
    scale = torch.tensor((2.0 / w, 2.0 / h), device=flow.device)
    grid = base_grid.float() + flow.permute(0, 2, 3, 1).float() * scale
    # Sample in float32 (sub-pixel coordinates need the precision; autocast does the same).
    out = F.grid_sample(image.float(), grid, mode="bilinear", padding_mode="border", align_corners=False)
    return out.to(image.dtype)


def bilinear_upsample_matrix(n: int) -> Tensor:
    """The (2n, n) matrix of x2 bilinear upsampling along one axis (``align_corners=False``).

    Same values as ``F.interpolate(..., mode="bilinear", align_corners=False)`` with scale 2:
    output ``2i`` is ``0.75 x[i] + 0.25 x[i - 1]``, output ``2i + 1`` is ``0.75 x[i] + 0.25 x[i + 1]``,
    with the borders clamped. A 2-D upsampling is ``U_h @ x @ U_w.T``.
    """
    eye = torch.eye(n, dtype=torch.float32).unsqueeze(0)  # (1, n, n): row j is the j-th unit vector
    return F.interpolate(eye, size=2 * n, mode="linear", align_corners=False)[0].T.contiguous()


def upsample_nearest2x(x: Tensor) -> Tensor:
    """Nearest-neighbour x2 upsampling of (B, ch, h, w) maps (same values as
    ``F.interpolate(x, scale_factor=2, mode="nearest")``, ~2x faster on CPU for these maps)."""
    return x.repeat_interleave(2, dim=2).repeat_interleave(2, dim=3)


# --------------------------------------------------------------------------------------------
# Training schedule and utilities


def scheduled_sampling_prob(step: int | float, k: float = 900.0) -> float:
    """Probability of feeding the ground-truth frame at training ``step`` (inverse sigmoid decay).

    ``k / (k + exp(step / k))``: starts near 1 and decays to 0 after a few ``k * log(k)`` steps.
    Computed as ``sigmoid(log k - step / k)`` so that huge steps give 0.0 instead of overflowing.
    """
    if k <= 0:
        raise ValueError(f"k must be positive, got {k}")
    z = math.log(k) - float(step) / k
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    ez = math.exp(z)  # z < 0: no overflow
    return ez / (1.0 + ez)


__all__ = [
    "PREDICTOR_PRESETS",
    "ContextEncoding",
    "ConvBlock",
    "ConvLSTMCell",
    "FlowPredictor",
    "GroupNorm32",
    "PredictorConfig",
    "bilinear_upsample_matrix",
    "make_base_grid",
    "scheduled_sampling_prob",
    "upsample_nearest2x",
    "warp",
]
