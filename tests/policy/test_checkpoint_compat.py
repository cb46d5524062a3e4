"""A checkpoint saved by an earlier version of the package still loads and computes the same.

``tests/fixtures/tiny_checkpoint_2026_12`` is a ``tiny`` checkpoint (20 lerobot-train steps on 8 random
domain-A episodes) saved before the package was reorganised into its current rooms; the JSON next to
it holds what that code computed with it on the fixed inputs below: the training loss terms and
the planning score of fixed candidates (fp32, default layout; pinned below whatever the CPU
has). Config keys, state-dict keys and
processor steps must keep loading; the numbers must agree to float tolerance (CPUs differ in the
last bits).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from fixture_paths import FIXTURES

DATA = FIXTURES
CHECKPOINT = DATA / "tiny_checkpoint_2026_12"


def outputs_of(path: Path) -> dict:
    from lerobot_advcurio.policy.runner import load_policy

    policy, _, _ = load_policy(path)
    c = policy.config
    # the stored scores are fp32 ones: pin fp32 planning, which cem_bf16=None (the checkpoint's
    # setting) would turn into bf16 on a CPU with native bf16 (scores 2.5 % off there)
    c.cem_bf16 = False
    g = torch.Generator().manual_seed(0)
    t = c.context_frames + c.horizon
    batch = {
        "observation.images.top": torch.rand(4, t, 3, 48, 64, generator=g),
        "observation.state": torch.randn(4, t, 5, generator=g),
        "action": torch.rand(4, c.context_frames - 1 + c.horizon, 5, generator=g) * 2 - 1,
    }
    policy.eval()
    torch.manual_seed(0)
    with torch.no_grad():
        loss, info = policy.forward(batch)
    context = torch.rand(1, c.context_frames, 3, 48, 64, generator=g)
    states = torch.randn(1, c.context_frames, 5, generator=g)
    past = torch.rand(1, c.context_frames - 1, 5, generator=g) * 2 - 1
    candidates = torch.rand(8, c.horizon, 5, generator=g) * 2 - 1
    index = torch.zeros(8, dtype=torch.long)
    with torch.inference_mode():
        policy.predictor.set_planning_layout("default")
        encodings = policy.encode_context(context, past, states)
        scores = policy.score_candidates(encodings, context, past, candidates, index)
    return {
        "loss": float(loss),
        "info": {k: float(v) for k, v in info.items() if isinstance(v, int | float) or v.numel() == 1},
        "scores": [float(x) for x in scores],
    }


def test_a_checkpoint_from_before_the_reorganisation_loads_and_computes_the_same():
    expected = json.loads((DATA / "tiny_checkpoint_2026_12_outputs.json").read_text())
    got = outputs_of(CHECKPOINT)
    assert got["loss"] == pytest.approx(expected["loss"], rel=1e-4)
    for key, value in expected["info"].items():
        assert got["info"][key] == pytest.approx(value, rel=1e-4, abs=1e-6), key
    assert got["scores"] == pytest.approx(expected["scores"], rel=1e-4, abs=1e-5)
