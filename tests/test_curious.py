"""Curious collection in domain B and lerobot-eval with a tiny pretrained advcurio checkpoint."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_advcurio.data.collect import CollectionSpec, collect
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.sim.env import BinArmEnv

ROOT = Path(__file__).resolve().parents[1]
CEM = ["--cem_samples=8", "--cem_iterations=2"]


def run(module, *args, check=True, timeout=600):
    out = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout,
                         cwd=ROOT)
    if check:
        assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A tiny advcurio model pretrained for a few steps on domain A with stock lerobot-train."""
    tmp = tmp_path_factory.mktemp("ckpt")
    spec = CollectionSpec("A", "random", 0, (48, 64), False, 30, True, "local/a")
    env = BinArmEnv("A")
    collect(env, RandomPolicy(0), spec, tmp / "a", 4, progress=False)
    env.close()
    run("lerobot.scripts.lerobot_train", "--policy.type=advcurio", "--policy.preset=tiny", "--policy.device=cpu",
        "--dataset.repo_id=local/a", f"--dataset.root={tmp / 'a'}", "--steps=3", "--batch_size=2",
        "--policy.push_to_hub=false", f"--output_dir={tmp / 'train'}", "--wandb.enable=false", "--num_workers=0",
        "--save_freq=3")
    return tmp / "train" / "checkpoints" / "last" / "pretrained_model"


def actions_of(root, repo_id="local/b"):
    ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    return ds, np.asarray(ds.hf_dataset.with_format("numpy")["action"])


def test_curious_collection_writes_the_dataset_schema_and_is_reproducible(checkpoint, tmp_path):
    args = ["--domain=B", "--policy=curious", f"--policy_path={checkpoint}", "--episodes=3", "--repo_id=local/b",
            "--seed=7", "--video=false", "--progress=false", *CEM]
    run("lerobot_advcurio.scripts.collect", *args, f"--root={tmp_path / 'one'}")
    ds, first = actions_of(tmp_path / "one")
    assert ds.num_episodes == 3 and ds.num_frames == 90
    assert ds.meta.robot_type == "advcurio_baxter_sim"
    assert {"observation.images.top", "observation.state", "action", "gripper_force", "grasped"} <= set(ds.meta.features)
    assert np.all(np.abs(first) <= 1.0 + 1e-6)
    run("lerobot_advcurio.scripts.collect", *args, f"--root={tmp_path / 'two'}")
    _, second = actions_of(tmp_path / "two")
    assert np.array_equal(first, second)  # same seed + checkpoint -> same actions
    # the curious policy does not act like the random one
    run("lerobot_advcurio.scripts.collect", "--domain=B", "--episodes=3", "--repo_id=local/b", "--seed=7",
        "--video=false", "--progress=false", f"--root={tmp_path / 'random'}")
    assert not np.allclose(actions_of(tmp_path / "random")[1][:, :4], first[:, :4])


def test_curious_needs_a_checkpoint(tmp_path):
    out = run("lerobot_advcurio.scripts.collect", "--domain=B", "--policy=curious", "--episodes=1",
              f"--root={tmp_path / 'x'}", check=False)
    assert out.returncode != 0 and "--policy=curious needs --policy_path" in out.stderr
    out = run("lerobot_advcurio.scripts.collect", "--domain=B", "--policy=curious", f"--policy_path={tmp_path}",
              "--episodes=1", f"--root={tmp_path / 'x'}", check=False)
    assert out.returncode != 0 and "is not a saved policy" in out.stderr
    assert not (tmp_path / "x").exists()


def test_lerobot_eval_runs_the_policy_in_the_sim(checkpoint, tmp_path):
    run("lerobot.scripts.lerobot_eval", f"--policy.path={checkpoint}", "--env.type=advcurio", "--env.domain=B",
        "--eval.n_episodes=2", "--eval.batch_size=1", "--policy.device=cpu", "--policy.cem_samples=8",
        "--policy.cem_elites=4", "--policy.cem_iterations=2", f"--output_dir={tmp_path / 'eval'}")
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    assert info["overall"]["pc_success"] == 0.0  # exploration env: no success criterion (documented)


def test_train_config_recipes_run_with_stock_lerobot_train(checkpoint, tmp_path):
    spec = CollectionSpec("B", "random", 3, (48, 64), False, 30, True, "local/b")
    env = BinArmEnv("B")
    collect(env, RandomPolicy(3), spec, tmp_path / "b", 2, progress=False)
    env.close()
    common = ["--steps=2", "--batch_size=2", "--save_freq=2", "--log_freq=1"]
    run("lerobot.scripts.lerobot_train", "--config_path=train_configs/pretrain_domain_a.json", "--policy.preset=tiny",
        "--dataset.repo_id=local/b", f"--dataset.root={tmp_path / 'b'}", f"--output_dir={tmp_path / 'pre'}", *common)
    run("lerobot.scripts.lerobot_train", "--config_path=train_configs/finetune_domain_b.json",
        f"--policy.path={checkpoint}", "--dataset.repo_id=local/b", f"--dataset.root={tmp_path / 'b'}",
        f"--output_dir={tmp_path / 'ft'}", *common)
    for out in ("pre", "ft"):
        assert (tmp_path / out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


def test_lerobot_rollout_records_episodes_on_the_sim_robot(checkpoint, tmp_path):
    root = tmp_path / "rollout"
    run("lerobot.scripts.lerobot_rollout", "--strategy.type=episodic", "--robot.type=advcurio_sim",
        "--robot.domain=B", f"--policy.path={checkpoint}", "--policy.device=cpu", "--policy.cem_samples=8",
        "--policy.cem_elites=2", "--policy.cem_iterations=1", "--fps=10", "--task=explore the bin",
        "--dataset.repo_id=local/rollout_sim", f"--dataset.root={root}", "--dataset.num_episodes=2",
        "--dataset.episode_time_s=2", "--dataset.reset_time_s=0", "--dataset.push_to_hub=false",
        "--return_to_initial_position=false", "--play_sounds=false")
    ds = LeRobotDataset("local/rollout_sim", root=root, video_backend="pyav")
    assert ds.num_episodes == 2 and ds.num_frames > 10
    assert tuple(ds.meta.features["observation.state"]["shape"]) == (5,)
    assert tuple(ds.meta.features["action"]["shape"]) == (5,)
    assert ds.meta.robot_type == "advcurio_sim"
    actions = np.asarray(ds.hf_dataset.with_format("numpy")["action"])
    assert np.all(np.isfinite(actions)) and np.abs(actions).max() <= 1.0 + 1e-6


def test_advcurio_evaluate_reports_metrics_against_copy_last_frame(checkpoint, tmp_path):
    spec = CollectionSpec("B", "random", 11, (48, 64), True, 30, True, "local/control")
    env = BinArmEnv("B")
    collect(env, RandomPolicy(11), spec, tmp_path / "control", 2, progress=False)
    env.close()
    out = tmp_path / "metrics.json"
    run("lerobot_advcurio.scripts.evaluate", f"--policy_path={checkpoint}", "--dataset.repo_id=local/control",
        f"--dataset.root={tmp_path / 'control'}", f"--output={out}", "--stride=3", "--progress=false")
    metrics = json.loads(out.read_text())
    # complete windows start at frames 1..19 of each 30-frame episode; every 3rd index: 6 per episode
    assert metrics["windows"] == 12
    assert len(metrics["per_step"]["model_l2"]) == metrics["horizon"] == 10
    for key in ("l2", "copy_last_frame_l2", "psnr", "ssim", "copy_last_frame_psnr", "copy_last_frame_ssim"):
        assert np.isfinite(metrics[key]), key
    assert 0 < metrics["ssim"] <= 1 and metrics["copy_last_frame_l2"] > 0
    # the baseline from the dataset's frames directly: frame t + 1 + k vs frame t of each window
    ds = LeRobotDataset("local/control", root=tmp_path / "control", video_backend="pyav")
    frames = np.stack([ds[i]["observation.images.top"].numpy() for i in range(len(ds))]).reshape(2, 30, 3, 48, 64)
    starts = [t for t in range(0, 30, 3) if 1 <= t <= 19]
    copy_l2 = [np.mean([((frames[e, t + 1 + k] - frames[e, t]) ** 2).mean() for e in (0, 1) for t in starts])
               for k in range(10)]
    assert metrics["per_step"]["copy_l2"] == pytest.approx(copy_l2, rel=1e-4)
    bad = run("lerobot_advcurio.scripts.evaluate", f"--policy_path={tmp_path}", check=False)
    assert bad.returncode == 2 and "is not a saved policy" in bad.stderr
