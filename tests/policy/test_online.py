"""The online refit in process: each refit trains the loaded policy on the staged episodes, is saved
with the pinned processors, and a collection resumed later loads it instead of training again."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from fixture_paths import TINY_CHECKPOINT

CHECKPOINT = TINY_CHECKPOINT


def _stage(folder: Path, episodes: int, steps: int = 12) -> None:
    rng = np.random.default_rng(0)
    folder.mkdir()
    for i in range(episodes):
        np.savez(
            folder / f"ep_{i:06d}.npz",
            images=rng.integers(0, 256, (steps, 48, 64, 3), dtype=np.uint8),
            state=rng.normal(size=(steps, 5)).astype(np.float32),
            action=rng.uniform(-1, 1, (steps, 5)).astype(np.float32),
        )


def _refit(root: Path):
    from lerobot_advcurio.policy.online import OnlineRefit
    from lerobot_advcurio.policy.runner import EnvPolicy

    actor = EnvPolicy.from_checkpoint(CHECKPOINT)
    refit = OnlineRefit(actor, every=2, steps=2, batch_size=2, seed=0, source=CHECKPOINT, progress=False)
    refit.bind(root)
    return actor, refit


def test_online_refit_trains_saves_and_a_resume_loads_the_saved_refit(tmp_path, capsys):
    staged, root = tmp_path / "staged", tmp_path / "dataset"
    _stage(staged, episodes=4)
    actor, refit = _refit(root)
    before = [p.detach().clone() for p in actor.policy.parameters()]
    refit.prepare(1, staged)  # no refit is due before episode 1 (every 2 episodes)
    assert refit.current == 0 and all(torch.equal(a, b) for a, b in zip(before, actor.policy.parameters(), strict=True))
    refit.prepare(3, staged)  # the refit after 2 episodes
    assert refit.current == 2 and (refit.checkpoint(2) / "model.safetensors").is_file()
    assert any((refit.checkpoint(2) / f.name).is_file() for f in CHECKPOINT.glob("policy_*processor*"))
    assert not all(torch.equal(a, b) for a, b in zip(before, actor.policy.parameters(), strict=True))
    assert "[online refit] after 2 episodes" in capsys.readouterr().out
    trained = [p.detach().clone() for p in actor.policy.parameters()]

    again, resumed = _refit(root)  # a resumed collection: the saved refit is loaded, not recomputed
    resumed.prepare(3, staged)
    assert resumed.current == 2 and resumed.log == []
    assert all(torch.equal(a, b) for a, b in zip(trained, again.policy.parameters(), strict=True))
    assert resumed.summary()["refits"] == 1
