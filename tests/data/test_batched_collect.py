"""Collection with several envs side by side (``--num_envs``): the same dataset as with one env,
byte for byte (frames as PNG bytes, states, actions; parquet files compared as tables, since the
``datasets`` library writes a random fingerprint into their metadata).

Curious collection with an untrained tiny checkpoint and a small CEM budget (chunks of 4
candidates in 2 scoring threads, so every replan cuts each episode's candidates into several
chunks), over envs whose episodes end at different steps: three envs give the dataset one env
gives, through the batched planner and through the one-episode path; a run killed after a few
episodes resumes with another number of envs to the same dataset, redoing only the missing
episodes. Random collection and the refit windows are checked the same way, cheaply.
"""

from pathlib import Path

import pyarrow.parquet as pq
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors

import lerobot_advcurio.data.collect as collect_module
from lerobot_advcurio.data.collect import CollectionSpec, collect
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig
from lerobot_advcurio.policy.runner import EnvPolicy
from lerobot_advcurio.sim.env import BinArmEnv

STEPS = 6
EPISODES = 4
CEM = {"cem_samples": 12, "cem_elites": 3, "cem_iterations": 2, "cem_chunk_size": 4, "cem_workers": 2}


def spec(policy: str = "curious", seed: int = 11) -> CollectionSpec:
    return CollectionSpec("B", policy, seed, (48, 64), False, STEPS, True, "local/batched")


class EndsEarly:
    """A BinArmEnv whose odd-seeded episodes terminate after 4 steps (episodes of two lengths)."""

    def __init__(self):
        self.env = BinArmEnv("B", episode_length=STEPS)
        self.resets = 0

    def reset(self, *, seed=None, options=None):
        self.resets += 1
        self.limit = 4 if seed % 2 else STEPS
        self.t = 0
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, reward, terminated or self.t >= self.limit, truncated, info

    def close(self):
        self.env.close()


class OneAtATime:
    """The policy without ``batched``: the collector runs it one episode at a time, as before."""

    def __init__(self, policy):
        self.policy = policy

    def reset(self, seed=None):
        self.policy.reset(seed=seed)

    def __call__(self, observation):
        return self.policy(observation)


def files(root: Path) -> dict:
    """Every file under ``root``: its bytes, or a parquet file's table (its schema metadata holds
    the ``datasets`` library's random fingerprint; the columns hold the frames and PNG bytes)."""
    return {
        str(p.relative_to(root)): pq.read_table(p).replace_schema_metadata(None)
        if p.suffix == ".parquet"
        else p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def run(envs, policy, root: Path, episodes: int = EPISODES, **kwargs) -> dict:
    try:
        return collect(envs, policy, kwargs.pop("spec", spec()), root, episodes, progress=False, **kwargs)
    finally:
        for env in envs:
            env.close()


@pytest.fixture(scope="module")
def actor(tmp_path_factory) -> EnvPolicy:
    """An untrained tiny advcurio policy with the stats of a one-episode sim dataset (no training)."""
    tmp = tmp_path_factory.mktemp("batched")
    env = BinArmEnv("A", episode_length=4)
    try:
        collect(
            env,
            RandomPolicy(0),
            CollectionSpec("A", "random", 0, (48, 64), False, 4, True, "local/a"),
            tmp / "a",
            1,
            progress=False,
        )
    finally:
        env.close()
    meta = LeRobotDataset("local/a", root=tmp / "a", video_backend="pyav").meta
    cfg = AdvCurioConfig(preset="tiny", device="cpu")
    torch.manual_seed(0)
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    path = tmp / "pretrained_model"
    for part in (policy, pre, post):
        part.save_pretrained(path)
    return EnvPolicy.from_checkpoint(path, task="explore", **CEM)


@pytest.fixture(scope="module")
def reference(actor, tmp_path_factory) -> dict[str, bytes]:
    """The dataset of one env running the policy one episode at a time (the pre-batching path)."""
    root = tmp_path_factory.mktemp("reference") / "ds"
    run([EndsEarly()], OneAtATime(actor), root)
    ds = LeRobotDataset("local/batched", root=root, video_backend="pyav")
    lengths = [int(n) for n in ds.meta.episodes["length"]]
    assert lengths == [4, STEPS, 4, STEPS]  # episode i has seed 11 + i: odd seeds end early
    return files(root)


@pytest.mark.slow
def test_three_envs_give_the_bytes_of_one(actor, reference, tmp_path, monkeypatch):
    run([EndsEarly()], actor, tmp_path / "one")  # one env through the batched planner
    assert files(tmp_path / "one") == reference
    plan, planned = actor.policy.plan, []

    def record(context, *args, **kwargs):
        planned.append(context.shape[0])
        return plan(context, *args, **kwargs)

    monkeypatch.setattr(actor.policy, "plan", record)
    run([EndsEarly() for _ in range(3)], actor, tmp_path / "three")
    assert files(tmp_path / "three") == reference
    # three contexts in one CEM call at first; later the replans of episode 3 (started when episode
    # 0 ended early) and episode 1 fall on different steps
    assert planned[0] == 3 and 1 in planned


@pytest.mark.slow
def test_a_killed_side_by_side_run_resumes_to_the_same_dataset(actor, reference, tmp_path, monkeypatch):
    real, staged = collect_module._write_atomic, []

    def write(path, arrays):
        if len(staged) == 2:
            raise KeyboardInterrupt  # killed while the third episode is written
        real(path, arrays)
        staged.append(path.name)

    monkeypatch.setattr(collect_module, "_write_atomic", write)
    with pytest.raises(KeyboardInterrupt):
        run([EndsEarly() for _ in range(3)], actor, tmp_path / "ds")
    assert staged == ["ep_000000.npz", "ep_000002.npz"]  # the short ones; episode 1 was being written
    monkeypatch.setattr(collect_module, "_write_atomic", real)
    envs = [EndsEarly() for _ in range(2)]
    summary = run(envs, actor, tmp_path / "ds", resume=True)  # another number of envs
    assert summary["new_episodes"] == EPISODES - 2 and summary["staged_before"] == 2  # what this call collected
    assert sum(env.resets for env in envs) == EPISODES - 2  # only the missing episodes again
    assert files(tmp_path / "ds") == reference


def test_random_policy_side_by_side_and_refit_windows(tmp_path):
    def envs(n):
        return [BinArmEnv("B", episode_length=STEPS) for _ in range(n)]

    run(envs(1), RandomPolicy(0), tmp_path / "one", spec=spec("random"))
    run(envs(3), RandomPolicy(0), tmp_path / "three", spec=spec("random"))
    assert files(tmp_path / "three") == files(tmp_path / "one")

    class Refit:  # records what is staged when each episode starts
        every = 2

        def bind(self, root):
            pass

        def prepare(self, episode, staging):
            self.seen.append((episode, sorted(int(p.name[3:9]) for p in staging.glob("ep_*.npz"))))

        def summary(self):
            return {}

    refit = Refit()
    refit.seen = []
    run(envs(3), RandomPolicy(0), tmp_path / "refit", episodes=5, spec=spec("random"), refit=refit)
    for episode, done in refit.seen[:-1]:
        window = episode // Refit.every * Refit.every
        assert set(range(window)) <= set(done), (episode, done)  # its refit's episodes are all staged
    assert [episode for episode, _ in refit.seen] == list(range(6))  # then the refit after the last one
    assert refit.seen[-1][1] == list(range(5))


def test_num_envs_flag(tmp_path, capsys):
    from lerobot_advcurio.cli.collect import main

    flags = [
        "--domain=B",
        "--policy=random",
        "--seed=11",
        f"--episode_length={STEPS}",
        "--video=false",
        "--repo_id=local/batched",
        "--progress=false",
        "--episodes=2",
    ]
    with pytest.raises(SystemExit) as exc:
        main([*flags, f"--root={tmp_path / 'bad'}", "--num_envs=0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and err == ["advcurio-collect: error: --num_envs must be >= 1, got 0"]
    assert not (tmp_path / "bad").exists() and not (tmp_path / "bad.partial").exists()
    main([*flags, f"--root={tmp_path / 'two'}", "--num_envs=2"])
    main([*flags, f"--root={tmp_path / 'one'}", "--num_envs=1"])  # the card and record included
    assert files(tmp_path / "two") == files(tmp_path / "one")
