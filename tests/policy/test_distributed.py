"""Data-parallel pretraining with LeRobot 0.7's own launcher path: ``torchrun --nproc_per_node=2 -m
lerobot.scripts.lerobot_train`` resolves ``ParallelismConfig`` to two data-parallel workers (DDP over
gloo on a CPU), trains the GAN in its one optimizer, and writes a checkpoint that loads as any other."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from fixture_paths import ROOT

from lerobot_advcurio.data.collect import CollectionSpec, collect
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.sim.env import BinArmEnv

pytestmark = pytest.mark.slow


def test_two_data_parallel_workers_pretrain_one_model(tmp_path):
    from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy

    spec = CollectionSpec("A", "random", 0, (48, 64), False, 30, True, "local/a")
    env = BinArmEnv("A")
    collect(env, RandomPolicy(0), spec, tmp_path / "a", 4, progress=False)
    env.close()
    torchrun = Path(sys.executable).with_name("torchrun")
    out = subprocess.run(
        [
            str(torchrun),
            "--standalone",
            "--nproc_per_node=2",
            "-m",
            "lerobot.scripts.lerobot_train",
            "--policy.type=advcurio",
            "--policy.preset=tiny",
            "--policy.device=cpu",
            "--dataset.repo_id=local/a",
            f"--dataset.root={tmp_path / 'a'}",
            "--steps=3",
            "--batch_size=2",
            "--log_freq=1",
            "--save_freq=3",
            "--policy.push_to_hub=false",
            "--trackio.enable=false",
            "--num_workers=0",
            f"--output_dir={tmp_path / 'train'}",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env={**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"},  # one core per worker
    )
    printed = out.stdout + out.stderr
    assert out.returncode == 0, printed[-4000:]
    assert "2 dp workers" in printed and "dp_replicate=2" in printed
    checkpoint = tmp_path / "train" / "checkpoints" / "last"
    state = json.loads((checkpoint / "training_state" / "training_step.json").read_text())
    assert state["step"] == 3 and state["dp_world_size"] == 2
    policy = AdvCurioPolicy.from_pretrained(checkpoint / "pretrained_model")
    assert all(torch.isfinite(p).all() for p in policy.parameters())
    assert int(policy.train_steps) == 3  # every step reached the model (the GAN's step counter)
