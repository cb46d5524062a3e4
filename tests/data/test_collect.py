"""advcurio-collect end to end: LeRobotDataset output, determinism, crash + resume, bad input."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from fixture_paths import ROOT, TINY_CHECKPOINT
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def collect(*args, check=True, timeout=300):
    cmd = [sys.executable, "-m", "lerobot_advcurio.cli.collect", "--progress=false", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    if check:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


def load(root, repo_id="local/test", **kw):
    return LeRobotDataset(repo_id, root=root, video_backend="pyav", **kw)


def episode_columns(ds):
    table = ds.hf_dataset.with_format("numpy")
    return {k: np.asarray(table[k]) for k in ("action", "observation.state", "episode_index", "frame_index")}


@pytest.fixture(scope="module")
def b_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("b") / "ds"
    out = collect("--domain=B", "--policy=random", "--episodes=3", "--repo_id=local/test", f"--root={root}", "--seed=5")
    (root.parent / "stderr.txt").write_text(out.stderr)
    return root


@pytest.mark.slow
def test_collection_prints_no_ffmpeg_chatter(b_dataset):
    """FFmpeg printed "Starting second pass: moving the moov atom..." for every video LeRobot wrote
    (83 lines in a quick experiment): LeRobot restores FFmpeg's own terminal log after each one."""
    err = (b_dataset.parent / "stderr.txt").read_text()
    assert "moov atom" not in err and "[mp4 @" not in err


@pytest.mark.slow
def test_collect_b_random_loads_in_lerobot(b_dataset):
    ds = load(b_dataset)
    assert ds.num_episodes == 3 and ds.num_frames == 90 and ds.fps == 10
    assert ds.meta.robot_type == "advcurio_baxter_sim"
    feats = ds.meta.features
    assert feats["observation.images.top"]["dtype"] == "video"
    assert tuple(feats["observation.images.top"]["shape"]) == (48, 64, 3)
    for key, shape in [("observation.state", (5,)), ("action", (5,)), ("gripper_force", (1,)), ("grasped", (1,))]:
        assert tuple(feats[key]["shape"]) == shape, key
    item = ds[0]
    assert item["observation.images.top"].shape == (3, 48, 64)
    assert float(item["observation.images.top"].min()) >= 0.0 and float(item["observation.images.top"].max()) <= 1.0
    assert item["task"] == "explore the bin with the baxter-like arm"
    cols = episode_columns(ds)
    assert np.all(np.abs(cols["action"]) <= 1.0 + 1e-6)
    assert set(np.unique(cols["action"][:, 4])) <= {-1.0, 1.0}  # effective autograsp command
    assert np.bincount(cols["episode_index"]).tolist() == [30, 30, 30]


@pytest.mark.slow
def test_context_and_future_frames_load_with_delta_timestamps(b_dataset):
    fps = 10
    delta = {
        "observation.images.top": [i / fps for i in range(-1, 11)],
        "observation.state": [i / fps for i in range(-1, 11)],
        "action": [i / fps for i in range(-1, 10)],
    }
    ds = load(b_dataset, delta_timestamps=delta)
    item = ds[35]  # episode 1, frame 5: enough room before and after
    assert item["observation.images.top"].shape == (12, 3, 48, 64)
    assert item["action"].shape == (11, 5)
    assert not item["observation.images.top_is_pad"].any()
    last = ds[89]  # last frame of the last episode: the future is padded
    assert last["observation.images.top_is_pad"][-1]


@pytest.mark.slow
def test_same_seed_gives_identical_actions_and_states(b_dataset, tmp_path):
    again = tmp_path / "again"
    collect("--domain=B", "--episodes=3", "--repo_id=local/test", f"--root={again}", "--seed=5", "--video=false")
    a, b = episode_columns(load(b_dataset)), episode_columns(load(again))
    assert np.array_equal(a["action"], b["action"]) and np.array_equal(a["observation.state"], b["observation.state"])
    other = tmp_path / "other"
    collect("--domain=B", "--episodes=1", "--repo_id=local/test", f"--root={other}", "--seed=6", "--video=false")
    assert not np.array_equal(episode_columns(load(other))["action"], a["action"][:30])
    # PNG image features round-trip exactly the frames the video stores approximately
    img = load(again)[0]["observation.images.top"]
    vid = load(b_dataset)[0]["observation.images.top"]
    assert load(again).meta.features["observation.images.top"]["dtype"] == "image"
    assert float((img - vid).abs().mean()) < 0.05


@pytest.mark.slow
def test_sigkill_then_resume_holds_exactly_the_requested_episodes(tmp_path):
    root = tmp_path / "killed"
    staging = tmp_path / "killed.partial"
    args = ["--domain=A", "--episodes=8", "--repo_id=local/test", f"--root={root}", "--seed=3", "--video=false"]
    cmd = [sys.executable, "-m", "lerobot_advcurio.cli.collect", "--progress=false", *args]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(staging.glob("ep_*.npz"))) < 3:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    staged = len(list(staging.glob("ep_*.npz")))
    assert 3 <= staged < 8, staged
    assert not (root / "meta" / "info.json").exists()  # no half-written dataset in place

    refused = collect(*args, check=False)  # without --resume: refuse, keep the staged work
    assert refused.returncode != 0 and "--resume=true" in refused.stderr
    collect(*args, "--resume=true")
    assert not staging.exists()
    ds = load(root)
    assert ds.num_episodes == 8 and ds.num_frames == 8 * 30
    cols = episode_columns(ds)
    assert np.bincount(cols["episode_index"]).tolist() == [30] * 8
    assert all(np.array_equal(cols["frame_index"][cols["episode_index"] == e], np.arange(30)) for e in range(8))

    fresh = tmp_path / "fresh"
    collect(*args[:3], f"--root={fresh}", *args[4:])
    assert np.array_equal(episode_columns(load(fresh))["action"], cols["action"])

    # extending a finished dataset appends the next episodes, identical to collecting them at once
    collect(*[a if not a.startswith("--episodes") else "--episodes=10" for a in args], "--resume=true")
    ext = episode_columns(load(root))
    assert np.bincount(ext["episode_index"]).tolist() == [30] * 10
    longer = tmp_path / "longer"
    collect("--domain=A", "--episodes=10", "--repo_id=local/test", f"--root={longer}", "--seed=3", "--video=false")
    assert np.array_equal(episode_columns(load(longer))["action"], ext["action"])


@pytest.mark.parametrize(
    "flags,message",
    [
        (["--domain=C"], "unknown domain 'C': valid domains are A, B"),
        (["--episodes=0"], "--episodes must be >= 1"),
        (["--policy=greedy"], "valid policies are random"),
        (["--image_size=[4,4]"], "image_size must be at least"),
    ],
)
@pytest.mark.slow
def test_bad_input_one_line_error_nothing_written(tmp_path, flags, message):
    root = tmp_path / "ds"
    out = collect("--episodes=2", f"--root={root}", *flags, check=False)
    assert out.returncode != 0
    assert message in out.stderr
    assert out.stderr.strip().count("\n") == 0, out.stderr  # one line, no traceback
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_root_that_is_not_a_dataset_is_refused(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me")
    out = collect("--episodes=1", f"--root={folder}", check=False)
    assert out.returncode != 0 and "is not a LeRobot dataset" in out.stderr
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


@pytest.mark.slow
def test_push_to_hub_offline_fails_clearly_after_local_dataset_is_complete(tmp_path):
    root = tmp_path / "ds"
    out = collect(
        "--episodes=1",
        f"--root={root}",
        "--repo_id=someone/advcurio_test",
        "--push_to_hub=true",
        "--video=false",
        check=False,
    )
    assert out.returncode != 0
    assert "push to the hub failed" in out.stderr and "nothing was uploaded" in out.stderr
    assert '"pushed"' not in out.stdout
    assert load(root, repo_id="someone/advcurio_test").num_episodes == 1


@pytest.mark.slow
def test_recipes_load_with_config_path(tmp_path):
    seeds = {}
    for recipe in ("domain_a_random", "domain_b_random", "domain_b_control"):
        cfg = json.loads((ROOT / "datasets_cfg" / f"{recipe}.json").read_text())
        seeds[recipe] = range(cfg["seed"], cfg["seed"] + cfg["episodes"])
    assert not set(seeds["domain_b_random"]) & set(seeds["domain_b_control"])
    root = tmp_path / "control"
    out = collect("--config_path=datasets_cfg/domain_b_control.json", "--episodes=1", f"--root={root}", "--video=false")
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["repo_id"] == "local/advcurio_b_control" and summary["episodes"] == 1
    assert load(root, repo_id="local/advcurio_b_control").meta.robot_type == "advcurio_baxter_sim"


@pytest.mark.slow
def test_curious_collection_at_another_frame_size_than_the_checkpoint_s(tmp_path):
    """A 48 x 64 checkpoint collecting 96 x 128 frames: the policy resizes what it plans on, so the
    collection runs (it crashed after staging had begun, leaving a folder a rerun refused)."""
    root = tmp_path / "big"
    out = collect(
        "--domain=B",
        "--policy=curious",
        f"--policy_path={TINY_CHECKPOINT}",
        "--cem_samples=8",
        "--cem_iterations=1",
        "--image_size=96,128",
        "--episodes=1",
        "--episode_length=6",
        "--repo_id=local/test",
        f"--root={root}",
    )
    assert "collected 1 new episodes" in out.stdout
    assert tuple(load(root).meta.features["observation.images.top"]["shape"]) == (96, 128, 3)
    assert not list(tmp_path.glob("big.*"))  # no staging or build folder left


# where a collection is when Ctrl-C comes: the files that show the phase has begun
PHASES = {
    # three episodes staged, the rest still being collected
    "collecting": lambda root: len(list(root.with_name(root.name + ".partial").glob("ep_*.npz"))) >= 3,
    # three episodes into the write phase (LeRobot then holds their metadata in its buffer): the fourth
    # episode's frames have started to land
    "writing": lambda root: bool(list(root.with_name(root.name + ".building").glob("dataset/images/*/episode-000003"))),
}


@pytest.mark.slow
@pytest.mark.parametrize("phase", list(PHASES))
def test_sigint_resumes_to_the_uninterrupted_dataset(tmp_path, phase):
    """Ctrl-C while collecting or while the dataset is written: one line saying what is kept, and the
    resume gives the uninterrupted dataset. In the write phase the cleanup must leave nothing that the
    resume refuses (LeRobot's metadata finaliser used to flush into the deleted build folder and
    recreate it unmarked)."""
    root = tmp_path / "ds"
    building = tmp_path / "ds.building"
    args = ["--domain=A", "--episodes=30", "--repo_id=local/test", f"--root={root}", "--seed=3"]  # video: on
    cmd = [sys.executable, "-m", "lerobot_advcurio.cli.collect", "--progress=false", *args]
    # the child takes SIGINT as a terminal's Ctrl-C would, whatever this process ignores (an ignored
    # signal is inherited, and a Python started with SIGINT ignored keeps ignoring it)
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 120
    # three episodes into the write phase (LeRobot then holds their metadata in its buffer): the
    # fourth episode's frames have started to land
    while time.time() < deadline and not PHASES[phase](root):
        assert proc.poll() is None, f"the collection ended before the {phase} phase was seen"
        time.sleep(0.001)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert not (root / "meta" / "info.json").exists()  # nothing half-written in place
    assert not building.exists() or (building / ".advcurio-owned").is_file()  # nothing unmarked left
    assert "Traceback" not in err and "--resume=true" in err, err[-2000:]
    assert err.strip().count("\n") == 0 and "episode(s) are staged" in err
    collect(*args, "--resume=true")
    fresh = tmp_path / "fresh"
    collect(*args[:3], f"--root={fresh}", *args[4:])
    assert np.array_equal(episode_columns(load(root))["action"], episode_columns(load(fresh))["action"])
