"""The planning fast paths of ``models/fast/`` against the reference modules they subclass.

Each fast class must keep the reference's checkpoint format and compute the reference's function:
with autograd it runs the reference's code (bit for bit), without it the fast code (up to float
rounding, and to bf16 rounding under autocast).
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from fixture_paths import FIXTURES
from torch import nn

import lerobot_advcurio.models as models_package
from lerobot_advcurio.models import (
    ContextEncoding,
    DiscriminatorConfig,
    FlowPredictor,
    PredictorConfig,
    TrajectoryDiscriminator,
    warp,
)
from lerobot_advcurio.models.fast import (
    PLANNING_LAYOUTS,
    FastContextEncoding,
    FastFlowPredictor,
    FastTrajectoryDiscriminator,
    mixed_layout_convs,
)
from lerobot_advcurio.models.fast.layout import is_channels_last
from lerobot_advcurio.models.fast.predictor import _lstm_step

C, H, IMG = 2, 4, (48, 64)
A = S = 5
# The checkpoint format: state-dict keys with their shapes, and module paths, per preset.
CHECKPOINT_FORMAT = json.loads((FIXTURES / "model_state_dict_keys.json").read_text())


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def predictor_pair(**overrides) -> tuple[FlowPredictor, FastFlowPredictor]:
    """A reference predictor and a fast one with the same weights (tiny preset)."""
    cfg = PredictorConfig.from_preset("tiny", **overrides)
    ref = FlowPredictor(cfg).eval()
    fast = FastFlowPredictor(cfg).eval()
    fast.load_state_dict(ref.state_dict())
    return ref, fast


def discriminator_pair(horizon: int = H) -> tuple[TrajectoryDiscriminator, FastTrajectoryDiscriminator]:
    cfg = DiscriminatorConfig.from_preset("tiny", horizon=horizon)
    ref = TrajectoryDiscriminator(cfg).eval()
    fast = FastTrajectoryDiscriminator(cfg).eval()
    fast.load_state_dict(ref.state_dict())
    return ref, fast


def random_inputs(b: int, context_frames: int = C, state_dim: int = S, horizon: int = H):
    ctx = torch.rand(b, context_frames, 3, *IMG)
    actions = torch.rand(b, context_frames - 1 + horizon, A) * 2 - 1
    states = torch.randn(b, context_frames, state_dim) if state_dim else None
    return ctx, actions, states


# ---------------------------------------------------------------------------------------------
# Structure


@pytest.mark.parametrize("preset", ["tiny", "small", "paper"])
def test_checkpoint_format_is_the_same_for_reference_and_fast_classes(preset):
    """State-dict keys, shapes and module paths match tests/fixtures/model_state_dict_keys.json, so
    checkpoints load into either class; a planning layout adds nothing to the state dict."""
    pcfg, dcfg = PredictorConfig.from_preset(preset), DiscriminatorConfig.from_preset(preset)
    pairs = {
        "FlowPredictor": (FlowPredictor(pcfg), FastFlowPredictor(pcfg)),
        "TrajectoryDiscriminator": (TrajectoryDiscriminator(dcfg), FastTrajectoryDiscriminator(dcfg)),
    }
    for name, (ref, fast) in pairs.items():
        want = CHECKPOINT_FORMAT[preset][name]
        for model in (ref, fast):
            assert sorted(model.state_dict()) == sorted(want["state_dict"]), name
            assert {k: list(v.shape) for k, v in model.state_dict().items()} == want["state_dict"], name
            assert [n for n, _ in model.named_modules()] == want["modules"], name
        fast.load_state_dict(ref.state_dict())  # strict, both ways
        ref.load_state_dict(fast.state_dict())
    fast_predictor = pairs["FlowPredictor"][1]
    fast_predictor.set_planning_layout("mixed")
    assert sorted(fast_predictor.state_dict()) == sorted(CHECKPOINT_FORMAT[preset]["FlowPredictor"]["state_dict"])


def _package_imports(path: Path) -> set[str]:
    """The lerobot_advcurio modules a file imports (relative imports resolved)."""
    package = "lerobot_advcurio." + ".".join(path.relative_to(Path(models_package.__file__).parents[1]).parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("lerobot_advcurio")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{node.module}" if node.module else base
                names = [module] if node.module else [f"{module}.{a.name}" for a in node.names]
                out |= set(names)
            elif node.module and node.module.startswith("lerobot_advcurio"):
                out.add(node.module)
    return out


def test_models_import_only_each_other_and_the_reference_never_imports_fast():
    root = Path(models_package.__file__).parent
    files = sorted(root.glob("*.py")) + sorted((root / "fast").glob("*.py"))
    assert {f.name for f in files} >= {"predictor.py", "discriminator.py", "layout.py"}
    for path in files:
        imports = _package_imports(path)
        assert all(m.startswith("lerobot_advcurio.models") for m in imports), (path, imports)
        if path.parent == root:  # the reference modules and the package's __init__
            assert not any(m.startswith("lerobot_advcurio.models.fast") for m in imports), (path, imports)


@pytest.mark.parametrize("bf16", [False, True])
@pytest.mark.parametrize("layout", PLANNING_LAYOUTS)
def test_planning_layout_reaches_the_expected_convs(layout, bf16):
    """The convs a layout flags are those that read channels-last inputs in the fast path (enc3's
    too under ``mixed``: it reads the h/4 LSTM's ``h``, written in that LSTM's conv format), every
    conv input is written in the autocast dtype, and the first conv runs outside its module."""
    _, model = predictor_pair()
    model.set_planning_layout(layout)
    convs = {name: m for name, m in model.named_modules() if isinstance(m, nn.Conv2d)}
    flagged = {name for name, m in convs.items() if m.channels_last_input}
    expected_flags = {
        "default": set(),
        "mixed": {"dec1.conv", "dec2.conv", "lstm2.conv", "lstm3.conv"},
        "channels_last": set(convs),
    }[layout]
    assert flagged == expected_flags
    assert {id(m) for m in mixed_layout_convs(model)} == {
        id(convs[n]) for n in ("dec1.conv", "dec2.conv", "lstm2.conv", "lstm3.conv")
    }

    seen: dict[str, set] = {}

    def record(name):
        return lambda module, args: seen.setdefault(name, set()).add((is_channels_last(args[0]), args[0].dtype))

    hooks = [m.register_forward_pre_hook(record(name)) for name, m in convs.items()]
    try:
        ctx, actions, states = random_inputs(2)
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            model(ctx, actions, states)
    finally:
        for hook in hooks:
            hook.remove()
    assert "enc1.conv" not in seen and set(seen) == set(convs) - {"enc1.conv"}
    dtype = torch.bfloat16 if bf16 else torch.float32
    channels_last = {name for name, formats in seen.items() if formats == {(True, dtype)}}
    plain = {name for name, formats in seen.items() if formats == {(False, dtype)}}
    assert channels_last | plain == set(seen)  # one format per conv, in the autocast dtype
    expected = {
        "default": set(),
        "mixed": {"dec1.conv", "dec2.conv", "lstm2.conv", "lstm3.conv", "enc3.conv"},
        "channels_last": set(seen),
    }[layout]
    assert channels_last == expected


# ---------------------------------------------------------------------------------------------
# Predictor


def test_fast_predictor_with_autograd_is_the_reference_bit_for_bit():
    ref, fast = predictor_pair()
    ctx, actions, states = random_inputs(2)
    future = torch.rand(2, H, 3, *IMG)
    fast.set_planning_layout("mixed")  # only read without autograd
    outs, grads = [], []
    for model in (ref, fast):
        out = model(
            ctx, actions, states, future_frames=future, sample_prob=0.5, generator=torch.Generator().manual_seed(1)
        )
        F.l1_loss(out, future).backward()
        outs.append(out.detach())
        grads.append([p.grad for p in model.parameters()])
    assert torch.equal(outs[0], outs[1])
    assert all(torch.equal(a, b) for a, b in zip(*grads, strict=True))
    with torch.enable_grad():
        assert type(fast.encode_context(ctx, actions[:, : C - 1], states)) is ContextEncoding


@pytest.mark.parametrize(
    "overrides", [{}, {"context_frames": 1}, {"context_frames": 3, "state_dim": 0}, {"num_flows": 1}]
)
@pytest.mark.parametrize("layout", PLANNING_LAYOUTS)
def test_fast_predictor_without_autograd_matches_the_reference(layout, overrides):
    """forward, and rollouts from a shared encoding (one context: broadcast views), in fp32 and
    under bf16 autocast; the reference computes its plain path without autograd too."""
    ref, fast = predictor_pair(**overrides)
    fast.set_planning_layout(layout)
    c, s = overrides.get("context_frames", C), overrides.get("state_dim", S)
    ctx, actions, states = random_inputs(2, c, s)
    candidates = torch.rand(5, H, A) * 2 - 1
    index = torch.tensor([0, 1, 1, 0, 1])
    one = torch.zeros(5, dtype=torch.long)
    past = actions[:, : c - 1]
    with torch.no_grad():
        want = ref(ctx, actions, states)
        want_idx = ref.rollout(ref.encode_context(ctx, past, states), candidates, index)
        want_one = ref.rollout(
            ref.encode_context(ctx[:1], past[:1], None if states is None else states[:1]), candidates, one
        )

        encoding = fast.encode_context(ctx, past, states)
        assert isinstance(encoding, FastContextEncoding) and encoding.first_step is not None
        torch.testing.assert_close(fast(ctx, actions, states), want, atol=1e-5, rtol=0)
        torch.testing.assert_close(fast.rollout(encoding, candidates, index), want_idx, atol=1e-5, rtol=0)
        single = fast.encode_context(ctx[:1], past[:1], None if states is None else states[:1])
        assert single.select(one).frame.stride(0) == 0  # broadcast views, no copies
        frames = fast.rollout(single, candidates, one, stack=False)
        torch.testing.assert_close(torch.stack(frames, dim=1), want_one, atol=1e-5, rtol=0)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out_bf16 = fast(ctx, actions, states)
        assert out_bf16.dtype == torch.float32 and (out_bf16 - want).abs().max() < 0.05


def test_fast_predictor_channels_last_parameters_match_the_reference():
    """``model.to(memory_format=torch.channels_last)`` with channels-last frames (nhwc)."""
    ref, fast = predictor_pair()
    fast = fast.to(memory_format=torch.channels_last)
    ctx, actions, states = random_inputs(3)
    ctx_cl = ctx.flatten(0, 1).contiguous(memory_format=torch.channels_last).unflatten(0, (3, C))
    with torch.no_grad():
        want = ref(ctx, actions, states)
        torch.testing.assert_close(fast(ctx_cl, actions, states), want, atol=1e-5, rtol=0)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            assert (fast(ctx_cl, actions, states).float() - want).abs().max() < 0.05


@pytest.mark.parametrize("layout", ["default", "mixed"])
def test_fast_step_is_the_warp_composite_of_its_head(layout):
    """The fast step's frame is the documented math on its head's output: bilinear upsampling,
    softmax over the masks, :func:`warp` of the frame by each flow, composite, clamp."""
    _, fast = predictor_pair()
    fast.set_planning_layout(layout)
    with torch.no_grad():
        fast.head.weight.normal_(std=0.5)  # flows of several pixels, sharp masks
    k, (h, w) = fast.cfg.num_flows, IMG
    frame, first = torch.rand(3, 3, h, w), torch.rand(3, 3, h, w)
    cond = torch.randn(3, A + S)
    heads = []
    hook = fast.head.register_forward_hook(lambda module, args, out: heads.append(out))
    try:
        with torch.no_grad():
            got, _ = fast.step(frame, cond, first, [None, None, None])
    finally:
        hook.remove()
    head = heads[0].float()
    assert head[:, : 2 * k].abs().max() > 2.0
    up = F.interpolate(head, size=(h, w), mode="bilinear", align_corners=False)
    masks = torch.softmax(up[:, 2 * k :], dim=1)
    want = sum(masks[:, j : j + 1] * warp(frame, up[:, 2 * j : 2 * j + 2]) for j in range(k))
    want = (want + masks[:, k : k + 1] * first).clamp(0, 1)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=0)


def test_sigmoid_gates_match_the_reference_cell():
    """On a CPU the fast cell computes tanh through sigmoid with a folded scale: same (h, c)."""
    ref, _ = predictor_pair()
    cell = ref.lstm2
    with torch.no_grad():
        cell.norm.weight.normal_(1.0, 0.5)
        cell.norm.bias.normal_(0.0, 1.0)
        x = torch.randn(4, 8, 12, 16)
        state = (torch.randn(4, 8, 12, 16), torch.randn(4, 8, 12, 16))
        for s in (None, state):
            want_h, want_c = cell(x, s)
            got_h, got_c = _lstm_step(cell, x, s)
            torch.testing.assert_close(got_h, want_h, atol=1e-6, rtol=0)
            torch.testing.assert_close(got_c, want_c, atol=1e-6, rtol=0)


# ---------------------------------------------------------------------------------------------
# Discriminator


@pytest.mark.parametrize("horizon", [H, H + 1])
def test_fast_discriminator_matches_the_reference(horizon):
    """Without autograd (whole clips, a list of parts, the context as a broadcast view) and when
    only D's parameters need gradients (training D on real clips): the reference's logits and,
    up to rounding, its parameter gradients; with a gradient to the frames: the reference's code."""
    ref, fast = discriminator_pair(horizon)
    frames = torch.rand(3, C + horizon, 3, *IMG)
    actions = torch.rand(3, C - 1 + horizon, A) * 2 - 1
    with torch.no_grad():
        want = ref(frames, actions)
        torch.testing.assert_close(fast(frames, actions), want, atol=1e-5, rtol=0)
        parts = fast.frame_features([frames[:, :C]] + [frames[:, C + j][:, None] for j in range(horizon)])
        assert isinstance(parts, list) and len(parts) == 1 + horizon
        torch.testing.assert_close(fast.score_features(parts, actions), want, atol=1e-5, rtol=0)
        shared = frames[:1, :C].expand(3, -1, -1, -1, -1)
        want_shared = ref(torch.cat([shared, frames[:, C:]], dim=1), actions)
        views = [fast.frame_features(frames[:1, :C]).expand(3, -1, -1, -1, -1), fast.frame_features(frames[:, C:])]
        torch.testing.assert_close(fast.score_features(views, actions), want_shared, atol=1e-5, rtol=0)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            assert (fast(frames, actions).float() - want).abs().max() < 0.05

    logits = []
    for model in (ref, fast):  # gradients to the parameters only
        model.zero_grad()
        out = model(frames, actions)
        out.sum().backward()
        logits.append(out.detach())
    torch.testing.assert_close(logits[1], logits[0], atol=1e-5, rtol=0)
    for a, b in zip(ref.parameters(), fast.parameters(), strict=True):
        torch.testing.assert_close(b.grad, a.grad, atol=1e-6, rtol=1e-4)

    outs, grads = [], []
    for model in (ref, fast):  # a gradient to the frames: the plain path in both
        x = frames.clone().requires_grad_()
        out = model(x, actions)
        out.sum().backward()
        outs.append(out.detach())
        grads.append(x.grad)
    assert torch.equal(outs[0], outs[1]) and torch.equal(grads[0], grads[1])


def test_fast_discriminator_takes_one_power_iteration_step_per_call_in_train_mode():
    """Spectral norm updates its vectors each time a weight is computed in train mode: the fast
    paths compute each layer's weight once per call, as the reference does."""
    ref, fast = discriminator_pair()
    ref.train()
    fast.train()
    frames = torch.rand(2, C + H, 3, *IMG)
    actions = torch.rand(2, C - 1 + H, A)
    ref(frames, actions)
    fast(frames, actions)  # folded first layer (no gradient to the frames)
    with torch.no_grad():
        fast.score_features(fast.frame_features([frames[:, :C], frames[:, C:]]), actions)
        ref(frames, actions)
    for a, b in zip(ref.buffers(), fast.buffers(), strict=True):
        torch.testing.assert_close(b, a, atol=1e-6, rtol=0)
