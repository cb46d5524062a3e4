"""bf16 and fp32 planning agree on which candidates are curious, on any CPU.

``cem_bf16=None`` plans in bf16 where the CPU computes it natively (AVX512-BF16 / AMX) and in fp32
elsewhere, so which path the suite exercises depends on the machine. This test runs both on the
same inputs wherever it runs (bf16 is emulated, and slower, on a CPU without it; the rounding is the
same), with the committed ``tiny`` checkpoint, and bounds their agreement:

- Spearman rank correlation of the 200 candidates' scores >= 0.99,
- at least 8 of fp32's 10 elites are bf16's elites too,
- the candidate bf16 would execute is among fp32's best 3.

Measured on an Intel Xeon without native bf16 (three input seeds): rho 0.99998, 10/10 elites, the same
best candidate, scores apart by <= 1.9e-4 on a spread of ~0.03.
"""

from __future__ import annotations

import pytest
import torch
from fixture_paths import TINY_CHECKPOINT

CHECKPOINT = TINY_CHECKPOINT
N, ELITES = 200, 10


def _ranks(x: torch.Tensor) -> torch.Tensor:
    return x.argsort().argsort().double()


@pytest.fixture(scope="module")
def policy():
    from lerobot_advcurio.policy.runner import load_policy

    policy, _, _ = load_policy(CHECKPOINT)
    return policy.eval()


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow)])  # a second case in the full suite
def test_bf16_and_fp32_planning_rank_the_candidates_alike(policy, seed):
    c = policy.config
    g = torch.Generator().manual_seed(seed)
    context = torch.rand(1, c.context_frames, 3, 48, 64, generator=g)
    states = torch.randn(1, c.context_frames, 5, generator=g)
    past = torch.rand(1, c.context_frames - 1, 5, generator=g) * 2 - 1
    candidates = torch.rand(N, c.horizon, 5, generator=g) * 2 - 1
    index = torch.zeros(N, dtype=torch.long)
    scores = {}
    saved = c.cem_bf16
    try:
        for bf16 in (False, True):
            c.cem_bf16 = bf16
            assert c.planning_bf16("cpu") is bf16
            with torch.inference_mode():
                policy.predictor.set_planning_layout(c.planning_layout("cpu"))
                encodings = policy.encode_context(context, past, states)
                scores[bf16] = policy.score_candidates(encodings, context, past, candidates, index).float()
    finally:
        c.cem_bf16 = saved
    fp32, bf16 = scores[False], scores[True]
    assert not torch.equal(fp32, bf16)  # the bf16 path really ran
    rho = float(torch.corrcoef(torch.stack([_ranks(fp32), _ranks(bf16)]))[0, 1])
    shared = set(fp32.topk(ELITES, largest=False).indices.tolist()) & set(
        bf16.topk(ELITES, largest=False).indices.tolist()
    )
    best3 = set(fp32.topk(3, largest=False).indices.tolist())
    report = f"rho {rho:.5f}, {len(shared)}/{ELITES} elites shared, max |diff| {float((fp32 - bf16).abs().max()):.2e}"
    print(report)
    assert rho >= 0.99, report
    assert len(shared) >= 8, report
    assert int(bf16.argmin()) in best3, report
