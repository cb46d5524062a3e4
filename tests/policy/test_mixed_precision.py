"""Training under bf16 autocast, as LeRobot's ``--accelerator.mixed_precision=bf16`` runs the policy's
forward: the loss and the gradients of M and D are the fp32 ones to bf16 rounding (the norms, gate
math, warp, composite and D's logit stay float32). On a CPU without native bf16 it is emulated:
slow, but the same numbers."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lerobot_advcurio.benchmarks.models import _policy, _synthetic_batch


def _loss_and_grads(policy, state, batch, bf16: bool):
    policy.load_state_dict(state)
    policy.zero_grad(set_to_none=True)
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        loss, info = policy.forward(batch)
    loss.backward()
    grads = {name: p.grad.clone() for name, p in policy.named_parameters() if p.grad is not None}
    return float(loss.detach()), info, grads


def test_bf16_autocast_training_step_gives_the_fp32_loss_and_gradients_to_bf16_rounding():
    torch.manual_seed(0)
    policy = _policy("tiny", torch.device("cpu")).train()
    batch = _synthetic_batch(policy, 4, torch.device("cpu"))
    state = {k: v.clone() for k, v in policy.state_dict().items()}
    loss32, info32, grads32 = _loss_and_grads(policy, state, batch, bf16=False)
    loss16, info16, grads16 = _loss_and_grads(policy, state, batch, bf16=True)
    # measured on 2 Zen 5 cores (native bf16): loss and its terms within 2.5e-5 relative, 1 - cosine
    # of the gradients 1.1e-5 (M) and 1.0e-3 (D); the bounds leave ~20x for other CPUs' kernels
    assert abs(loss16 - loss32) <= 5e-4 * abs(loss32)
    for term in ("l1", "d_loss", "g_adv"):
        assert abs(info16[term] - info32[term]) <= 5e-4 * abs(info32[term]), term
    assert set(grads16) == set(grads32)
    for group, min_cosine in (("predictor", 1 - 2e-4), ("discriminator", 1 - 2e-2)):
        names = [n for n in grads32 if n.startswith(group)]
        assert names, group
        ref = torch.cat([grads32[n].flatten() for n in names])
        got = torch.cat([grads16[n].flatten() for n in names])
        assert float(F.cosine_similarity(ref, got, dim=0)) >= min_cosine, group
