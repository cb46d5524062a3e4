"""Bad input to the CLIs: a one-line error naming the problem and the fix, a non-zero exit, nothing written.

Covers advcurio-collect (finished dataset without --resume, --resume with other settings, nothing
to do, --root that is a file), advcurio-evaluate (missing dataset, episodes too short for one
window) and advcurio-experiment (--seeds, --pretrain_steps); in-process, every command's bad seeds,
image sizes, missing --config_path, truncated checkpoint and evaluation flags (exit 2) and a full disk
or read-only folder, by fault injection (exit 1). One tiny dataset (one 6-step episode)
and one untrained tiny checkpoint are shared by the module; every test checks that the files next
to and inside them are untouched.
"""

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from fixture_paths import ROOT
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors

from lerobot_advcurio.data.collect import CollectionSpec, collect
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.experiments.transfer.experiment import ExperimentConfig, ExperimentError
from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig
from lerobot_advcurio.sim.env import BinArmEnv

REPO_ID = "local/cli_errors"
EPISODE_LENGTH = 6  # < context 2 + horizon 10 of the tiny preset: no complete prediction window
# the advcurio-collect flags that reproduce the shared dataset
DATASET_FLAGS = [
    "--domain=A",
    "--policy=random",
    "--seed=1",
    f"--episode_length={EPISODE_LENGTH}",
    "--video=false",
    f"--repo_id={REPO_ID}",
]


def cli(module: str, *args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", f"lerobot_advcurio.cli.{module}", "--progress=false", *args]
    return subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def snapshot(folder: Path) -> dict:
    """Every path under ``folder`` with its kind, size and mtime: any write shows up as a difference."""
    out = {}
    for p in sorted(folder.rglob("*")):
        st = p.stat()
        out[str(p.relative_to(folder))] = (p.is_dir(), 0 if p.is_dir() else st.st_size, st.st_mtime_ns)
    return out


def assert_one_line_error(out: subprocess.CompletedProcess, prog: str, *phrases: str) -> str:
    assert out.returncode == 2, f"exit {out.returncode}\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr[-3000:]  # one line, no traceback, no log noise
    line = lines[0]
    assert line.startswith(f"{prog}: error: "), line
    for phrase in phrases:
        assert phrase in line, (phrase, line)
    return line


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """A finished domain-A dataset of one 6-step episode (PNG frames), alone in its folder."""
    root = tmp_path_factory.mktemp("cli_errors") / "ds"
    spec = CollectionSpec("A", "random", 1, (48, 64), False, EPISODE_LENGTH, True, REPO_ID)
    env = BinArmEnv("A", episode_length=EPISODE_LENGTH)
    try:
        collect(env, RandomPolicy(1), spec, root, 1, progress=False)
    finally:
        env.close()
    return root


@pytest.fixture(scope="module")
def checkpoint(dataset, tmp_path_factory) -> Path:
    """An untrained tiny advcurio policy saved like lerobot-train saves one (< 1 s, no training)."""
    meta = LeRobotDataset(REPO_ID, root=dataset, video_backend="pyav").meta
    cfg = AdvCurioConfig(preset="tiny", device="cpu")
    assert cfg.observation_delta_indices == list(range(-1, 11))  # 2 context + 10 future frames > 6 steps
    torch.manual_seed(0)
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    path = tmp_path_factory.mktemp("ckpt") / "pretrained_model"
    policy.save_pretrained(path)
    pre.save_pretrained(path)
    post.save_pretrained(path)
    return path


# ----------------------------------------------------------------------------------------------
# advcurio-collect


@pytest.mark.slow
def test_collect_into_finished_dataset_without_resume_is_refused(dataset):
    before = snapshot(dataset.parent)
    out = cli("collect", *DATASET_FLAGS, "--episodes=2", f"--root={dataset}")
    assert_one_line_error(
        out, "advcurio-collect", f"a dataset already exists at {dataset}", "--resume=true", "choose another --root"
    )
    assert out.stdout == ""
    assert snapshot(dataset.parent) == before


@pytest.mark.parametrize(
    "flags,phrases",
    [
        (["--domain=B"], ["'domain': ('A', 'B')"]),
        (["--image_size=[32,48]"], ["'image_size': ([48, 64], [32, 48])"]),
    ],
    ids=["domain", "image_size"],
)
@pytest.mark.slow
def test_resume_with_other_settings_is_refused(dataset, flags, phrases):
    before = snapshot(dataset.parent)
    # the flags that differ come last: draccus takes the last value of a repeated flag
    out = cli("collect", *DATASET_FLAGS, "--episodes=2", "--resume=true", f"--root={dataset}", *flags)
    assert_one_line_error(
        out,
        "advcurio-collect",
        f"cannot resume: the dataset at {dataset}",
        *phrases,
        "pass the same flags or choose another --root",
    )
    assert out.stdout == ""
    assert snapshot(dataset.parent) == before


@pytest.mark.slow
def test_resume_of_a_dataset_without_a_recorded_spec_checks_the_robot(dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(dataset, root)
    (root / "meta" / "advcurio_collection.json").unlink()  # as written before the spec was recorded
    before = snapshot(tmp_path)
    out = cli("collect", *DATASET_FLAGS, "--episodes=2", "--resume=true", f"--root={root}", "--domain=B")
    assert_one_line_error(
        out,
        "advcurio-collect",
        f"dataset at {root}",
        "is from robot 'advcurio_sawyer_sim', not 'advcurio_baxter_sim' (domain B)",
        "choose another --root",
    )
    assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_resume_with_another_episode_length_is_refused(dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(dataset, root)  # were it extended, the shared one stays intact
    before = snapshot(tmp_path)
    out = cli("collect", *DATASET_FLAGS, "--episodes=2", "--resume=true", f"--root={root}", "--episode_length=9")
    assert_one_line_error(out, "advcurio-collect", "cannot resume", "'episode_length': (6, 9)", "same flags")
    assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_resume_of_a_dataset_that_holds_the_episodes_has_nothing_to_do(dataset):
    before = snapshot(dataset.parent)
    out = cli("collect", *DATASET_FLAGS, "--episodes=1", "--resume=true", f"--root={dataset}")
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.splitlines()[0] == f"{dataset} already holds 1 episodes; nothing to do"
    assert '"new_episodes": 0' in out.stdout
    assert '"up_to_date": true' in out.stdout
    assert "error" not in out.stderr
    assert snapshot(dataset.parent) == before  # no staging, build or backup folder either


@pytest.mark.parametrize("inside", [False, True], ids=["root-is-a-file", "root-inside-a-file"])
@pytest.mark.slow
def test_root_that_is_or_is_inside_a_regular_file_is_refused(tmp_path, inside):
    file = tmp_path / "ds"
    file.write_text("keep me")
    root = file / "ds" if inside else file
    message = f"is inside {file}, which is a file" if inside else f"--root {file} is a file, not a folder"
    before = snapshot(tmp_path)
    out = cli("collect", *DATASET_FLAGS, "--episodes=1", f"--root={root}")
    assert_one_line_error(out, "advcurio-collect", message, "choose a folder path")
    assert snapshot(tmp_path) == before
    assert file.read_text() == "keep me"


# ----------------------------------------------------------------------------------------------
# advcurio-evaluate


@pytest.mark.slow
def test_evaluate_missing_dataset_root_is_refused(checkpoint, tmp_path):
    missing = tmp_path / "no_such_dataset"
    output = tmp_path / "eval" / "metrics.json"
    out = cli(
        "evaluate",
        f"--policy_path={checkpoint}",
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={missing}",
        f"--output={output}",
    )
    assert_one_line_error(
        out, "advcurio-evaluate", f"--dataset.root {missing} is not a LeRobot dataset", "no meta/info.json"
    )
    assert list(tmp_path.iterdir()) == []  # neither the dataset folder nor the output's


@pytest.mark.slow
def test_evaluate_episodes_too_short_for_a_window_is_refused(checkpoint, dataset, tmp_path):
    before = snapshot(dataset.parent)
    output = tmp_path / "eval" / "metrics.json"
    out = cli(
        "evaluate",
        f"--policy_path={checkpoint}",
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={dataset}",
        f"--output={output}",
    )
    assert_one_line_error(
        out,
        "advcurio-evaluate",
        f"no complete 2+10-frame window in {dataset}",
        "episodes are too short",
        "--episode_length >= 12",
    )
    assert '"windows"' not in out.stdout  # no metrics printed
    assert list(tmp_path.iterdir()) == []
    assert snapshot(dataset.parent) == before


# ----------------------------------------------------------------------------------------------
# advcurio-experiment


@pytest.mark.parametrize(
    "overrides,message",
    [
        ({"seeds": []}, r"--seeds must be distinct non-negative integers, got \[\]"),
        ({"seeds": [0, 0]}, r"--seeds must be distinct non-negative integers, got \[0, 0\]"),
        ({"seeds": [1, -2]}, r"--seeds must be distinct non-negative integers, got \[1, -2\]"),
        ({"pretrain_steps": 0}, r"^--pretrain_steps must be >= 1, got 0$"),
        ({"finetune_steps": -5}, r"^--finetune_steps must be >= 1, got -5$"),
    ],
    ids=["no-seeds", "repeated-seed", "negative-seed", "zero-pretrain-steps", "negative-finetune-steps"],
)
def test_experiment_seeds_and_pretrain_steps_validation(overrides, message):
    with pytest.raises(ExperimentError, match=message) as err:
        ExperimentConfig(preset="tiny", **overrides).resolve()
    assert "\n" not in str(err.value)


def test_experiment_valid_seeds_and_pretrain_steps_override_the_preset():
    p = ExperimentConfig(preset="tiny", seeds=[3, 0], pretrain_steps=1).resolve()
    assert p.seeds == (3, 0)
    assert p.pretrain_steps == 1


@pytest.mark.slow
def test_experiment_cli_bad_seeds_is_one_line_and_writes_nothing(tmp_path):
    out_dir = tmp_path / "exp"
    out = cli("experiment", "--preset=tiny", "--seeds=[0,0]", f"--output_dir={out_dir}")
    assert_one_line_error(out, "advcurio-experiment", "--seeds must be distinct non-negative integers, got [0, 0]")
    assert list(tmp_path.iterdir()) == []


def test_collect_spec_and_staging_edge_cases(tmp_path, monkeypatch):
    from lerobot_advcurio.data.collect import CollectionError, prepare
    from lerobot_advcurio.data.folders import make_owned

    spec = CollectionSpec("A", "random", 1, (48, 64), False, EPISODE_LENGTH, True, REPO_ID)
    # AV1 encoding of narrow frames dies in the encoder: refused up front
    with pytest.raises(CollectionError, match="video encoding needs frames at least 32 pixels wide, got width 24"):
        CollectionSpec("A", "random", 1, (48, 24), True, EPISODE_LENGTH, True, REPO_ID).validate()
    CollectionSpec("A", "random", 1, (48, 24), False, EPISODE_LENGTH, True, REPO_ID).validate()  # PNG frames: fine
    # a staging folder of ours left without its manifest (killed right after creating it) is dropped on resume
    root = tmp_path / "ds"
    make_owned(tmp_path / "ds.partial", "staging")
    assert prepare(root, spec, 1, resume=True) == 0 and not (tmp_path / "ds.partial").exists()
    # ... unless it holds episodes, whose settings nobody knows then
    make_owned(tmp_path / "ds.partial", "staging")
    (tmp_path / "ds.partial" / "ep_000000.npz").write_bytes(b"")
    (tmp_path / "ds.partial" / "manifest.json").write_text('{"spec": ')  # torn write
    with pytest.raises(CollectionError, match="holds episodes but no readable manifest.json; delete that folder"):
        prepare(root, spec, 1, resume=True)
    # "." has no name for the staging siblings: resolved first
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.chdir(empty)
    assert prepare(Path("."), spec, 1, resume=False) == 0


@pytest.mark.parametrize(
    "module,flag",
    [
        ("collect", "--episodes=abc"),
        ("evaluate", "--batch_size=abc"),
        ("experiment", "--seeds=abc"),
        ("benchmark", "--repeats=abc"),
        ("state_explore", "--steps=abc"),
        ("state_experiment", "--seeds=abc"),
    ],
)
def test_a_flag_value_of_the_wrong_type_is_one_line(module, flag, capsys):
    import importlib

    main = importlib.import_module(f"lerobot_advcurio.cli.{module}").main
    with pytest.raises(SystemExit) as e:
        main([flag])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    prog = "advcurio-" + module.replace("_", "-")
    assert err.startswith(f"{prog}: error: bad flag value:") and "\n" not in err, err


# ----------------------------------------------------------------------------------------------
# Bad input and a failing environment, in-process (no torch import per case): one line, exit 2 for
# bad input and 1 when the environment failed the run (disk full, read-only folder), nothing
# half-written.

PROGS = {
    "collect": "advcurio-collect",
    "evaluate": "advcurio-evaluate",
    "convert_robonet": "advcurio-convert-robonet",
    "experiment": "advcurio-experiment",
}


def run_main(capsys, module: str, *args: str) -> tuple[int, str, str]:
    """``main(args)`` of ``lerobot_advcurio.cli.<module>``: (exit status, stdout, the one stderr line)."""
    import importlib

    main = importlib.import_module(f"lerobot_advcurio.cli.{module}").main
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert len(lines) == 1, out.err[-3000:]  # one line, no traceback
    assert lines[0].startswith(f"{PROGS[module]}: error: "), lines[0]
    return exc.value.code, out.out, lines[0]


def truncated_checkpoint(checkpoint: Path, folder: Path) -> Path:
    """A copy of ``checkpoint`` whose model.safetensors holds only its first 100 bytes."""
    path = folder / "truncated"
    shutil.copytree(checkpoint, path)
    weights = path / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    return path


@pytest.mark.parametrize(
    "module,flags,phrases",
    [
        ("collect", [*DATASET_FLAGS, "--root=TMP/ds", "--seed=-1"], ["--seed must be >= 0, got -1"]),
        ("evaluate", ["--policy_path=CKPT", "--mode=oracle", "--seed=-1"], ["--seed must be >= 0, got -1"]),
        (
            "collect",
            [*DATASET_FLAGS, "--root=TMP/ds", "--image_size=[100000,100000]"],
            ["image_size must be at most 1024 pixels per side, got 100000x100000", "--image_size=48,64"],
        ),
        (
            "collect",
            [*DATASET_FLAGS, "--root=TMP/ds", "--image_size=50,60"],
            ["image_size 50x60 cannot be used by the predictor", "multiples of 8", "--image_size=48,64"],
        ),
        (
            "convert_robonet",
            ["--src=TMP", "--root=TMP/ds", "--image_size=45x64"],
            ["image_size 45x64 cannot be used by the predictor", "--image_size=48,64"],
        ),
        (
            "convert_robonet",
            ["--src=TMP", "--root=TMP/ds", "--image_size=48,2000"],
            ["image_size must be at most 1024 pixels per side, got 48x2000", "--image_size=48,64"],
        ),
        ("collect", ["--config_path=TMP/nope.json"], ["cannot read --config_path TMP/nope.json: No such file"]),
        ("evaluate", ["--config_path=TMP/nope.json"], ["cannot read --config_path TMP/nope.json: No such file"]),
        ("convert_robonet", ["--config_path=TMP/nope.json"], ["cannot read --config_path TMP/nope.json"]),
        ("experiment", ["--config_path=TMP/nope.json"], ["cannot read --config_path TMP/nope.json"]),
        (
            "collect",
            [*DATASET_FLAGS, "--root=TMP/ds", "--policy=curious", "--policy_path=TRUNC"],
            [
                "cannot load --policy_path TRUNC",
                "TRUNC/model.safetensors is not a readable checkpoint: ",
                "retrain or re-download",
            ],
        ),
        (
            "evaluate",
            ["--policy_path=TRUNC", f"--dataset.repo_id={REPO_ID}", "--dataset.root=DS", "--output=TMP/m.json"],
            ["TRUNC/model.safetensors is not a readable checkpoint: ", "retrain or re-download"],
        ),
        ("evaluate", ["--policy_path=CKPT", "--stride=0"], ["--stride must be >= 1, got 0"]),
        ("evaluate", ["--policy_path=CKPT", "--batch_size=0"], ["--batch_size must be >= 1, got 0"]),
        ("evaluate", ["--dataset.root=DS", "--output=TMP/m.json"], ["--policy_path is required", "pretrained_model"]),
    ],
    ids=[
        "collect-negative-seed",
        "evaluate-negative-seed",
        "collect-huge-image",
        "collect-odd-image",
        "convert-odd-image",
        "convert-huge-image",
        "collect-no-config",
        "evaluate-no-config",
        "convert-no-config",
        "experiment-no-config",
        "collect-truncated-checkpoint",
        "evaluate-truncated-checkpoint",
        "evaluate-stride-0",
        "evaluate-batch-0",
        "evaluate-no-policy-path",
    ],
)
def test_bad_input_is_one_line_exit_2_in_process(module, flags, phrases, dataset, checkpoint, tmp_path, capsys):
    trunc = truncated_checkpoint(checkpoint, tmp_path) if any("TRUNC" in f for f in flags) else None
    names = {"TMP": tmp_path, "DS": dataset, "CKPT": checkpoint, "TRUNC": trunc}

    def fill(text: str) -> str:
        for key in ("TRUNC", "TMP", "CKPT", "DS"):
            text = text.replace(key, str(names[key]))
        return text

    before, data_before = snapshot(tmp_path), snapshot(dataset.parent)
    code, stdout, line = run_main(capsys, module, "--progress=false", *map(fill, flags))
    assert code == 2, line
    for phrase in phrases:
        assert fill(phrase) in line, (phrase, line)
    assert "{" not in stdout  # no summary (LeRobot itself may print "Loading weights ...")
    assert snapshot(tmp_path) == before
    assert snapshot(dataset.parent) == data_before


def _robonet_file(folder: Path) -> Path:
    from test_robonet import write_robonet  # RoboNet's HDF5 layout, as the converter's tests write it

    folder.mkdir()
    write_robonet(folder / "one.hdf5", T=4, encoding="jpg", image_format="RGB", adim=5)
    return folder / "one.hdf5"


def _no_space(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize(
    "case",
    [
        "collect-full-staging",
        "collect-full-frames",
        "convert-full-frames",
        "collect-read-only",
        "convert-read-only",
        "evaluate-full-output",
    ],
)
def test_disk_full_or_read_only_is_one_line_exit_1_nothing_half_written(
    case, checkpoint, tmp_path, monkeypatch, capsys
):
    """Fault injection: ENOSPC from numpy.savez (staging), PNG frames left empty by a full disk (LeRobot
    logs the failed write and fails reading the frame back), a read-only parent folder (chmod, or EROFS
    from mkdir when running as root, which ignores permissions), a half-written --output."""
    import numpy as np
    from PIL import Image

    module = case.split("-")[0]
    src = _robonet_file(tmp_path / "src") if module == "convert" else None
    parent = tmp_path / "out"
    parent.mkdir()
    root = parent / "ds"
    if module == "collect":
        args = [*DATASET_FLAGS, "--episodes=2", "--episode_length=3", f"--root={root}"]
    elif module == "convert":
        module, args = "convert_robonet", [f"--src={src}", "--repo_id=local/ro", f"--root={root}", "--video=false"]
    else:
        args = [
            "--mode=oracle",
            f"--policy_path={checkpoint}",
            "--replans=1",
            "--candidates=2",
            "--episode_length=12",
            "--cem_samples=2",
            "--cem_iterations=1",
            f"--output={parent / 'eval' / 'oracle.json'}",
        ]
    if case == "collect-full-staging":  # the second episode's file: the first stays staged
        real_savez, calls = np.savez, []

        def savez(f, **arrays):
            calls.append(1)
            if len(calls) == 2:
                f.write(b"half an episode")
                _no_space()
            real_savez(f, **arrays)

        monkeypatch.setattr(np, "savez", savez)
        phrases = [
            f"no space left on device writing {parent}/ds.partial/ep_000001.npz; free space and rerun "
            "with --resume=true: the 1 staged episode(s) are kept"
        ]
    elif case.endswith("full-frames"):

        def save(self, fp, *args, **kwargs):
            Path(fp).write_bytes(b"")  # what a full disk leaves
            _no_space()

        monkeypatch.setattr(Image.Image, "save", save)
        phrases = [
            f"could not write frames under {parent}/ds.building",
            "(disk full?): cannot identify image file",
            "free space and rerun",
        ]
    elif case.endswith("read-only"):
        if os.geteuid() == 0:
            real_mkdir = Path.mkdir

            def mkdir(self, *args, **kwargs):
                if self.is_relative_to(parent):
                    raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))
                return real_mkdir(self, *args, **kwargs)

            monkeypatch.setattr(Path, "mkdir", mkdir)
        else:
            parent.chmod(0o555)
        reason = os.strerror(errno.EROFS if os.geteuid() == 0 else errno.EACCES).lower()
        phrases = [f"cannot write {parent}/ds.", f": {reason}; choose a writable --root"]
    else:  # the metrics file: half of it, then the disk is full
        real_write_text = Path.write_text

        def write_text(self, text, *args, **kwargs):
            if self.is_relative_to(parent):
                real_write_text(self, text[: len(text) // 2], *args, **kwargs)
                _no_space()
            return real_write_text(self, text, *args, **kwargs)

        monkeypatch.setattr(Path, "write_text", write_text)
        phrases = [f"no space left on device writing {parent}/eval/oracle.json; free space and rerun"]
    before = snapshot(tmp_path)
    try:
        code, stdout, line = run_main(capsys, module, "--progress=false", *args)
    finally:
        parent.chmod(0o755)
    assert code == 1, line
    for phrase in phrases:
        assert phrase in line, (phrase, line)
    assert '"new_episodes"' not in stdout and '"converted"' not in stdout

    def entries(snap: dict) -> dict:  # a folder's mtime changes when a sibling came and went
        return {k: (d, size, None if d else mtime) for k, (d, size, mtime) in snap.items()}

    before, after = entries(before), entries(snapshot(tmp_path))
    if case == "collect-full-staging" or case == "collect-full-frames":  # the staged episodes stay, nothing else
        staged = {k for k in after if k.startswith("out/ds.partial")}
        assert "out/ds.partial/ep_000000.npz" in staged and "out/ds.partial/manifest.json" in staged
        assert ("out/ds.partial/ep_000001.npz" in staged) == (case == "collect-full-frames")
        assert not any(k.endswith(".tmp") for k in staged)
        after = {k: v for k, v in after.items() if k not in staged}
    assert after == before


@pytest.mark.parametrize(
    "form",
    [
        ["--image_size=48,64"],
        ["--image_size=48x64"],
        ["--image_size=[48,64]"],
        ["--image_size=(48, 64)"],
        ["--image_size", "48,64"],
        ["--image_size", "48", "64"],
    ],
)
@pytest.mark.parametrize("module", ["collect", "convert_robonet"])
def test_image_size_takes_the_same_forms_in_every_command(module, form):
    """``advcurio-collect`` and ``advcurio-convert-robonet`` read ``--image_size`` alike."""
    from lerobot_advcurio.cli import collect, convert_robonet
    from lerobot_advcurio.cli._cli import parse, size_flags

    config = {"collect": collect.CollectConfig, "convert_robonet": convert_robonet.ConvertRoboNetConfig}[module]
    base = ["--domain=A"] if module == "collect" else ["--src=somewhere"]
    cfg = parse(config, module, size_flags([*base, *form, "--progress=false"]))
    assert tuple(cfg.image_size) == (48, 64) and cfg.progress is False


@pytest.mark.parametrize(
    "tool,flags,message",
    [
        (
            "lerobot_train",
            ["--policy.type=advcurio", "--policy.preset=huge", "--dataset.repo_id=local/x"],
            "error: unknown preset 'huge': valid presets are tiny, small, paper",
        ),
        (
            "lerobot_eval",
            ["--env.type=advcurio", "--env.domain=C", "--policy.type=advcurio"],
            "error: unknown domain 'C': valid domains are A, B",
        ),
        (
            "lerobot_train",
            ["--policy.type=advcurio", "--policy.action_mode=delta", "--dataset.repo_id=local/x"],
            "error: action_mode=delta needs --policy.motion_per_action (state units per action unit)",
        ),
    ],
    ids=["train-preset", "eval-domain", "train-semantics"],
)
@pytest.mark.slow
def test_stock_lerobot_tools_print_the_plugins_reason_first(tool, flags, message):
    """Through lerobot-train / lerobot-eval a refused value reaches the user as the plugin's one line
    and the tool exits 2 (draccus' own report hid the reason or buried it in a traceback)."""
    proc = subprocess.run(
        [sys.executable, "-m", f"lerobot.scripts.{tool}", *flags],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith(("WARNING", "INFO"))]
    assert lines and lines[0].endswith(message) and "lerobot" in lines[0].split(":")[0], proc.stderr[-2000:]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]


def test_collect_names_a_missing_checkpoint_before_the_dataset_folder(tmp_path, capsys):
    """A curious collection without --policy_path into a folder that holds something: the missing
    checkpoint is the first problem named (it said the dataset exists)."""
    root = tmp_path / "ds"
    root.mkdir()
    (root / "notes.txt").write_text("the user's")
    code, _, line = run_main(capsys, "collect", "--progress=false", "--policy=curious", f"--root={root}")
    assert code == 2 and "--policy=curious needs --policy_path=" in line, line
    code, _, line = run_main(
        capsys,
        "collect",
        "--progress=false",
        "--policy=curious",
        f"--policy_path={tmp_path / 'nope'}",
        f"--root={root}",
    )
    assert code == 2 and "is not a saved policy" in line, line
    assert (root / "notes.txt").read_text() == "the user's"


@pytest.mark.parametrize(
    ("module", "flags", "false_hint"),
    [
        ("lerobot_advcurio.cli.collect", ["--episodes=1", "--root=/proc/advcurio_x"], "staged"),
        (
            "lerobot_advcurio.cli.experiment",
            ["--preset=tiny", "--output_dir=/proc/advcurio_x"],
            "finished stages are kept",
        ),
    ],
)
def test_an_unwritable_folder_gives_no_resume_hint_where_nothing_was_kept(module, flags, false_hint):
    res = subprocess.run([sys.executable, "-m", module, *flags], cwd=ROOT, capture_output=True, text=True)
    err = res.stderr.strip()
    assert res.returncode == 1 and err.count("\n") == 0, err
    assert "rerun the same command" in err and false_hint not in err
