"""Curiosity on a robot that is not the sim: ``advcurio-collect --env.type=...`` from a LeRobot env,
training with declared semantics, curious collection and an RTC rollout, on the joint-space test arm
(``tests/jointarm.py``: EE position late in the state, absolute actions, gripper [0, 1] with 0 =
closed, two 84 x 84 cameras)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jointarm
import numpy as np
import pytest
import torch
from fixture_paths import ROOT, TINY_CHECKPOINT
from lerobot.datasets.lerobot_dataset import LeRobotDataset

TINY = TINY_CHECKPOINT
ENV = "--env.type=advcurio_jointarm"


def collect(argv, capsys):
    """advcurio-collect in this process (the test env is registered here): (exit code, stdout, stderr)."""
    from lerobot_advcurio.cli.collect import main

    code = 0
    try:
        main(["--progress=false", *argv])
    except SystemExit as e:
        code = e.code
    out = capsys.readouterr()
    return code, out.out, out.err.strip()


def test_the_env_s_spaces_become_the_dataset_s_features():
    from lerobot_advcurio.data.env_collect import env_features, make_vector_env

    cfg = jointarm.JointArmEnvConfig()
    vec = make_vector_env(cfg)
    try:
        features = env_features(cfg, vec, video=True)
    finally:
        vec.close()
    assert {k: tuple(v["shape"]) for k, v in features.items()} == {
        "observation.images.front": (84, 84, 3),
        "observation.images.side": (84, 84, 3),
        "observation.state": (12,),
        "action": (5,),
    }
    assert features["observation.state"]["names"] == jointarm.STATE_NAMES  # declared by the env config
    assert features["action"]["names"] == jointarm.ACTION_NAMES


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--domain=B"], "--domain is a sim setting"),
        (["--image_size=96,128"], "--image_size is a sim setting"),
        (["--policy=scripted"], "--policy=random or curious"),
        (["--policy=curious"], "needs --policy_path"),
        (
            ["--policy=curious", f"--policy_path={TINY}"],
            "the checkpoint reads camera observation.images.top, the env gives observation.images.front, "
            "observation.images.side",
        ),
    ],
)
def test_env_mistakes_are_one_line_errors_and_nothing_is_written(tmp_path, capsys, flags, message):
    root = tmp_path / "ds"
    code, _, err = collect([ENV, "--episodes=1", f"--root={root}", *flags], capsys)
    assert code == 2 and err.count("\n") == 0 and message in err, err
    assert not root.exists() and not list(tmp_path.glob("ds*"))


def test_a_random_env_collection_resumes_and_refuses_other_settings(tmp_path, capsys):
    root = tmp_path / "ds"
    base = [ENV, "--env.episode_length=6", "--episode_length=6", "--repo_id=local/jointarm", f"--root={root}"]
    code, out, err = collect([*base, "--episodes=2", "--seed=3"], capsys)
    assert code == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["episodes"] == 2 and summary["actions_outside_bounds"] == 0
    assert summary["actions_at_bounds"] == 0  # uniform draws never land exactly on a bound
    ds = LeRobotDataset("local/jointarm", root=root, video_backend="pyav")
    assert ds.num_episodes == 2 and ds.meta.robot_type == "advcurio_jointarm"
    first = np.asarray(ds.hf_dataset.with_format("numpy")["action"])
    assert np.all(first >= jointarm.ACTION_LOW) and np.all(first <= jointarm.ACTION_HIGH)
    code, out, err = collect([*base, "--episodes=3", "--seed=3", "--resume=true"], capsys)
    assert code == 0 and json.loads(out.strip().splitlines()[-1])["new_episodes"] == 1, err
    again = LeRobotDataset("local/jointarm", root=root, video_backend="pyav")
    assert np.array_equal(np.asarray(again.hf_dataset.with_format("numpy")["action"])[: len(first)], first)
    code, _, err = collect([*base, "--episodes=4", "--seed=4", "--resume=true"], capsys)
    assert code == 2 and "other settings" in err and "seed" in err


def test_an_env_collection_records_the_task_given_and_its_card_says_so(tmp_path, capsys):
    root = tmp_path / "ds"
    base = [ENV, "--env.episode_length=4", "--episode_length=4", "--repo_id=local/jointarm_task", f"--root={root}"]
    code, _, err = collect([*base, "--episodes=1", "--task=reach the red block"], capsys)
    assert code == 0, err
    ds = LeRobotDataset("local/jointarm_task", root=root, video_backend="pyav")
    assert list(ds.meta.tasks.index) == ["reach the red block"]
    card = (root / "README.md").read_text()
    assert (
        "`reach the red block`" in card
        and "- advcurio_jointarm\n" in card
        and "LeRobot env `advcurio_jointarm`" in card
    )
    assert "commanded actions outside them" in card and "exactly on them" in card and str(tmp_path) not in card
    # another task is another collection: a resume with it is refused
    code, _, err = collect([*base, "--episodes=2", "--task=push it", "--resume=true"], capsys)
    assert code == 2 and "task" in err


def _train(data_root: Path, out: Path) -> Path:
    from lerobot_advcurio.policy.training import train

    train(
        [
            "--policy.type=advcurio",
            "--policy.preset=tiny",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--policy.image_key=observation.images.front",
            "--policy.image_size=[48,48]",  # the 84 x 84 frames resized: replans fast enough for RTC on busy cores
            *jointarm.SEMANTICS_FLAGS,
            "--dataset.repo_id=local/jointarm_random",
            f"--dataset.root={data_root}",
            "--dataset.video_backend=pyav",
            "--steps=20",
            "--batch_size=4",
            "--save_freq=20",
            "--num_workers=0",
            "--trackio.enable=false",
            "--seed=0",
            f"--output_dir={out}",
        ],
        progress=False,
    )
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="module")
def jointarm_checkpoint(tmp_path_factory):
    """Random data from the test env, then a tiny policy trained on it with the declared semantics."""
    from lerobot_advcurio.cli.collect import main

    tmp = tmp_path_factory.mktemp("jointarm")
    data = tmp / "random"
    main(
        [
            "--progress=false",
            ENV,
            "--env.episode_length=12",
            "--episode_length=12",
            "--episodes=4",
            "--repo_id=local/jointarm_random",
            f"--root={data}",
        ]
    )
    return _train(data, tmp / "train"), tmp


@pytest.mark.slow
def test_the_policy_trained_on_the_env_declares_its_semantics(jointarm_checkpoint):
    checkpoint, _ = jointarm_checkpoint
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["action_mode"] == "absolute" and config["position_features"] == jointarm.JOINTS
    assert config["gripper_index"] == 4 and config["gripper_range"] == [1, 0]
    assert config["image_key"] == "observation.images.front" and config["image_size"] == [48, 48]


@pytest.mark.slow
def test_planned_targets_clip_only_the_declared_joints(jointarm_checkpoint):
    """The planner's feasibility step bounds the four joint targets to the workspace and leaves
    the gripper and every other dim as sampled (nothing in joint space is treated as a position)."""
    from lerobot_advcurio.policy.runner import load_policy

    checkpoint, _ = jointarm_checkpoint
    policy, _, _ = load_policy(checkpoint)
    state = torch.zeros(1, 12)
    feasible = policy.feasible_candidates(state, None)
    assert feasible is not None
    samples = torch.linspace(-3, 3, 2 * 3 * 5).reshape(2, 3, 5)  # far outside [-1, 1]: must be clipped
    out = feasible(samples, torch.zeros(2, dtype=torch.long))
    (raw,) = policy.to_robot_units(actions=out.reshape(-1, 5))
    (given,) = policy.to_robot_units(actions=samples.reshape(-1, 5))
    assert torch.all(raw[:, :4] >= -jointarm.JOINT_LIMIT - 1e-5) and torch.all(
        raw[:, :4] <= jointarm.JOINT_LIMIT + 1e-5
    )
    assert torch.allclose(raw[:, :4], given[:, :4].clamp(-jointarm.JOINT_LIMIT, jointarm.JOINT_LIMIT), atol=1e-5)
    assert torch.allclose(out[..., 4], samples[..., 4])  # the gripper is not a position


@pytest.mark.slow
def test_curious_collection_from_the_env_stays_in_the_action_bounds(jointarm_checkpoint, capsys):
    checkpoint, tmp = jointarm_checkpoint
    root = tmp / "curious"
    code, out, err = collect(
        [
            ENV,
            "--env.episode_length=8",
            "--episode_length=8",
            "--policy=curious",
            f"--policy_path={checkpoint}",
            "--cem_samples=8",
            "--cem_iterations=1",
            "--episodes=2",
            "--repo_id=local/jointarm_curious",
            f"--root={root}",
        ],
        capsys,
    )
    assert code == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["episodes"] == 2 and summary["actions_outside_bounds"] == 0
    assert 0 <= summary["actions_at_bounds"] <= 16  # planned commands clipped onto an edge: counted
    actions = np.asarray(LeRobotDataset("local/jointarm_curious", root=root).hf_dataset.with_format("numpy")["action"])
    assert np.all(actions >= jointarm.ACTION_LOW - 1e-5) and np.all(actions <= jointarm.ACTION_HIGH + 1e-5)
    assert actions[:, :4].std() > 0  # it planned motions, not a constant


LAUNCH = (
    "import sys; sys.path.insert(0, 'tests'); import jointarm; "
    "from lerobot.scripts.lerobot_rollout import main; sys.argv[0] = 'lerobot-rollout'; main()"
)


@pytest.mark.slow
def test_rtc_rollout_on_the_joint_arm_robot_stays_in_bounds(jointarm_checkpoint):
    checkpoint, tmp = jointarm_checkpoint
    root = tmp / "rollout"
    args = [
        "--strategy.type=episodic",
        "--robot.type=advcurio_jointarm",
        f"--policy.path={checkpoint}",
        "--policy.device=cpu",
        "--policy.cem_samples=8",
        "--policy.cem_elites=2",
        "--policy.cem_iterations=1",
        "--inference.type=rtc",
        "--fps=10",
        "--dataset.fps=10",
        "--task=move the arm around",
        "--dataset.repo_id=local/rollout_jointarm",
        f"--dataset.root={root}",
        "--dataset.reset_time_s=0",
        "--dataset.num_episodes=1",
        "--dataset.episode_time_s=8",  # RTC needs a replan shorter than a chunk; on loaded cores 4 s gave no frame
        "--dataset.push_to_hub=false",
        "--return_to_initial_position=false",
        "--play_sounds=false",
    ]
    out = subprocess.run([sys.executable, "-c", LAUNCH, *args], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    ds = LeRobotDataset("local/rollout_jointarm", root=root, video_backend="pyav")
    assert ds.num_episodes == 1 and ds.meta.episodes["length"][0] >= 1
    actions = np.asarray(ds.hf_dataset.with_format("numpy")["action"])
    assert actions.shape[1] == 5 and np.all(np.isfinite(actions))
    assert np.all(actions >= jointarm.ACTION_LOW - 1e-5) and np.all(actions <= jointarm.ACTION_HIGH + 1e-5)
