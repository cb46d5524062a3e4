"""Where a training step's time goes, and what the candidate fast paths give: one run, one machine.

    python tools/train_speed_study.py OUTPUT_JSON [--presets=tiny,small] [--rounds=8]

A study, not a product path: each candidate below is built here, timed in turns with the
reference step (the policy's forward, backward and Adam, batch 8, the benchmark's synthetic batch)
round by round, and reported as the median of the paired per-round ratios
``reference seconds / candidate seconds``. The candidates:

- ``bf16_autocast``: the forward under bf16 autocast, as LeRobot's
  ``--accelerator.mixed_precision=bf16`` runs it (a different precision: only a speed figure).
- ``fused_gates``: each conv-LSTM's gate math (GroupNorm, four gates, state update) as one autograd
  node with a written-out backward and tanh computed through a sigmoid (:class:`LSTMGates`);
  the same function up to float rounding (the study checks the loss).
- ``channels_last``: every predictor activation and weight channels-last after the first conv,
  GroupNorm and gates computed on channels-last maps; the same function up to float rounding.

And two bounds, not the same function, that say how much any path could save:

- ``no_gate_math``: the conv-LSTMs' gate math removed (``h, c`` = slices of the conv output), so
  what ``fused_gates`` could at most save;
- ``no_discriminator``: the L1-only step (D's two passes and its update removed): D's share.

Also the thread scaling: the reference step in a fresh process at ``OMP_NUM_THREADS=1`` and ``=2``
(one after the other, each alone), and the reference step's profile (operators by self CPU time).
Writes OUTPUT_JSON with the machine.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F


class LSTMGates(torch.autograd.Function):
    """``(h, c')`` from a conv-LSTM's conv output ``pre`` (B, 4n, h, w) and its state ``c``, float32."""

    @staticmethod
    def forward(ctx, pre, c, weight, bias, eps):
        b, c4 = pre.shape[:2]
        n, hw = c4 // 4, pre[0, 0].numel()
        scale = torch.ones(c4, dtype=weight.dtype)
        scale[3 * n :] = 2.0  # tanh(z) = 2 sigmoid(2 z) - 1: the candidate gate's affine doubled
        weight2 = weight * scale
        pre = pre.contiguous()
        sig, mean, rstd = torch.native_group_norm(pre, weight2, bias * scale, b, c4, hw, 4, eps)
        sig.sigmoid_()
        i, f, o, s = sig[:, :n], sig[:, n : 2 * n], sig[:, 2 * n : 3 * n], sig[:, 3 * n :]
        g = torch.mul(s, 2.0).sub_(1.0)
        c_new = torch.mul(f, c).addcmul_(i, g)
        tanh_c = torch.mul(c_new, 2.0).sigmoid_().mul_(2.0).sub_(1.0)
        ctx.save_for_backward(pre, c, weight2, scale, mean, rstd, sig, g, tanh_c)
        return o * tanh_c, c_new

    @staticmethod
    def backward(ctx, dh, dc_new):
        pre, c, weight2, scale, mean, rstd, sig, g, tanh_c = ctx.saved_tensors
        b, c4 = pre.shape[:2]
        n, hw = c4 // 4, pre[0, 0].numel()
        i, f, o = sig[:, :n], sig[:, n : 2 * n], sig[:, 2 * n : 3 * n]
        dsig = torch.empty_like(sig)
        di, df, do, ds = dsig[:, :n], dsig[:, n : 2 * n], dsig[:, 2 * n : 3 * n], dsig[:, 3 * n :]
        if dh is None:
            dh = torch.zeros_like(c)
        dho = dh * o
        dcc = torch.addcmul(dho, dho * tanh_c, tanh_c, value=-1.0)  # dh o (1 - tanh(c')^2)
        if dc_new is not None:
            dcc.add_(dc_new)
        torch.mul(dh, tanh_c, out=do)
        torch.mul(dcc, g, out=di)
        torch.mul(dcc, c, out=df)
        torch.mul(dcc, i, out=ds).mul_(2.0)
        dc = dcc.mul_(f)
        dsig_s = dsig.mul_(sig)
        dy = torch.addcmul(dsig_s, dsig_s, sig, value=-1.0)  # through the sigmoid
        dpre, dw2, db2 = torch.ops.aten.native_group_norm_backward(
            dy, pre, mean, rstd, weight2, b, c4, hw, 4, [True, True, True]
        )
        return dpre, dc, dw2 * scale, db2 * scale, None


def _zeros_state(cell, x, memory_format=torch.contiguous_format):
    z = x.new_zeros(x.shape[0], cell.hidden_channels, *x.shape[2:]).contiguous(memory_format=memory_format)
    return z, z


def fused_gates_cell(cell, x, state):
    h, c = state if state is not None else _zeros_state(cell, x)
    pre = cell.conv(torch.cat([x, h], dim=1))
    return LSTMGates.apply(pre, c, cell.norm.weight, cell.norm.bias, cell.norm.eps)


def no_gate_math_cell(cell, x, state):
    h, _ = state if state is not None else _zeros_state(cell, x)
    pre = cell.conv(torch.cat([x, h], dim=1))
    n = cell.hidden_channels
    return pre[:, :n], pre[:, n : 2 * n]


CL = torch.channels_last


def _cl_block(block, x):
    conv, norm = block.conv, block.norm
    y = F.conv2d(x, conv.weight, conv.bias, stride=conv.stride, padding=conv.padding)
    return F.leaky_relu(F.group_norm(y, norm.num_groups, norm.weight, norm.bias, norm.eps), 0.2)


def _cl_cell(cell, x, state):
    n = cell.hidden_channels
    h, c = state if state is not None else _zeros_state(cell, x, CL)
    pre = cell.conv(torch.cat([x.contiguous(memory_format=CL), h.contiguous(memory_format=CL)], dim=1))
    gates = F.group_norm(pre, 4, cell.norm.weight, cell.norm.bias, cell.norm.eps)
    sig = torch.sigmoid(gates[:, : 3 * n])
    c = sig[:, n : 2 * n] * c + sig[:, :n] * torch.tanh(gates[:, 3 * n :])
    return sig[:, 2 * n :] * torch.tanh(c), c


def channels_last_step(self, frame, cond, first_frame, states):
    """FlowPredictor.step with every activation after the first conv channels-last."""
    h1, c1 = _cl_cell(self.lstm1, _cl_block(self.enc1, frame), states[0])
    h2, c2 = _cl_cell(self.lstm2, _cl_block(self.enc2, h1), states[1])
    x3 = _cl_block(self.enc3, h2)
    tiled = cond[:, :, None, None].expand(-1, -1, *x3.shape[2:]).contiguous(memory_format=CL)
    h3, c3 = _cl_cell(self.lstm3, torch.cat([x3, tiled], dim=1), states[2])

    def up(t):
        return F.interpolate(t, scale_factor=2.0, mode="nearest")

    d2 = _cl_block(self.dec2, torch.cat([up(h3), h2], dim=1))
    d1 = _cl_block(self.dec1, torch.cat([up(d2), h1], dim=1))
    head = self.head(d1).contiguous()
    return self._composite(head, frame, first_frame), [(h1, c1), (h2, c2), (h3, c3)]


def _variant_steps(preset: str) -> tuple[dict, dict]:
    """{name: step fn} and {name: first loss} for the reference and every candidate and bound."""
    from lerobot_advcurio.benchmarks.models import _policy, _synthetic_batch
    from lerobot_advcurio.models.predictor import ConvLSTMCell, FlowPredictor

    cpu = torch.device("cpu")
    reference_cell, reference_step = ConvLSTMCell.forward, FlowPredictor.step
    patches = {  # name: (cell forward, predictor step, policy overrides, bf16, channels-last weights)
        "reference": (reference_cell, reference_step, {}, False, False),
        "bf16_autocast": (reference_cell, reference_step, {}, True, False),
        "fused_gates": (fused_gates_cell, reference_step, {}, False, False),
        "channels_last": (reference_cell, channels_last_step, {}, False, True),
        "no_gate_math": (no_gate_math_cell, reference_step, {}, False, False),
        "no_discriminator": (
            reference_cell,
            reference_step,
            {"adv_weight": 0.0, "discriminator_weight": 0.0},
            False,
            False,
        ),
    }
    steps, losses = {}, {}
    for name, (cell_fwd, step_fn, overrides, bf16, cl_weights) in patches.items():
        torch.manual_seed(0)
        policy = _policy(preset, cpu, **overrides).train()
        if cl_weights:
            for m in policy.predictor.modules():
                if isinstance(m, torch.nn.Conv2d) and m is not policy.predictor.enc1.conv:
                    m.weight.data = m.weight.data.contiguous(memory_format=CL)
        opt = torch.optim.Adam(policy.get_optim_params())
        batch = _synthetic_batch(policy, 8, cpu)

        def step(policy=policy, opt=opt, batch=batch, cell_fwd=cell_fwd, step_fn=step_fn, bf16=bf16):
            ConvLSTMCell.forward, FlowPredictor.step = cell_fwd, step_fn
            try:
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                    loss, _ = policy.forward(batch)
                opt.zero_grad()
                loss.backward()
                opt.step()
            finally:
                ConvLSTMCell.forward, FlowPredictor.step = reference_cell, reference_step
            return float(loss.detach())

        losses[name] = step()
        step()  # warm-up
        steps[name] = step
    return steps, losses


def _thread_scaling(preset: str, rounds: int) -> dict:
    """Reference s/step in a fresh process at 1 and at 2 torch threads, one after the other."""
    out = {}
    for threads in (1, 2):
        env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
        cmd = [sys.executable, __file__, "--thread-probe", preset, str(rounds)]
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        out[f"threads_{threads}_step_s"] = float(res.stdout.strip().splitlines()[-1])
    out["speedup_2_over_1"] = out["threads_1_step_s"] / out["threads_2_step_s"]
    return out


def _thread_probe(preset: str, rounds: int) -> float:
    step = _reference_step(preset)
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    return min(times)


def _reference_step(preset: str):
    from lerobot_advcurio.benchmarks.models import _policy, _synthetic_batch

    torch.manual_seed(0)
    policy = _policy(preset, torch.device("cpu")).train()
    opt = torch.optim.Adam(policy.get_optim_params())
    batch = _synthetic_batch(policy, 8, torch.device("cpu"))

    def step():
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()
    step()
    return step


def _conv_gflop(preset: str) -> float:
    """GFLOP of the convolutions (forward and backward) in one reference step (FlopCounterMode)."""
    from torch.utils.flop_counter import FlopCounterMode

    from lerobot_advcurio.benchmarks.models import _policy, _synthetic_batch

    torch.manual_seed(0)
    policy = _policy(preset, torch.device("cpu")).train()
    batch = _synthetic_batch(policy, 8, torch.device("cpu"))
    with FlopCounterMode(display=False) as counter:
        loss, _ = policy.forward(batch)
        loss.backward()
    per_op = counter.get_flop_counts().get("Global", {})
    return sum(v for op, v in per_op.items() if "convolution" in str(op)) / 1e9


def _profile(step, steps: int = 3, top: int = 12) -> dict:
    """The reference step's operators by self CPU time (torch.profiler, ``steps`` steps): share,
    calls per step and ms per step of the ``top`` ones, and of every convolution together."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    events = [e for e in prof.key_averages() if e.self_cpu_time_total > 0]
    total = sum(e.self_cpu_time_total for e in events)
    events.sort(key=lambda e: -e.self_cpu_time_total)
    conv = sum(e.self_cpu_time_total for e in events if "convolution" in e.key)
    return {
        "self_cpu_ms_per_step": total / 1e3 / steps,
        "convolution_share": conv / total,
        "top": [
            {
                "op": e.key,
                "share": e.self_cpu_time_total / total,
                "calls_per_step": e.count / steps,
                "ms_per_step": e.self_cpu_time_total / 1e3 / steps,
            }
            for e in events[:top]
        ],
    }


def main(argv: list[str]) -> int:
    if argv and argv[0] == "--thread-probe":
        print(_thread_probe(argv[1], int(argv[2])))
        return 0
    if not argv or argv[0].startswith("--"):
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    out_path = Path(argv[0])
    opts = dict(a[2:].split("=", 1) for a in argv[1:] if a.startswith("--") and "=" in a)
    presets = opts.get("presets", "tiny,small").split(",")
    rounds = int(opts.get("rounds", "8"))
    from lerobot_advcurio.benchmarks.suite import _interleaved_times, _machine, _matmul_gflops

    result = {
        "machine": _machine(),
        "rounds": rounds,
        "batch_size": 8,
        "matmul_gflops": _matmul_gflops(torch.device("cpu")),
    }
    for preset in presets:
        steps, losses = _variant_steps(preset)
        times = _interleaved_times(steps, rounds)
        ref = times["reference"]
        row = {
            "reference_step_s": min(ref),
            "losses_first_step": losses,
            "speedup": {
                name: statistics.median(r / t for r, t in zip(ref, ts, strict=True))
                for name, ts in times.items()
                if name != "reference"
            },
            "step_s": {name: min(ts) for name, ts in times.items()},
        }
        row["profile"] = prof = _profile(steps["reference"])
        conv_gflop = _conv_gflop(preset)
        # the convolutions' own rate: their counted FLOPs over their profiled self time
        prof["convolution_gflop_per_step"] = conv_gflop
        prof["convolution_gflops_per_s"] = conv_gflop / (prof["convolution_share"] * prof["self_cpu_ms_per_step"] / 1e3)
        row["threads"] = _thread_scaling(preset, rounds)
        result[preset] = row
        print(preset, json.dumps({k: round(v, 3) for k, v in row["speedup"].items()}), flush=True)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=2))
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
