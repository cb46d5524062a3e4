"""Unit tests of the pure-PyTorch models: flow predictor M, trajectory discriminator D, losses."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils import parametrize

from lerobot_advcurio.models import (
    DISCRIMINATOR_PRESETS,
    PREDICTOR_PRESETS,
    DiscriminatorConfig,
    FlowPredictor,
    PredictorConfig,
    TrajectoryDiscriminator,
    call_detached,
    discriminator_loss,
    generator_adversarial_loss,
    realism,
    scheduled_sampling_prob,
    warp,
)
from lerobot_advcurio.models.fast import FastFlowPredictor, FastTrajectoryDiscriminator

C, H, IMG = 2, 10, (48, 64)
A = S = 5


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def tiny_predictor(**overrides) -> FlowPredictor:
    return FlowPredictor(PredictorConfig.from_preset("tiny", **overrides))


def fast_predictor(**overrides) -> FastFlowPredictor:
    """The planning fast-path subclass of the tiny predictor (the policy's class)."""
    return FastFlowPredictor(PredictorConfig.from_preset("tiny", **overrides))


def tiny_discriminator(**overrides) -> TrajectoryDiscriminator:
    return TrajectoryDiscriminator(DiscriminatorConfig.from_preset("tiny", horizon=H, **overrides))


def random_inputs(b: int, horizon: int = H):
    ctx = torch.rand(b, C, 3, *IMG)
    actions = torch.rand(b, C - 1 + horizon, A) * 2 - 1
    states = torch.randn(b, C, S)
    future = torch.rand(b, horizon, 3, *IMG)
    return ctx, actions, states, future


# ---------------------------------------------------------------------------------------------
# Predictor: shapes and validation


@pytest.mark.parametrize("cls", [FlowPredictor, FastFlowPredictor])
@pytest.mark.parametrize("b", [1, 2])
@pytest.mark.parametrize("context_frames", [1, 2, 3])
def test_shared_context_rollout_equals_forward_on_repeated_inputs(context_frames, b, cls):
    """Planning encodes each context once (the fast path: the first prediction step's action-free
    levels included) and expands it to its candidates (the fast path, one context: broadcast
    views): same predictions."""
    model = cls(PredictorConfig.from_preset("tiny", context_frames=context_frames)).eval()
    n, horizon = 5, 4
    ctx = torch.rand(b, context_frames, 3, *IMG)
    states = torch.randn(b, context_frames, S)
    past = torch.rand(b, context_frames - 1, A) * 2 - 1
    future = torch.rand(n, horizon, A) * 2 - 1
    index = torch.tensor([0, 1, 1, 0, 1]) % b
    with torch.no_grad():
        shared = model.rollout(model.encode_context(ctx, past, states), future, index)
        frames = model.rollout(model.encode_context(ctx, past, states), future, index, stack=False)
        repeated = model(ctx[index], torch.cat((past[index], future), dim=1), states[index])
    assert shared.shape == (n, horizon, 3, *IMG)
    # (float32 rounding: the convs may pick other kernels for other batch sizes)
    torch.testing.assert_close(shared, repeated, rtol=1e-5, atol=1e-5)
    assert len(frames) == horizon and torch.equal(torch.stack(frames, dim=1), shared)
    with pytest.raises(ValueError, match="index"):
        model.rollout(model.encode_context(ctx, past, states), future)  # 5 sequences, 1-2 contexts


@pytest.mark.parametrize("b", [1, 3])
def test_predictor_output_shape_and_range(b):
    model = tiny_predictor()
    ctx, actions, states, _ = random_inputs(b)
    out = model(ctx, actions, states)
    assert out.shape == (b, H, 3, *IMG)
    assert out.dtype == torch.float32
    assert out.min() >= 0.0 and out.max() <= 1.0


def test_predictor_horizon_follows_actions():
    model = tiny_predictor()
    ctx, actions, states, _ = random_inputs(2, horizon=3)
    assert model(ctx, actions, states).shape[1] == 3
    assert model(ctx, actions[:, : C - 1 + 1], states).shape[1] == 1


def test_predictor_samples_are_independent():
    """No batch statistics: a sample's prediction does not depend on the rest of the batch."""
    model = tiny_predictor()
    ctx, actions, states, _ = random_inputs(3)
    together = model(ctx, actions, states)
    alone = model(ctx[1:2], actions[1:2], states[1:2])
    torch.testing.assert_close(together[1:2], alone, atol=1e-5, rtol=0)


def test_predictor_rejects_bad_image_size():
    with pytest.raises(ValueError, match=r"\(45, 64\) must be divisible by 8.*48x64"):
        PredictorConfig(image_size=(45, 64))


def test_predictor_rejects_bad_inputs():
    model = tiny_predictor()
    ctx, actions, states, future = random_inputs(2)
    msg = "actions have dimension 4 but the predictor was built for 5"
    with pytest.raises(ValueError, match=msg):
        model(ctx, actions[..., :4], states)
    with pytest.raises(ValueError, match="got 3 context frames but the predictor was built for 2"):
        model(torch.rand(2, 3, 3, *IMG), actions, states)
    with pytest.raises(ValueError, match="image size"):
        model(torch.rand(2, C, 3, 32, 64), actions, states)
    with pytest.raises(ValueError, match="states must be"):
        model(ctx, actions, states[..., :3])
    with pytest.raises(ValueError, match="needs future_frames"):
        model(ctx, actions, states, sample_prob=0.5)
    with pytest.raises(ValueError, match="future_frames must be"):
        model(ctx, actions, states, future_frames=future[:, :-1], sample_prob=0.5)
    with pytest.raises(ValueError, match="at least C"):
        model(ctx, actions[:, :1], states)


def test_presets():
    assert set(PREDICTOR_PRESETS) == set(DISCRIMINATOR_PRESETS) == {"tiny", "small", "paper"}
    with pytest.raises(ValueError, match="valid presets"):
        PredictorConfig.from_preset("huge")
    with pytest.raises(ValueError, match="valid presets"):
        DiscriminatorConfig.from_preset("huge")
    cfg = PredictorConfig.from_preset("small", action_dim=4)
    assert cfg.widths == PREDICTOR_PRESETS["small"]["widths"] and cfg.action_dim == 4


def test_stateless_predictor():
    model = tiny_predictor(state_dim=0)
    ctx, actions, _, _ = random_inputs(2)
    assert model(ctx, actions).shape == (2, H, 3, *IMG)


# ---------------------------------------------------------------------------------------------
# Predictor: behaviour


def test_untrained_predictor_copies_the_last_frame():
    """Near-zero initial flows, small first-frame mask: step one ~ the last context frame."""
    model = tiny_predictor()
    ctx, actions, states, _ = random_inputs(2)
    first = model(ctx, actions, states)[:, 0]
    err_last = (first - ctx[:, -1]).abs().mean()
    err_first = (first - ctx[:, 0]).abs().mean()
    assert err_last < 0.15 * err_first


def test_scheduled_sampling_with_prob_one_uses_ground_truth_inputs():
    """With sample_prob=1, future input k-1 is the true frame: perturbing it changes step k only
    from k on, and the last true frame (never an input) changes nothing."""
    model = tiny_predictor()
    ctx, actions, states, future = random_inputs(2)
    base = model(ctx, actions, states, future_frames=future, sample_prob=1.0)

    perturbed = future.clone()
    perturbed[:, 3] = torch.rand_like(perturbed[:, 3])
    out = model(ctx, actions, states, future_frames=perturbed, sample_prob=1.0)
    torch.testing.assert_close(out[:, :4], base[:, :4], atol=0, rtol=0)
    assert (out[:, 4] - base[:, 4]).abs().max() > 1e-3

    last_changed = future.clone()
    last_changed[:, -1] = 0.0
    out = model(ctx, actions, states, future_frames=last_changed, sample_prob=1.0)
    torch.testing.assert_close(out, base, atol=0, rtol=0)


def test_scheduled_sampling_prob_zero_ignores_ground_truth_and_draws_are_seeded():
    model = tiny_predictor()
    ctx, actions, states, future = random_inputs(4)
    free = model(ctx, actions, states)
    torch.testing.assert_close(model(ctx, actions, states, future_frames=future), free)

    def mixed(seed):
        gen = torch.Generator().manual_seed(seed)
        return model(ctx, actions, states, future_frames=future, sample_prob=0.5, generator=gen)

    torch.testing.assert_close(mixed(1), mixed(1), atol=0, rtol=0)
    forced = model(ctx, actions, states, future_frames=future, sample_prob=1.0)
    m = mixed(1)
    assert not torch.equal(m, free) and not torch.equal(m, forced)


def test_scheduled_sampling_prob_schedule():
    k = 900.0
    assert scheduled_sampling_prob(0, k) == pytest.approx(k / (k + 1))
    assert scheduled_sampling_prob(5000, k) == pytest.approx(k / (k + math.exp(5000 / k)))
    values = [scheduled_sampling_prob(s, k) for s in range(0, 20000, 500)]
    assert all(a >= b for a, b in zip(values, values[1:], strict=False))
    assert scheduled_sampling_prob(10**9, k) == 0.0  # no overflow
    with pytest.raises(ValueError):
        scheduled_sampling_prob(0, 0.0)


def test_warp_by_constant_flow_shifts_one_pixel():
    image = torch.rand(2, 3, 8, 10)
    flow = torch.zeros(2, 2, 8, 10)
    torch.testing.assert_close(warp(image, flow), image, atol=1e-6, rtol=0)

    flow[:, 0] = 1.0  # sample one pixel to the right: content moves left
    out = warp(image, flow)
    torch.testing.assert_close(out[..., :-1], image[..., 1:], atol=1e-6, rtol=0)
    torch.testing.assert_close(out[..., -1], image[..., -1], atol=1e-6, rtol=0)  # border

    flow = torch.zeros(2, 2, 8, 10)
    flow[:, 1] = -1.0  # sample one pixel up: content moves down
    out = warp(image, flow)
    torch.testing.assert_close(out[..., 1:, :], image[..., :-1, :], atol=1e-6, rtol=0)


def test_bilinear_upsample_matrix_matches_interpolate():
    from lerobot_advcurio.models.predictor import bilinear_upsample_matrix

    x = torch.randn(2, 3, 5, 7)
    up = bilinear_upsample_matrix(5) @ x @ bilinear_upsample_matrix(7).T
    ref = F.interpolate(x, size=(10, 14), mode="bilinear", align_corners=False)
    torch.testing.assert_close(up, ref, atol=1e-6, rtol=0)


@pytest.mark.parametrize("num_flows", [1, 2, 4])
def test_fast_composite_equals_upsample_warp_softmax_reference(num_flows):
    """The step's composite (GEMM upsampling straight into the sampling grid, one grid_sample for
    all flows) is the documented math: bilinear upsampling, per-flow warp, softmax, composite."""
    model = tiny_predictor(num_flows=num_flows)
    k, (h, w) = num_flows, IMG
    head = torch.randn(3, 3 * k + 1, h // 2, w // 2) * 4  # flows of several pixels, sharp masks
    frame, first = torch.rand(3, 3, h, w), torch.rand(3, 3, h, w)
    up = F.interpolate(head, size=(h, w), mode="bilinear", align_corners=False)
    masks = torch.softmax(up[:, 2 * k :], dim=1)
    ref = sum(masks[:, j : j + 1] * warp(frame, up[:, 2 * j : 2 * j + 2]) for j in range(k))
    ref = (ref + masks[:, k : k + 1] * first).clamp(0, 1)
    torch.testing.assert_close(model._composite(head, frame, first), ref, atol=1e-5, rtol=0)


def test_gradients_reach_every_predictor_parameter():
    model = tiny_predictor()
    ctx, actions, states, future = random_inputs(2, horizon=3)
    loss = F.l1_loss(model(ctx, actions, states), future)
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_predictor_inference_mode_channels_last_and_bf16_autocast():
    model = fast_predictor().eval()  # with autograd the reference's code, without it the fast path
    ctx, actions, states, _ = random_inputs(3, horizon=4)
    train_path = model(ctx, actions, states).detach()
    with torch.inference_mode():
        ref = model(ctx, actions, states)
        with torch.autocast("cpu", dtype=torch.bfloat16):  # default layout, bf16 convs
            out_bf16_default = model(ctx, actions, states)
        for layout in ("mixed", "channels_last"):  # activations channels-last, parameters as they were
            model.set_planning_layout(layout)
            torch.testing.assert_close(model(ctx, actions, states), ref, atol=1e-4, rtol=0)
        model.set_planning_layout("default")
        assert all(p.is_contiguous() for p in model.parameters())
        with pytest.raises(ValueError, match="planning layout"):
            model.set_planning_layout("nhwc")
        model_cl = model.to(memory_format=torch.channels_last)
        ctx_cl = ctx.flatten(0, 1).contiguous(memory_format=torch.channels_last)
        ctx_cl = ctx_cl.unflatten(0, (3, C))
        out_cl = model_cl(ctx_cl, actions, states)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out_bf16 = model_cl(ctx_cl, actions, states)
    assert out_cl.shape == out_bf16.shape == (3, 4, 3, *IMG)
    assert torch.isfinite(out_bf16).all()
    torch.testing.assert_close(out_cl, ref, atol=1e-4, rtol=0)
    assert (out_bf16.float() - ref).abs().max() < 0.05
    assert out_bf16_default.dtype == torch.float32 and (out_bf16_default - ref).abs().max() < 0.05
    # the training path (plain ops, autograd) gives the same frames as the planning path
    torch.testing.assert_close(train_path, ref, atol=1e-4, rtol=0)


def _moving_square(n: int, horizon: int, gen: torch.Generator):
    """Frames of a 7x7 square on a grey background; the action's (dx, dy) moves it 2*a pixels."""
    h, w = IMG
    t_total = C + horizon
    pos = torch.stack(
        (
            torch.randint(10, h - 10, (n,), generator=gen),
            torch.randint(10, w - 10, (n,), generator=gen),
        ),
        dim=1,
    )  # (row, col)
    moves = torch.randint(-2, 3, (n, t_total - 1, 2), generator=gen)  # (dx, dy) pixels
    actions = torch.zeros(n, t_total - 1, A)
    actions[..., :2] = moves / 2
    frames = torch.full((n, t_total, 3, h, w), 0.2)
    states = torch.zeros(n, t_total, S)
    rows, cols = torch.arange(h)[:, None], torch.arange(w)[None, :]
    for t in range(t_total):
        if t > 0:
            pos = pos + moves[:, t - 1].flip(1)
            pos[:, 0].clamp_(3, h - 4)
            pos[:, 1].clamp_(3, w - 4)
        inside = ((rows - pos[:, 0, None, None]).abs() <= 3) & ((cols - pos[:, 1, None, None]).abs() <= 3)
        frames[:, t, 0][inside] = 1.0
        frames[:, t, 1][inside] = 0.8
        states[:, t, 0], states[:, t, 1] = pos[:, 1] / w, pos[:, 0] / h
    return frames[:, :C], actions, states[:, :C], frames[:, C:]


@pytest.mark.slow
def test_tiny_predictor_learns_moving_square():
    """150 Adam steps beat the copy-last-frame baseline on held-out clips."""
    horizon = 4
    gen = torch.Generator().manual_seed(0)
    train = _moving_square(256, horizon, gen)
    test = _moving_square(64, horizon, gen)
    model = tiny_predictor()
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    for _ in range(150):
        idx = torch.randint(0, 256, (8,), generator=gen)
        ctx, actions, states, future = (x[idx] for x in train)
        loss = F.l1_loss(model(ctx, actions, states), future)
        opt.zero_grad()
        loss.backward()
        opt.step()
    ctx, actions, states, future = test
    with torch.no_grad():
        pred = model(ctx, actions, states)
    copy = ctx[:, -1:].expand_as(future)
    assert F.l1_loss(pred, future) < 0.6 * F.l1_loss(copy, future)
    assert F.mse_loss(pred, future) < 0.5 * F.mse_loss(copy, future)


# ---------------------------------------------------------------------------------------------
# Discriminator


def test_discriminator_logits_shape_and_validation():
    disc = tiny_discriminator()
    frames = torch.rand(3, C + H, 3, *IMG)
    actions = torch.rand(3, C - 1 + H, A)
    logits = disc(frames, actions)
    assert logits.shape == (3,) and torch.isfinite(logits).all()
    with pytest.raises(ValueError, match="built for C \\+ H"):
        disc(frames[:, :-1], actions[:, :-1])
    with pytest.raises(ValueError, match="actions must be"):
        disc(frames, actions[:, :-1])
    with pytest.raises(ValueError, match="actions have dimension 4"):
        disc(frames, actions[..., :4])
    with pytest.raises(ValueError, match="image size"):
        disc(frames[..., :32, :], actions)
    any_length = TrajectoryDiscriminator(DiscriminatorConfig.from_preset("tiny", horizon=None))
    assert any_length(frames[:, :5], actions[:, :4]).shape == (3,)
    with pytest.raises(ValueError, match="loss must be"):
        DiscriminatorConfig(loss="hinge")


@pytest.mark.parametrize("horizon", [H, H + 1])
def test_discriminator_planning_path_equals_autograd_path(horizon):
    """Without autograd D folds its input shift into the first conv, computes the tiled actions'
    share of the first 3-D conv from the actions, and sums that conv frame by frame (optionally
    from separate context / future features, the context as a broadcast view): same logits."""
    disc = FastTrajectoryDiscriminator(DiscriminatorConfig.from_preset("tiny", horizon=horizon)).eval()
    frames = torch.rand(3, C + horizon, 3, *IMG)
    actions = torch.rand(3, C - 1 + horizon, A) * 2 - 1
    ref = disc(frames.clone().requires_grad_(), actions).detach()
    other = disc(frames.clone().requires_grad_(), actions.flip(1)).detach()
    assert (other - ref).abs().max() > 1e-3  # the actions matter: the comparison can fail
    with torch.no_grad():
        torch.testing.assert_close(disc(frames, actions), ref, atol=1e-5, rtol=0)
        split = [disc.frame_features(frames[:, :C]), disc.frame_features(frames[:, C:])]
        torch.testing.assert_close(disc.score_features(split, actions), ref, atol=1e-5, rtol=0)
        torch.testing.assert_close(disc(frames, actions.flip(1)), other, atol=1e-5, rtol=0)
        # one context shared by every trajectory, passed as a broadcast view (a replan's case)
        shared = frames[:1, :C].expand(3, -1, -1, -1, -1)
        want = disc(torch.cat([shared, frames[:, C:]], dim=1).clone().requires_grad_(), actions).detach()
        views = [disc.frame_features(frames[:1, :C]).expand(3, -1, -1, -1, -1), split[1]]
        torch.testing.assert_close(disc.score_features(views, actions), want, atol=1e-5, rtol=0)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            assert (disc.score_features(split, actions).float() - ref).abs().max() < 0.05


def test_discriminator_has_no_batch_norm_and_is_spectrally_normalised():
    disc = TrajectoryDiscriminator(DiscriminatorConfig.from_preset("small"))
    layers = 0
    for module in disc.modules():
        assert not isinstance(module, nn.modules.batchnorm._BatchNorm)
        assert not any("running" in name for name, _ in module.named_buffers(recurse=False))
        if isinstance(module, (nn.Conv3d, nn.Conv2d, nn.Linear)):
            assert parametrize.is_parametrized(module, "weight")
            layers += 1
    assert layers == 5


def test_discriminator_detached_call_matches_and_blocks_parameter_gradients():
    disc = tiny_discriminator().eval()
    frames = torch.rand(2, C + H, 3, *IMG, requires_grad=True)
    actions = torch.rand(2, C - 1 + H, A)
    ref = disc(frames, actions)
    out = call_detached(disc, frames, actions)
    torch.testing.assert_close(out, ref)
    disc.zero_grad(set_to_none=True)
    out.sum().backward()
    assert all(p.grad is None for p in disc.parameters())
    assert frames.grad is not None and frames.grad.abs().sum() > 0


def test_one_backward_separates_discriminator_and_generator_gradients():
    """D-loss on detached fakes + G-loss through a detached D: each gets only its own gradient."""
    disc = tiny_discriminator().eval()  # eval: no power-iteration updates between the runs
    real = torch.rand(2, C + H, 3, *IMG)
    actions = torch.rand(2, C - 1 + H, A)
    fake = torch.rand(2, C + H, 3, *IMG, requires_grad=True)  # stands in for M's output

    d_loss = discriminator_loss(disc(real, actions), disc(fake.detach(), actions))
    g_loss = generator_adversarial_loss(call_detached(disc, fake, actions))
    (d_loss + g_loss).backward()
    combined_d = [p.grad.clone() for p in disc.parameters()]
    combined_fake = fake.grad.clone()

    disc.zero_grad(set_to_none=True)
    fake.grad = None
    discriminator_loss(disc(real, actions), disc(fake.detach(), actions)).backward()
    for got, want in zip(combined_d, (p.grad for p in disc.parameters()), strict=True):
        torch.testing.assert_close(got, want)
    disc.zero_grad(set_to_none=True)
    generator_adversarial_loss(disc(fake, actions)).backward()
    torch.testing.assert_close(combined_fake, fake.grad)


def test_discriminator_trains_in_train_mode_through_spectral_norm():
    torch.manual_seed(0)
    disc = tiny_discriminator().train()
    frames = torch.rand(2, C + H, 3, *IMG)
    actions = torch.rand(2, C - 1 + H, A)
    loss = discriminator_loss(disc(frames, actions), call_detached(disc, frames, actions).detach())
    loss.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in disc.parameters())

    # A few Adam steps separate two kinds of clips (dim "real" vs bright "fake"); spectral norm's
    # power iteration runs in train mode only.
    real, fake = 0.5 * torch.rand(4, C + H, 3, *IMG), 0.5 + 0.5 * torch.rand(4, C + H, 3, *IMG)
    acts = torch.rand(4, C - 1 + H, A)
    norms = [m for m in disc.modules() if hasattr(m, "_u")]
    assert norms
    u0 = [m._u.clone() for m in norms]
    opt = torch.optim.Adam(disc.parameters(), lr=1e-3)
    losses = []
    for _ in range(30):
        loss = discriminator_loss(disc(real, acts), disc(fake, acts))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], losses
    # (a layer with one output has a 1-D u: always 1)
    assert all(not torch.equal(u, m._u) for u, m in zip(u0, norms, strict=True) if u.numel() > 1)
    disc.eval()
    u1 = [m._u.clone() for m in norms]
    with torch.no_grad():
        disc(real, acts)
    assert all(torch.equal(u, m._u) for u, m in zip(u1, norms, strict=True))


# ---------------------------------------------------------------------------------------------
# Losses


def test_log_losses_known_values():
    zeros = torch.zeros(4)
    assert discriminator_loss(zeros, zeros).item() == pytest.approx(2 * math.log(2))
    assert generator_adversarial_loss(zeros).item() == pytest.approx(math.log(2))
    # Raw logits go straight into one with-logits loss: a confident fake costs G ~ its logit
    # (a sigmoid applied first would squash this to ~log 2).
    confident_fake = torch.full((2,), -30.0)
    assert generator_adversarial_loss(confident_fake).item() == pytest.approx(30.0, abs=1e-4)
    big = torch.full((2,), 30.0)
    assert discriminator_loss(big, -big).item() == pytest.approx(0.0, abs=1e-6)
    assert discriminator_loss(-big, big).item() == pytest.approx(60.0, abs=1e-4)


def test_lsgan_losses_known_values():
    real, fake = torch.tensor([1.0, 3.0]), torch.tensor([0.0, 2.0])
    # mean((real-1)^2) = 2, mean(fake^2) = 2
    assert discriminator_loss(real, fake, kind="lsgan").item() == pytest.approx(4.0)
    # mean((fake-1)^2) = 1
    assert generator_adversarial_loss(fake, kind="lsgan").item() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="loss kind"):
        discriminator_loss(real, fake, kind="hinge")


def test_loss_weights_mask_samples():
    real = torch.tensor([0.0, 100.0, 0.0])
    fake = torch.tensor([0.0, -100.0, 50.0])
    keep_first = torch.tensor([1.0, 0.0, 0.0])
    for kind in ("log", "lsgan"):
        masked = discriminator_loss(real, fake, kind, real_weight=keep_first, fake_weight=keep_first)
        only_first = discriminator_loss(real[:1], fake[:1], kind)
        assert masked.item() == pytest.approx(only_first.item())
        g_masked = generator_adversarial_loss(fake, kind, weight=torch.tensor([0.0, 1.0, 1.0]))
        assert g_masked.item() == pytest.approx(generator_adversarial_loss(fake[1:], kind).item())
    none_kept = generator_adversarial_loss(fake, weight=torch.zeros(3))
    assert none_kept.item() == 0.0


def test_realism_scores():
    logits = torch.tensor([-2.0, 0.0, 3.0])
    torch.testing.assert_close(realism(logits, "log"), torch.sigmoid(logits))
    torch.testing.assert_close(realism(logits, "lsgan"), logits)


def test_one_sided_label_smoothing_moves_only_the_real_target():
    logits = torch.tensor([2.0, -1.0])
    smooth = discriminator_loss(logits, logits, real_target=0.9)
    real = -(0.9 * torch.log(torch.sigmoid(logits)) + 0.1 * torch.log(1 - torch.sigmoid(logits))).mean()
    fake = -torch.log(1 - torch.sigmoid(logits)).mean()
    assert smooth.item() == pytest.approx((real + fake).item(), rel=1e-6)
    assert discriminator_loss(logits, logits, kind="lsgan", real_target=0.9).item() == pytest.approx(
        ((logits - 0.9) ** 2).mean().item() + (logits**2).mean().item()
    )
