"""Curious collection in domain B and lerobot-eval with a tiny pretrained advcurio checkpoint."""

import json
import subprocess
import sys

import numpy as np
import pytest
from fixture_paths import ROOT, TINY_CHECKPOINT
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_advcurio.data.collect import CollectionSpec, collect
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.sim.env import BinArmEnv

CEM = ["--cem_samples=8", "--cem_iterations=2"]


def run(module, *args, check=True, timeout=600):
    out = subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )
    if check:
        assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out


@pytest.fixture(scope="module")
def committed_checkpoint(tmp_path_factory):
    """A copy of the committed tiny checkpoint (tests/fixtures): for tests that need any trained model."""
    import shutil

    return shutil.copytree(TINY_CHECKPOINT, tmp_path_factory.mktemp("c") / "ckpt")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A tiny advcurio model pretrained for a few steps on domain A with stock lerobot-train."""
    tmp = tmp_path_factory.mktemp("ckpt")
    spec = CollectionSpec("A", "random", 0, (48, 64), False, 30, True, "local/a")
    env = BinArmEnv("A")
    collect(env, RandomPolicy(0), spec, tmp / "a", 4, progress=False)
    env.close()
    run(
        "lerobot.scripts.lerobot_train",
        "--policy.type=advcurio",
        "--policy.preset=tiny",
        "--policy.device=cpu",
        "--dataset.repo_id=local/a",
        f"--dataset.root={tmp / 'a'}",
        "--steps=3",
        "--batch_size=2",
        "--policy.push_to_hub=false",
        f"--output_dir={tmp / 'train'}",
        "--trackio.enable=false",
        "--num_workers=0",
        "--save_freq=3",
    )
    return tmp / "train" / "checkpoints" / "last" / "pretrained_model"


def actions_of(root, repo_id="local/b"):
    ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    return ds, np.asarray(ds.hf_dataset.with_format("numpy")["action"])


@pytest.mark.slow
def test_curious_collection_writes_the_dataset_schema_and_is_reproducible(checkpoint, tmp_path):
    args = [
        "--domain=B",
        "--policy=curious",
        f"--policy_path={checkpoint}",
        "--episodes=3",
        "--repo_id=local/b",
        "--seed=7",
        "--video=false",
        "--progress=false",
        *CEM,
    ]
    run("lerobot_advcurio.cli.collect", *args, f"--root={tmp_path / 'one'}")
    ds, first = actions_of(tmp_path / "one")
    assert ds.num_episodes == 3 and ds.num_frames == 90
    assert ds.meta.robot_type == "advcurio_baxter_sim"
    assert {"observation.images.top", "observation.state", "action", "gripper_force", "grasped"} <= set(
        ds.meta.features
    )
    assert np.all(np.abs(first) <= 1.0 + 1e-6)
    # nothing a hub push uploads (the dataset folder) holds a local path, the checkpoint's included
    local = str(tmp_path.parent).encode()
    for f in (tmp_path / "one").rglob("*"):
        assert not f.is_file() or local not in f.read_bytes(), f
    spec = json.loads((tmp_path / "one" / "meta" / "advcurio_collection.json").read_text())["spec"]
    assert spec["policy"].startswith("curious:sha256:")
    run("lerobot_advcurio.cli.collect", *args, f"--root={tmp_path / 'two'}")
    _, second = actions_of(tmp_path / "two")
    assert np.array_equal(first, second)  # same seed + checkpoint -> same actions
    # the curious policy does not act like the random one
    run(
        "lerobot_advcurio.cli.collect",
        "--domain=B",
        "--episodes=3",
        "--repo_id=local/b",
        "--seed=7",
        "--video=false",
        "--progress=false",
        f"--root={tmp_path / 'random'}",
    )
    assert not np.allclose(actions_of(tmp_path / "random")[1][:, :4], first[:, :4])


@pytest.mark.slow
def test_curious_needs_a_checkpoint(tmp_path):
    out = run(
        "lerobot_advcurio.cli.collect",
        "--domain=B",
        "--policy=curious",
        "--episodes=1",
        f"--root={tmp_path / 'x'}",
        check=False,
    )
    assert out.returncode != 0 and "--policy=curious needs --policy_path" in out.stderr
    out = run(
        "lerobot_advcurio.cli.collect",
        "--domain=B",
        "--policy=curious",
        f"--policy_path={tmp_path}",
        "--episodes=1",
        f"--root={tmp_path / 'x'}",
        check=False,
    )
    assert out.returncode != 0 and "is not a saved policy" in out.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_lerobot_eval_runs_the_policy_in_the_sim(checkpoint, tmp_path):
    run(
        "lerobot.scripts.lerobot_eval",
        f"--policy.path={checkpoint}",
        "--env.type=advcurio",
        "--env.domain=B",
        "--eval.n_episodes=2",
        "--eval.batch_size=1",
        "--policy.device=cpu",
        "--policy.cem_samples=8",
        "--policy.cem_elites=4",
        "--policy.cem_iterations=2",
        f"--output_dir={tmp_path / 'eval'}",
    )
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    assert info["overall"]["pc_success"] == 0.0  # exploration env: no success criterion (documented)


@pytest.mark.slow
def test_train_config_recipes_run_with_stock_lerobot_train(checkpoint, tmp_path):
    spec = CollectionSpec("B", "random", 3, (48, 64), False, 30, True, "local/b")
    env = BinArmEnv("B")
    collect(env, RandomPolicy(3), spec, tmp_path / "b", 2, progress=False)
    env.close()
    common = ["--steps=2", "--batch_size=2", "--save_freq=2", "--log_freq=1"]
    run(
        "lerobot.scripts.lerobot_train",
        "--config_path=train_configs/pretrain_domain_a.json",
        "--policy.preset=tiny",
        "--dataset.repo_id=local/b",
        f"--dataset.root={tmp_path / 'b'}",
        f"--output_dir={tmp_path / 'pre'}",
        *common,
    )
    run(
        "lerobot.scripts.lerobot_train",
        "--config_path=train_configs/finetune_domain_b.json",
        f"--policy.path={checkpoint}",
        "--dataset.repo_id=local/b",
        f"--dataset.root={tmp_path / 'b'}",
        f"--output_dir={tmp_path / 'ft'}",
        *common,
    )
    for out in ("pre", "ft"):
        assert (tmp_path / out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


SIM_ROBOTS = {
    "advcurio_sim": ["--robot.type=advcurio_sim", "--robot.domain=B"],
    # LeRobot 0.7's own sim robot, driving the env through its sim_settings()
    "lerobot_sim": ["--robot.type=sim", "--robot.env.type=advcurio", "--robot.env.domain=B"],
}


def _rollout_args(checkpoint, root, robot: str = "advcurio_sim") -> list[str]:
    """lerobot-rollout on the sim robot with a small CEM budget (episodes and inference added by the caller)."""
    return [
        "lerobot.scripts.lerobot_rollout",
        "--strategy.type=episodic",
        *SIM_ROBOTS[robot],
        f"--policy.path={checkpoint}",
        "--policy.device=cpu",
        "--policy.cem_samples=8",
        "--policy.cem_elites=2",
        "--policy.cem_iterations=1",
        "--fps=10",
        "--dataset.fps=10",
        "--task=explore the bin",
        "--dataset.repo_id=local/rollout_sim",
        f"--dataset.root={root}",
        "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false",
        "--return_to_initial_position=false",
        "--play_sounds=false",
    ]


@pytest.mark.slow
@pytest.mark.parametrize("robot", list(SIM_ROBOTS))
def test_lerobot_rollout_records_episodes_on_the_sim_robot(checkpoint, tmp_path, robot):
    """Either sim robot records the same dataset schema: names, robot type, actions in bounds."""
    root = tmp_path / "rollout"
    out = run(*_rollout_args(checkpoint, root, robot), "--dataset.num_episodes=2", "--dataset.episode_time_s=2")
    printed = out.stdout + out.stderr
    # the stock tool is quiet too: the plugin sets FFmpeg's level when LeRobot imports it
    assert "moov atom" not in printed
    if robot == "advcurio_sim":  # the README's flags leave no return-to-initial-position complaint
        assert "return to initial position" not in printed.lower()
    else:  # LeRobot's sim robot takes only delta actions: between episodes it cannot go back (docs/cli.md)
        assert "could not return to initial position" in printed.lower()
    ds = LeRobotDataset("local/rollout_sim", root=root, video_backend="pyav")
    # the README's form: the dataset's fps is --dataset.fps (without it: 30); 2 s at 10 fps is at
    # most ~20 frames per episode, fewer when replans make steps late (episodes are wall-clock timed)
    assert ds.fps == 10 and ds.num_episodes == 2
    lengths = np.asarray(ds.meta.episodes["length"])
    assert np.all(lengths >= 1) and np.all(lengths <= 21), lengths
    assert tuple(ds.meta.features["observation.state"]["shape"]) == (5,)
    assert tuple(ds.meta.features["action"]["shape"]) == (5,)
    assert ds.meta.robot_type == "advcurio_baxter_sim"  # the domain's robot, as in collected datasets
    from lerobot_advcurio.data.collect import dataset_features

    collected = dataset_features((48, 64), True)
    for key in ("observation.state", "action"):  # one naming scheme: trains like a collected dataset
        assert ds.meta.features[key]["names"] == collected[key]["names"]
    actions = np.asarray(ds.hf_dataset.with_format("numpy")["action"])
    assert np.all(np.isfinite(actions)) and np.abs(actions).max() <= 1.0 + 1e-6


def _replay(monkeypatch, root, episode, seed):
    """Run stock lerobot-replay in this process; return the robot states it passed through."""
    from lerobot.scripts import lerobot_replay

    from lerobot_advcurio.integrations.lerobot_robot import AdvCurioSimRobot

    seen, observe = [], AdvCurioSimRobot.get_observation

    def recording(self):
        obs = observe(self)
        seen.append([obs[k] for k in ("ee_x.pos", "ee_y.pos", "ee_z.pos", "yaw.pos", "gripper_aperture.pos")])
        return obs

    monkeypatch.setattr(AdvCurioSimRobot, "get_observation", recording)
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "lerobot-replay",
            "--robot.type=advcurio_sim",
            "--robot.domain=B",
            f"--robot.seed={seed}",
            "--robot.episode_length=6",
            "--dataset.repo_id=local/replay",
            f"--dataset.root={root}",
            f"--dataset.episode={episode}",
            "--play_sounds=false",
        ],
    )
    lerobot_replay.replay()
    return np.asarray(seen, dtype=np.float32)


@pytest.mark.slow
def test_lerobot_replay_replays_a_collected_episode_on_the_sim_robot(tmp_path, monkeypatch):
    # collected datasets and the sim robot share feature names, so stock lerobot-replay sends the
    # recorded actions as they are; the episode's seed rebuilds its scene: the replay passes through
    # the recorded states (old datasets with the plain names dx ... grip replay the same)
    spec = CollectionSpec("B", "random", 5, (48, 64), False, 6, True, "local/replay")
    env = BinArmEnv("B", episode_length=6)
    collect(env, RandomPolicy(5), spec, tmp_path / "b", 2, progress=False)
    env.close()
    ds = LeRobotDataset("local/replay", root=tmp_path / "b")
    assert ds.meta.features["action"]["names"] == ["dx.vel", "dy.vel", "dz.vel", "dyaw.vel", "grip.vel"]
    frames = ds.hf_dataset.with_format("numpy")
    recorded = np.asarray(frames["observation.state"])[np.asarray(frames["episode_index"]) == 1]
    states = _replay(monkeypatch, tmp_path / "b", episode=1, seed=6)
    assert states.shape == (6, 5)
    np.testing.assert_allclose(states, recorded, atol=1e-5)

    info_file = tmp_path / "b" / "meta" / "info.json"
    info = json.loads(info_file.read_text())
    info["features"]["action"]["names"] = ["dx", "dy", "dz", "dyaw", "grip"]  # the older scheme
    info_file.write_text(json.dumps(info))
    np.testing.assert_allclose(_replay(monkeypatch, tmp_path / "b", episode=1, seed=6), recorded, atol=1e-5)


@pytest.mark.slow
def test_advcurio_evaluate_reports_metrics_against_copy_last_frame(checkpoint, tmp_path):
    spec = CollectionSpec("B", "random", 11, (48, 64), True, 30, True, "local/control")
    env = BinArmEnv("B")
    collect(env, RandomPolicy(11), spec, tmp_path / "control", 2, progress=False)
    env.close()
    out = tmp_path / "metrics.json"
    run(
        "lerobot_advcurio.cli.evaluate",
        f"--policy_path={checkpoint}",
        "--dataset.repo_id=local/control",
        f"--dataset.root={tmp_path / 'control'}",
        f"--output={out}",
        "--stride=3",
        "--progress=false",
    )
    metrics = json.loads(out.read_text())
    # complete windows start at frames 1..19 of each 30-frame episode; every 3rd index: 6 per episode
    assert metrics["windows"] == 12
    assert len(metrics["per_step"]["model_l2"]) == metrics["horizon"] == 10
    for key in ("l2", "copy_last_frame_l2", "psnr", "ssim", "copy_last_frame_psnr", "copy_last_frame_ssim"):
        assert np.isfinite(metrics[key]), key
    assert 0 < metrics["ssim"] <= 1 and metrics["copy_last_frame_l2"] > 0
    assert 0.0 <= metrics["d_auc"] <= 1.0
    # the baseline from the dataset's frames directly: frame t + 1 + k vs frame t of each window
    ds = LeRobotDataset("local/control", root=tmp_path / "control", video_backend="pyav")
    frames = np.stack([ds[i]["observation.images.top"].numpy() for i in range(len(ds))]).reshape(2, 30, 3, 48, 64)
    starts = [t for t in range(0, 30, 3) if 1 <= t <= 19]
    copy_l2 = [
        np.mean([((frames[e, t + 1 + k] - frames[e, t]) ** 2).mean() for e in (0, 1) for t in starts])
        for k in range(10)
    ]
    assert metrics["per_step"]["copy_l2"] == pytest.approx(copy_l2, rel=1e-4)
    bad = run("lerobot_advcurio.cli.evaluate", f"--policy_path={tmp_path}", check=False)
    assert bad.returncode == 2 and "is not a saved policy" in bad.stderr


def test_oracle_true_errors_are_a_direct_execution_of_the_same_candidates(committed_checkpoint, tmp_path):
    """The oracle's restored-state rollouts give exactly the frames of a fresh run of the same actions."""
    import torch

    from lerobot_advcurio.experiments.transfer.oracle import oracle_check
    from lerobot_advcurio.policy.runner import load_policy

    policy, pre, post = load_policy(committed_checkpoint)
    policy.config.cem_samples, policy.config.cem_elites, policy.config.cem_iterations = 8, 2, 1
    result = oracle_check(policy, pre, post, replans=2, candidates=4, seed=123, keep_frames=True, progress=False)
    assert result["rho"]["n"] <= 2 and len(result["records"]) == 2
    rec = result["records"][1]
    assert len(rec["true_l2"]) == 4 and len(rec["executed_actions"]) == 6  # 4 spread + the plan + a random one
    env = BinArmEnv("B", episode_length=60)
    for k in (0, 3, 5):
        env.reset(seed=rec["seed"])
        for a in rec["prefix_actions"]:
            env.step(np.asarray(a, dtype=np.float32))
        frames = [env.step(np.asarray(a, dtype=np.float32))[0]["pixels"]["top"] for a in rec["executed_actions"][k]]
        direct = torch.from_numpy(np.stack(frames)).permute(0, 3, 1, 2).float() / 255
        assert torch.equal(direct, rec["true_frames"][k])
    env.close()
    # the scores are D's logits of the executed candidates, sorted (spread over the ranking)
    assert rec["scores"] == sorted(rec["scores"])


@pytest.mark.slow
def test_evaluate_oracle_mode_writes_json(checkpoint, tmp_path):
    out = tmp_path / "oracle.json"
    run(
        "lerobot_advcurio.cli.evaluate",
        "--mode=oracle",
        f"--policy_path={checkpoint}",
        "--replans=2",
        "--candidates=3",
        "--cem_samples=6",
        "--cem_iterations=1",
        f"--output={out}",
        "--progress=false",
    )
    result = json.loads(out.read_text())
    for key in ("rho", "plan_l2", "random_candidate_l2", "plan_minus_random_l2", "tie_rate"):
        assert {"mean", "se", "ci95", "n"} <= set(result[key]), key
    assert all(np.isfinite(r["true_l2"]).all() for r in result["records"])
    bad = run("lerobot_advcurio.cli.evaluate", "--mode=oracles", f"--policy_path={checkpoint}", check=False)
    assert bad.returncode == 2 and "valid modes are prediction, oracle" in bad.stderr


def test_pinned_stats_can_be_refreshed_as_the_readme_shows(committed_checkpoint, tmp_path):
    """README: rebuild the processors and the policy's stats from another dataset and save them."""
    import shutil

    import torch
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy
    from lerobot_advcurio.policy.processor_advcurio import make_advcurio_pre_post_processors

    spec = CollectionSpec("B", "random", 21, (48, 64), False, 30, True, "local/fresh")
    env = BinArmEnv("B")
    collect(env, RandomPolicy(21), spec, tmp_path / "fresh", 2, progress=False)
    env.close()
    ckpt = tmp_path / "ckpt"
    shutil.copytree(committed_checkpoint, ckpt)
    policy = AdvCurioPolicy.from_pretrained(ckpt)
    stats = LeRobotDataset("local/fresh", root=tmp_path / "fresh", video_backend="pyav").meta.stats
    policy.pin_stats(stats)
    policy.save_pretrained(ckpt)
    for p in make_advcurio_pre_post_processors(policy.config, stats):
        p.save_pretrained(ckpt)
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
    pinned = next(st for st in pre.steps if type(st).__name__ == "PinnedNormalizerStep")
    want = torch.as_tensor(stats["observation.state"]["mean"]).float()
    assert torch.allclose(pinned._tensor_stats["observation.state"]["mean"].float(), want)
    assert torch.allclose(AdvCurioPolicy.from_pretrained(ckpt).stats_state_mean, want)


ONLINE = [
    "--domain=B",
    "--policy=curious",
    "--episodes=4",
    "--episode_length=14",
    "--repo_id=local/online",
    "--seed=3",
    "--video=false",
    "--progress=false",
    "--online_update_every=2",
    "--online_update_steps=2",
    "--online_batch_size=2",
    "--cem_samples=8",
    "--cem_iterations=1",
]


@pytest.mark.slow
def test_online_refit_updates_m_and_d_and_resumes_after_sigkill_to_the_same_result(checkpoint, tmp_path):
    import os
    import signal
    import time

    from safetensors.torch import load_file

    args = [*ONLINE, f"--policy_path={checkpoint}"]
    run("lerobot_advcurio.cli.collect", *args, f"--root={tmp_path / 'whole'}")
    refits = tmp_path / "whole.refits"
    assert sorted(p.name for p in refits.glob("refit_*")) == ["refit_000002", "refit_000004"]
    pretrained = load_file(checkpoint / "model.safetensors")
    refit = load_file(refits / "refit_000004" / "model.safetensors")
    for prefix in ("predictor.", "discriminator."):  # both M and D were trained
        assert any(not torch_equal(refit[k], pretrained[k]) for k in refit if k.startswith(prefix)), prefix
    recorded = json.loads((tmp_path / "whole" / "meta" / "advcurio_collection.json").read_text())["spec"]
    assert recorded["online_update_every"] == 2 and recorded["online_update_steps"] == 2
    # a refit checkpoint is a policy LeRobot can load (the pinned processors included)
    from lerobot_advcurio.policy.runner import load_policy

    load_policy(refits / "refit_000002")

    # killed after the first refit, then resumed: the same episodes and the same refits
    cut = tmp_path / "cut"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lerobot_advcurio.cli.collect", *args, f"--root={cut}"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    first = tmp_path / "cut.refits" / "refit_000002" / "model.safetensors"
    deadline = time.time() + 300
    while not first.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert first.exists() and not (cut / "meta" / "info.json").exists(), "the kill came too late to test resume"
    run("lerobot_advcurio.cli.collect", *args, f"--root={cut}", "--resume=true")
    _, whole_actions = actions_of(tmp_path / "whole", "local/online")
    _, cut_actions = actions_of(cut, "local/online")
    assert np.array_equal(whole_actions, cut_actions)
    for name in ("refit_000002", "refit_000004"):
        a = load_file(refits / name / "model.safetensors")
        b = load_file(tmp_path / "cut.refits" / name / "model.safetensors")
        assert all(torch_equal(a[k], b[k]) for k in a), name


def torch_equal(a, b) -> bool:
    import torch

    return bool(torch.equal(a, b))


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--policy=random", "--online_update_every=2"], "needs --policy=curious"),
        (["--policy=curious", "--online_update_every=0"], "--online_update_every must be >= 1"),
    ],
)
@pytest.mark.slow
def test_online_refit_bad_input_is_one_line(flags, message, tmp_path):
    out = run(
        "lerobot_advcurio.cli.collect",
        "--domain=B",
        "--episodes=1",
        *flags,
        f"--root={tmp_path / 'x'}",
        check=False,
    )
    assert out.returncode == 2 and message in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_online_refit_mixes_in_the_pretraining_data(checkpoint, tmp_path):
    """--online_pretrain_share draws that share of each refit batch from the checkpoint's training data."""
    args = [a for a in ONLINE if not a.startswith("--episodes")] + [
        "--episodes=2",
        "--online_pretrain_share=0.5",
        f"--policy_path={checkpoint}",
    ]
    run("lerobot_advcurio.cli.collect", *args, f"--root={tmp_path / 'mixed'}")
    refit = json.loads((tmp_path / "mixed.refits" / "refit_000002" / "refit.json").read_text())
    assert refit["pretrain_windows_per_batch"] == 1 and refit["batch_size"] == 2
    spec = json.loads((tmp_path / "mixed" / "meta" / "advcurio_collection.json").read_text())["spec"]
    assert spec["online_pretrain_share"] == 0.5
    bad = run(
        "lerobot_advcurio.cli.collect",
        *args[:-2],
        "--online_pretrain_share=1.5",
        f"--policy_path={checkpoint}",
        f"--root={tmp_path / 'bad'}",
        check=False,
    )
    assert bad.returncode == 2 and "--online_pretrain_share must be in [0, 1)" in bad.stderr


@pytest.mark.slow
def test_lerobot_rollout_plans_in_the_background_with_rtc(checkpoint, tmp_path):
    """``--inference.type=rtc``: LeRobot's engine plans in a background thread while the sim robot
    executes; the episode records frames and actions that stay in the data's range."""
    root = tmp_path / "rollout_rtc"
    run(
        *_rollout_args(checkpoint, root),
        "--inference.type=rtc",
        "--dataset.num_episodes=1",
        "--dataset.episode_time_s=6",
    )
    ds = LeRobotDataset("local/rollout_sim", root=root, video_backend="pyav")
    assert ds.num_episodes == 1 and 1 <= ds.meta.episodes["length"][0] <= 61
    actions = np.asarray(ds.hf_dataset.with_format("numpy")["action"])
    assert np.all(np.isfinite(actions)) and np.abs(actions).max() <= 1.0 + 1e-6
    assert np.abs(actions).max() > 0  # planned chunks arrived (not only the idle zeros)
