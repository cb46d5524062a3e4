"""The same settings give the same model: a training stage killed after a complete intermediate
checkpoint and rerun ends with the uninterrupted run's state dict, bit for bit, at one fixed thread
count (the experiment's stage function, ``stages.training.train``, in child processes)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from lerobot_advcurio.data.collect import CollectionSpec, collect
from lerobot_advcurio.data.lerobot_io import video_backend
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.sim.env import BinArmEnv

STEPS, SAVE_FREQ = 12, 4

# a child process: the experiment's training stage on ARGS (json), resumed from its last checkpoint
STAGE = """
import json, sys
from pathlib import Path
from types import SimpleNamespace
from lerobot_advcurio.experiments.transfer.stages import training
out, args, steps = Path(sys.argv[1]), json.loads(sys.argv[2]), int(sys.argv[3])
ex = SimpleNamespace(cfg=SimpleNamespace(subprocess_training=False, progress=False), say=print)
training.train(ex, out, args, steps, "pretrain")
"""


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("repro") / "a"
    spec = CollectionSpec("A", "random", 5, (48, 64), True, 12, True, "local/repro")
    env = BinArmEnv("A", image_size=(48, 64), episode_length=12)
    try:
        collect(env, RandomPolicy(5), spec, root, 4, progress=False)
    finally:
        env.close()
    return "local/repro", root


def _args(repo_id: str, root: Path) -> list[str]:
    return [
        "--policy.type=advcurio",
        "--policy.preset=tiny",
        "--policy.horizon=4",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--dataset.video_backend={video_backend()}",
        f"--steps={STEPS}",
        "--batch_size=4",
        f"--save_freq={SAVE_FREQ}",
        "--log_freq=4",
        "--num_workers=0",
        "--trackio.enable=false",
        "--seed=1000",
    ]


def _stage(out: Path, args: list[str]) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    return subprocess.Popen(
        [sys.executable, "-c", STAGE, str(out), json.dumps(args), str(STEPS)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _finish(proc: subprocess.Popen) -> str:
    log, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, log[-3000:]
    return log


def _checkpointed(out: Path, step: int) -> bool:
    """Whether the run's ``last`` checkpoint is complete at ``step`` or later."""
    state = out / "checkpoints" / "last" / "training_state" / "training_step.json"
    try:
        return json.loads(state.read_text())["step"] >= step
    except (OSError, ValueError, KeyError):
        return False


def _final(out: Path) -> dict[str, torch.Tensor]:
    return load_file(out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors")


@pytest.mark.slow
def test_a_training_stage_killed_after_a_checkpoint_and_rerun_ends_bit_for_bit_where_the_uninterrupted_run_ends(
    data, tmp_path
):
    args = _args(*data)
    whole = tmp_path / "whole"
    _finish(_stage(whole, args))

    killed = tmp_path / "killed"
    proc = _stage(killed, args)
    deadline = time.monotonic() + 300
    while not _checkpointed(killed, SAVE_FREQ) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed: give it more steps"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    step = json.loads((killed / "checkpoints" / "last" / "training_state" / "training_step.json").read_text())["step"]
    assert SAVE_FREQ <= step < STEPS  # killed after an intermediate checkpoint, before the end
    log = _finish(_stage(killed, args))
    assert f"[pretrain] resuming from its step-{step} checkpoint" in log

    reference, resumed = _final(whole), _final(killed)
    assert reference.keys() == resumed.keys()
    differ = [k for k in reference if not torch.equal(reference[k], resumed[k])]
    assert not differ, f"{len(differ)} of {len(reference)} tensors differ after the resume, e.g. {differ[:3]}"
    # the comparison can fail: another seed gives another model
    other = tmp_path / "other_seed"
    _finish(_stage(other, [a if a != "--seed=1000" else "--seed=1001" for a in args]))
    assert any(not torch.equal(reference[k], _final(other)[k]) for k in reference)
