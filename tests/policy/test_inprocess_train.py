"""lerobot-train in the experiment's process (policy.training) and frames decoded once (data.frames).

The in-process run must be lerobot-train's run: the same weights as a stock ``lerobot-train``
process on the same data, seed and steps (and different ones when the seed or the data differ),
stock checkpoints that ``lerobot-train --policy.path`` / ``--resume=true`` take, and the
cached-frames dataset must serve LeRobotDataset's samples.
"""

import gc
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from lerobot_advcurio.data.collect import CollectionSpec, collect
from lerobot_advcurio.data.lerobot_io import video_backend
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.sim.env import BinArmEnv

HORIZON = 4  # a 2 + 4-frame window: short episodes, quick steps
TOL = 1e-5  # float tolerance between two runs of the same training (thread counts may differ)


def _dataset(root: Path, episodes: int, length: int, video: bool, seed: int) -> tuple[str, Path]:
    repo_id = "local/inproc"
    spec = CollectionSpec("B", "random", seed, (48, 64), video, length, True, repo_id)
    env = BinArmEnv("B", image_size=(48, 64), episode_length=length)
    try:
        collect(env, RandomPolicy(seed), spec, root, episodes, progress=False)
    finally:
        env.close()
    return repo_id, root


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return _dataset(tmp_path_factory.mktemp("inproc") / "b", episodes=3, length=9, video=True, seed=3)


def _common(repo_id, root, out: Path, steps: int, seed: int, episodes=None) -> list[str]:
    args = [
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--dataset.video_backend={video_backend()}",
        f"--steps={steps}",
        "--batch_size=4",
        "--save_freq=2",
        "--log_freq=1",
        "--num_workers=0",
        "--trackio.enable=false",
        f"--seed={seed}",
        f"--output_dir={out}",
    ]
    if episodes is not None:
        args.append(f"--dataset.episodes=[{','.join(map(str, episodes))}]")
    return args


@pytest.fixture(scope="module")
def pretrained(data, tmp_path_factory):
    """A tiny model pretrained in this process (2 steps): the fine-tunes start from it."""
    from lerobot_advcurio.policy.training import train

    out = tmp_path_factory.mktemp("pre") / "train"
    train(
        [
            "--policy.type=advcurio",
            "--policy.preset=tiny",
            f"--policy.horizon={HORIZON}",
            *_common(*data, out, steps=2, seed=1000),
        ],
        progress=False,
    )
    return out / "checkpoints" / "last" / "pretrained_model"


def _finetune_args(data, pretrained, out, seed=3, episodes=None, steps=4):
    return [f"--policy.path={pretrained}", *_common(*data, out, steps=steps, seed=seed, episodes=episodes)]


def _stock(log: Path, *args) -> subprocess.Popen:
    """Stock ``lerobot-train ARGS`` in a process of its own on one torch thread, output to ``log`` (started,
    not waited for)."""
    with open(log, "w") as f:
        return subprocess.Popen(
            [sys.executable, "-m", "lerobot.scripts.lerobot_train", *map(str, args)],
            stdout=f,
            stderr=subprocess.STDOUT,
            env={**os.environ, "OMP_NUM_THREADS": "1"},
        )


def _weights(run: Path, step: int) -> dict[str, torch.Tensor]:
    return load_file(run / "checkpoints" / f"{step:06d}" / "pretrained_model" / "model.safetensors")


def _max_diff(a: dict, b: dict) -> float:
    assert a.keys() == b.keys()
    return max(float((a[k].double() - b[k].double()).abs().max()) if a[k].numel() else 0.0 for k in a)


def _killed_after_step_2(source: Path, run: Path) -> list[str]:
    """A copy of the 4-step run ``source`` as a run killed after its step-2 checkpoint; the resume args."""
    shutil.copytree(source, run, symlinks=True)
    shutil.rmtree(run / "checkpoints" / "000004")
    (run / "checkpoints" / "last").unlink()
    (run / "checkpoints" / "last").symlink_to("000002")
    return [
        f"--config_path={run / 'checkpoints' / 'last' / 'pretrained_model' / 'train_config.json'}",
        "--resume=true",
        f"--output_dir={run}",
    ]


@pytest.fixture(scope="module")
def runs(data, pretrained, tmp_path_factory):
    """A 4-step fine-tune of the in-process pretrained model (checkpoints at steps 2 and 4) in this
    process; the same fine-tune by stock lerobot-train (which loads that model with --policy.path);
    stock lerobot-train and this process each resuming the in-process run from its step-2 checkpoint;
    and, in this process, the fine-tune with another seed and with other data. The two stock
    processes run side by side, beside the in-process runs, each on one torch thread: three processes
    of two OpenMP threads each on two cores were seen to spin in backward() for minutes."""
    from lerobot_advcurio.policy.training import train

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _runs(data, pretrained, tmp_path_factory.mktemp("ft"), train)
    finally:
        torch.set_num_threads(threads)


def _runs(data, pretrained, tmp: Path, train):
    rng = torch.get_rng_state()
    summary = train(_finetune_args(data, pretrained, tmp / "inproc"), progress=False)
    assert torch.equal(torch.get_rng_state(), rng)  # the caller's random stream is left as it was
    stock_resume = _killed_after_step_2(tmp / "inproc", tmp / "stock_resume")
    inproc_resume = _killed_after_step_2(tmp / "inproc", tmp / "inproc_resume")
    logs = [tmp / "stock.log", tmp / "stock_resume.log"]
    stock_args = _finetune_args(data, pretrained, tmp / "stock")
    if video_backend() == "pyav":  # no FFmpeg here: let lerobot-train probe torchcodec itself (it then uses PyAV)
        stock_args = [a for a in stock_args if not a.startswith("--dataset.video_backend=")]
    procs = [_stock(logs[0], *stock_args), _stock(logs[1], *stock_resume)]
    try:
        resumed = train(inproc_resume, progress=False)
        train(_finetune_args(data, pretrained, tmp / "seed4", seed=4), progress=False)
        train(_finetune_args(data, pretrained, tmp / "two_episodes", episodes=[0, 1]), progress=False)
        for p in procs:
            p.wait(timeout=300)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, log in zip(procs, logs, strict=True):
        assert p.returncode == 0, log.read_text()[-4000:]
    return tmp, summary, resumed


@pytest.mark.slow
def test_stock_lerobot_train_says_the_pyav_fallback_in_one_line(runs):
    """Without system FFmpeg, LeRobot's probe of torchcodec would log a ~110-line traceback in every
    stock CLI; with the plugin imported it is one line."""
    from lerobot_advcurio import FALLBACK_LINE

    if video_backend() != "pyav":
        pytest.skip("torchcodec loads on this machine: there is no fallback to report")
    if importlib.util.find_spec("torchcodec") is None:
        pytest.skip("torchcodec is not installed (run.sh removes it where it cannot load): LeRobot uses PyAV silently")
    log = (runs[0] / "stock.log").read_text()
    assert FALLBACK_LINE in log
    assert "Traceback" not in log and "libtorchcodec" not in log, log[:3000]


@pytest.mark.slow
def test_in_process_fine_tune_equals_stock_lerobot_train(runs):
    from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy

    tmp, summary, _ = runs
    assert summary["start_step"] == 0 and summary["steps"] == 4 and len(summary["checkpoints"]) == 2
    seen = []
    for step in (2, 4):
        diff = _max_diff(_weights(tmp / "inproc", step), _weights(tmp / "stock", step))
        seen.append(f"step {step}: max |in-process - stock| = {diff:.3g}")
        assert diff <= TOL, f"step {step}: in-process weights differ from lerobot-train's by {diff}"
    assert int(_weights(tmp / "inproc", 4)["train_steps"]) == 2 + 4  # pretrain steps + fine-tune steps
    # the comparison can fail: another seed (data order, sampling draws) or other data give other weights
    stock = _weights(tmp / "stock", 4)
    for other in ("seed4", "two_episodes"):
        diff = _max_diff(_weights(tmp / other, 4), stock)
        seen.append(f"{other}: max |weights - stock| = {diff:.3g}")
        assert diff > 100 * TOL, f"{other}: weights within {diff} of the stock run; the check would not see a change"
    print("; ".join(seen))
    gc.collect()  # nothing of the finished runs stays alive in this process
    assert not [o for o in gc.get_objects() if type(o) is AdvCurioPolicy]


@pytest.mark.slow
def test_checkpoints_resume_both_ways_to_the_same_weights(runs):
    """Stock lerobot-train resumes an in-process checkpoint, and this process resumes it too: both end
    where the uninterrupted run ended."""
    tmp, _, resumed = runs
    assert resumed["start_step"] == 2 and resumed["steps"] == 4
    reference = _weights(tmp / "inproc", 4)
    for who in ("stock_resume", "inproc_resume"):
        diff = _max_diff(_weights(tmp / who, 4), reference)
        print(f"{who}: max |weights - uninterrupted| = {diff:.3g}")
        assert diff <= TOL, f"{who} ends {diff} away from the uninterrupted run"
        assert (tmp / who / "checkpoints" / "last").resolve().name == "000004"


def _assert_same_samples(ours, theirs, indices):
    for i in indices:
        a, b = ours[i], theirs[i]
        assert a.keys() == b.keys(), (i, set(a) ^ set(b))
        for k in b:
            if isinstance(b[k], torch.Tensor):
                assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, (i, k, a[k].dtype, b[k].dtype)
                assert torch.equal(a[k], b[k]), (i, k)
            else:
                assert a[k] == b[k], (i, k)


@pytest.mark.slow
@pytest.mark.parametrize("video", [True, False], ids=["video", "png"])
def test_cached_frames_dataset_yields_lerobot_samples(data, tmp_path, video):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_advcurio.data import frames
    from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig

    repo_id, root = data if video else _dataset(tmp_path / "png", episodes=2, length=7, video=False, seed=5)
    cfg = AdvCurioConfig(preset="tiny", horizon=HORIZON)
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    delta = resolve_delta_timestamps(cfg, meta)
    frames.forget(root)
    for kwargs in ({"return_uint8": True}, {"return_uint8": False, "episodes": [1, 2] if video else [1]}, {}):
        stock = LeRobotDataset(
            repo_id, root=root, delta_timestamps=delta if kwargs else None, video_backend=video_backend(), **kwargs
        )
        ours = frames.cached_frames_dataset(stock)
        assert len(ours) == len(stock) and ours.num_episodes == stock.num_episodes
        n = len(stock)
        # episode starts and ends (padded windows), the middle, the last frame
        _assert_same_samples(ours, stock, sorted({0, 1, 4, 8, 9, n // 2, n - 2, n - 1} & set(range(n))))
    held = {k: v[1] for k, v in frames._CACHE.items() if k[0] == str(Path(root).resolve())}
    assert len(held) == meta.total_episodes  # one camera: an entry per episode
    # a second dataset of the same root decodes nothing: it serves the tensors already held
    frames.cached_frames_dataset(
        LeRobotDataset(repo_id, root=root, delta_timestamps=delta, video_backend=video_backend())
    )
    assert all(frames._CACHE[k][1] is v for k, v in held.items())
    frames.forget(root)
    assert not any(k[0] == str(Path(root).resolve()) for k in frames._CACHE)


def test_bad_or_unsupported_arguments_are_errors_not_exits(tmp_path):
    from lerobot_advcurio.policy.training import TrainArgsError, parse_train_args, train

    base = [
        "--policy.type=advcurio",
        "--policy.preset=tiny",
        "--policy.push_to_hub=false",
        "--dataset.repo_id=local/none",
        f"--dataset.root={tmp_path / 'none'}",
        f"--output_dir={tmp_path / 'out'}",
    ]
    with pytest.raises(TrainArgsError, match="no_such_flag"):
        parse_train_args([*base, "--no_such_flag=1"])
    with pytest.raises(NotImplementedError, match="--trackio.enable"):
        train([*base, "--trackio.enable=true", "--trackio.project=p"], progress=False)
    assert not (tmp_path / "out").exists()
