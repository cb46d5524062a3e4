"""advcurio-experiment end to end on the tiny preset: outputs, metrics keys, resume, equal budgets."""

import contextlib
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import torch
from fixture_paths import ROOT

from lerobot_advcurio.experiments.runner import StageRunner
from lerobot_advcurio.experiments.transfer.experiment import (
    EXPERIMENT_PRESETS,
    Experiment,
    ExperimentConfig,
    ExperimentError,
)
from lerobot_advcurio.experiments.transfer.layout import ARMS

CMD = [sys.executable, "-m", "lerobot_advcurio.cli.experiment", "--preset=tiny", "--progress=false"]


def _finite(obj, where="metrics"):
    if isinstance(obj, dict):
        for k, v in obj.items():
            _finite(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _finite(v, f"{where}[{i}]")
    elif isinstance(obj, float):
        assert math.isfinite(obj), f"{where} is {obj}"


# A killed run is resumed with the decisive design at one seed: pretraining, the stage it is
# killed in, is the same stage in both designs, and the plan after it is the cheapest there is.
DECISIVE_CMD = [*CMD, "--design=decisive", "--seeds=[0]"]


@pytest.fixture(scope="module")
def killed_and_resumed(tmp_path_factory):
    """Run a tiny experiment, SIGKILL it in the middle of pretraining (which runs in its process),
    once the first checkpoint is written, and rerun the same command to the end."""
    out = tmp_path_factory.mktemp("exp") / "tiny"
    marker = out / "stages" / "pretrain.json"
    last = out / "train" / "pretrain" / "checkpoints" / "last"
    first = subprocess.Popen(
        [*DECISIVE_CMD, f"--output_dir={out}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    deadline = time.time() + 400
    while not last.is_symlink() and first.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    os.kill(first.pid, signal.SIGKILL)  # the experiment's pid: it has no training child to take down
    first.wait()
    with contextlib.suppress(ProcessLookupError):
        os.killpg(first.pid, signal.SIGKILL)  # anything it had started (nothing, normally)
    assert last.is_symlink(), f"pretraining wrote no checkpoint: {first.communicate()[0][-3000:]}"
    killed_at = int(os.readlink(last))  # the step of the checkpoint the rerun resumes from
    assert not marker.exists() and killed_at < EXPERIMENT_PRESETS["tiny"].pretrain_steps, (
        "killed too late to test a resume"
    )
    second = subprocess.run([*DECISIVE_CMD, f"--output_dir={out}"], capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    return out, second.stdout, killed_at, second.stderr


@pytest.mark.slow
def test_killed_mid_pretraining_resumes_from_its_checkpoint(killed_and_resumed):
    out, log, killed_at, err = killed_and_resumed
    assert "[collect_a] done earlier" in log
    assert f"[pretrain] resuming from its step-{killed_at} checkpoint" in log
    step = json.loads(
        (out / "train" / "pretrain" / "checkpoints" / "last" / "training_state" / "training_step.json").read_text()
    )["step"]
    assert step == EXPERIMENT_PRESETS["tiny"].pretrain_steps
    assert "[report] report ->" in log and (out / "metrics.json").is_file()
    assert "step/s" not in err and "s/step" not in err  # --progress=false: no training bars


@pytest.mark.slow
def test_all_outputs_exist_and_metrics_have_every_key(tiny_four_arm):
    """The tiny run exercises every held-out set, arm and metric the report has."""
    from lerobot_advcurio.experiments.transfer.layout import HELDOUT_SETS, PLANNING_ARMS

    out = tiny_four_arm[0]
    names = [
        "report.md",
        "metrics.json",
        "figures/coverage_heatmaps.png",
        "figures/gripper_force_hist.png",
        "figures/l2_improvement.png",
        *[f"figures/predictions_{h}.png" for h in HELDOUT_SETS],
    ]
    for name in names:
        path = out / name
        assert path.is_file() and path.stat().st_size > 1000, name
    for png in (out / "figures").glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    m = json.loads((out / "metrics.json").read_text())
    p = EXPERIMENT_PRESETS["tiny"]
    assert m["schema"] == 2 and m["preset"] == "tiny" and m["seeds"] == list(p.seeds)
    assert m["sample_counts"] == list(p.sample_counts) and m["arms"] == list(ARMS) and m["budgets_equal"] is True
    for heldout in HELDOUT_SETS:
        pred = m["prediction"][heldout]
        for arm in ARMS:
            for n in p.sample_counts:
                assert set(pred["arms"][arm][str(n)]) >= {
                    "l2",
                    "l2_se",
                    "object_l2",
                    "contact_l2",
                    "psnr",
                    "ssim",
                    "per_step",
                }
        for arm in PLANNING_ARMS:
            for n in p.sample_counts:
                imp = pred["improvement_pct"][arm][str(n)]
                assert set(imp) >= {"l2", "object_l2", "contact_l2"}
                assert imp["l2"]["verdict"] in ("yes", "no", "inconclusive")
        assert pred["pretrained_only"]["object_l2"] is not None  # the held-out sets carry object masks
    assert m["prediction"]["interaction"]["contact_windows"] > 0  # scripted pushes touch objects
    for arm in ARMS:
        stats = m["exploration"]["arms"][arm]
        assert {
            "visit_entropy",
            "near_wall",
            "lost_motion",
            "grasp_fraction",
            "contact_fraction",
            "cells_visited",
            "object_displacement",
        } <= set(stats), set(stats)
        assert stats["object_displacement"] is not None
        assert 0.0 <= m["control"]["arms"][arm]["success_rate"] <= 1.0
    assert m["control"]["calibration"]["validation_tasks"] == p.validation_tasks
    assert m["oracle"]["pretrained"] is not None and m["oracle"]["online_last"]
    compute = m["compute"]["arms"]
    assert compute["disagreement"]["flops_per_replan"] > compute["curious"]["flops_per_replan"] > 0
    assert compute["curious_online"]["refits"] >= 1
    assert m["domain_a"]["copy_last_frame_l2"] > 0
    _finite({k: v for k, v in m.items() if k != "prediction"})
    # an improvement is computed from the arms' L2, not written by hand
    n = p.sample_counts[-1]
    arms = m["prediction"]["random"]["arms"]
    c, r = arms["curious"][str(n)]["l2"], arms["random"][str(n)]["l2"]
    assert m["prediction"]["random"]["improvement_pct"]["curious"][str(n)]["l2"]["mean"] == pytest.approx(
        100 * (r - c) / r
    )
    report = (out / "report.md").read_text()
    assert m["command"] in report and "figures/coverage_heatmaps.png" in report
    assert "2 standard errors" in report and "disjoint" in report


@pytest.mark.slow
def test_every_arm_gets_the_same_budget(tiny_four_arm):
    out = tiny_four_arm[0]
    p = EXPERIMENT_PRESETS["tiny"]
    # the fine-tuning runs really used the same settings, apart from the dataset
    seed, n = p.seeds[0], p.sample_counts[-1]
    cfgs = {}
    for arm in ARMS:
        path = out / f"seed_{seed}" / "train" / f"{arm}_n{n}" / "checkpoints" / "last" / "pretrained_model"
        cfgs[arm] = json.loads((path / "train_config.json").read_text())
    for arm in ARMS:
        for key in ("steps", "batch_size", "seed"):
            assert cfgs[arm][key] == cfgs["random"][key], (arm, key)
        assert cfgs[arm]["dataset"]["episodes"] == list(range(n))
        assert cfgs[arm]["policy"]["pretrained_path"] == cfgs["random"]["policy"]["pretrained_path"]  # the same M
    assert len({cfgs[arm]["dataset"]["root"] for arm in ARMS}) == len(ARMS)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    metas = {
        arm: LeRobotDataset(f"local/advcurio_b_{arm}_s{seed}", root=out / f"seed_{seed}" / "datasets" / f"b_{arm}").meta
        for arm in ARMS
    }
    assert {m.total_episodes for m in metas.values()} == {p.n_max}
    assert len({m.total_frames for m in metas.values()}) == 1  # the same env steps


@pytest.mark.parametrize("preset", ["tiny", "quick", "small", "paper"])
def test_heldout_sets_come_from_disjoint_seeds_and_before_any_arm_collects(preset):
    """The rules fixed before a run: every held-out set's seeds (and the validation and task
    scenes) are disjoint from every arm's, with five seeds too; held-out stages precede the arms."""
    from lerobot_advcurio.experiments.transfer.seeds import seed_ranges

    cfg = ExperimentConfig(preset=preset, seeds=[0, 1, 2, 3, 4], output_dir="unused")
    p = cfg.resolve()
    ranges = seed_ranges(p)
    names = sorted(ranges)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            (lo_a, hi_a), (lo_b, hi_b) = ranges[a], ranges[b]
            assert hi_a < lo_b or hi_b < lo_a, f"{a} {ranges[a]} overlaps {b} {ranges[b]}"
    stages = Experiment(dataclasses.replace(cfg, output_dir=str(Path(tempfile.mkdtemp()) / "x"))).planned_stages()
    first_arm = min(i for i, name in enumerate(stages) if "_collect_" in name)
    for heldout in ("heldout_random", "heldout_interaction", "heldout_task", "calibrate_control"):
        assert stages.index(heldout) < first_arm, heldout


@pytest.mark.parametrize(
    "seeds,meets",
    [([800], "heldout_random"), ([860], "validation_runs"), ([700], "oracle"), ([3, 100], "oracle")],
)
def test_seeds_whose_episodes_would_meet_another_range_are_refused(seeds, meets):
    """An experiment seed >= 800 put its domain-B episodes on the held-out sets' seeds (900000+), one
    >= 860 on the validation runs'; the config refuses them before any stage, in one line."""
    with pytest.raises(ExperimentError, match=r"domain-B episode seeds would meet") as e:
        ExperimentConfig(preset="small", seeds=seeds, output_dir="unused").resolve()
    assert meets in str(e.value) and "\n" not in str(e.value)


def test_the_committed_model_level_run_s_seeds_stay_apart():
    ExperimentConfig(preset="small", seeds=list(range(400, 448)), output_dir="unused").resolve()
    ExperimentConfig(preset="small", seeds=list(range(100)), output_dir="unused").resolve()


@pytest.mark.slow
def test_heldout_sets_were_written_before_the_arms_collected(tiny_four_arm):
    out = tiny_four_arm[0]
    marks = {p.stem: p.stat().st_mtime_ns for p in (out / "stages").glob("*.json")}
    arms = [t for name, t in marks.items() if "_collect_" in name]
    assert arms and all(marks[h] < min(arms) for h in ("heldout_random", "heldout_interaction", "heldout_task"))
    for heldout in ("random", "interaction"):  # annotated: object masks and finger contact
        assert (out / "datasets" / f"heldout_{heldout}" / "meta" / "advcurio_annotations.npz").is_file()


def test_experiment_config_bad_input():
    with pytest.raises(ExperimentError, match="unknown preset"):
        ExperimentConfig(preset="huge").resolve()
    with pytest.raises(ExperimentError, match="sample_counts"):
        ExperimentConfig(preset="tiny", sample_counts=[0, 2]).resolve()
    with pytest.raises(ExperimentError, match="both"):
        ExperimentConfig(preset="tiny", domain_a_repo_id="local/x").resolve()


@pytest.mark.slow
def test_cli_bad_input_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "exp"
    proc = subprocess.run([*CMD[:-2], "--preset=huge", f"--output_dir={out}"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "unknown preset" in proc.stderr
    assert not out.exists()
    proc = subprocess.run(
        [*CMD, f"--output_dir={out}", "--domain_a_repo_id=local/a", f"--domain_a_root={tmp_path}"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "not a LeRobotDataset" in proc.stderr and not out.exists()


@pytest.mark.slow
def test_resume_with_other_settings_is_refused(tiny_four_arm, tmp_path):
    out = tiny_four_arm[0]
    proc = subprocess.run([*CMD, f"--output_dir={out}", "--finetune_steps=3"], capture_output=True, text=True)
    assert proc.returncode == 2 and "other settings" in proc.stderr


def test_readme_results_are_the_rendering_of_the_committed_metrics():
    """The four-arm table (docs/results.md) comes from docs/results/small/metrics.json, not from a keyboard."""
    from lerobot_advcurio.experiments.results_io import read_block
    from lerobot_advcurio.experiments.transfer.report import README_END, README_START, readme_results

    root = ROOT
    metrics = json.loads((root / "docs" / "results" / "small" / "metrics.json").read_text())
    block = read_block(root / "docs" / "results.md", README_START, README_END)
    assert block == readme_results(metrics).strip()
    assert metrics["preset"] == "small" and len(metrics["seeds"]) >= 3


def test_psnr_stays_finite_when_a_baseline_is_exact_on_some_frames():
    from lerobot_advcurio.experiments.transfer.prediction import psnr_from_mse

    assert psnr_from_mse([1e-2, 1e-2]) == pytest.approx(20.0)
    assert math.isfinite(psnr_from_mse([0.0, 1e-3]))


def test_readme_curiosity_checks_are_the_rendering_of_the_committed_metrics():
    from lerobot_advcurio.experiments.results_io import read_block
    from lerobot_advcurio.experiments.transfer.curiosity_checks import README_END, README_START, readme_block

    root = ROOT
    metrics = json.loads((root / "docs" / "results" / "curiosity_small" / "metrics.json").read_text())
    assert read_block(root / "docs" / "results.md", README_START, README_END) == readme_block(metrics).strip()


# ----------------------------------------------------------------------------------------------
# one experiment per output folder; no training outlives its experiment (no real training here)

# stands in for lerobot-train: writes its pid, then trains "forever"
_FAKE_TRAIN = (
    "import os, sys, time\nopen(sys.argv[1] + '.tmp', 'w').write(str(os.getpid()))\n"
    "os.replace(sys.argv[1] + '.tmp', sys.argv[1])\ntime.sleep(60)\n"
)
# an experiment-like parent: runs the fake training through run_lerobot_train (torch and LeRobot
# blocked: not needed, and the parent starts in a second)
_PARENT = """
import sys
sys.modules["torch"] = sys.modules["lerobot"] = None
from lerobot_advcurio.experiments import runner
from lerobot_advcurio.experiments.transfer import experiment as ex
fake, pid_file, out = sys.argv[1:4]
runner.lerobot_train_command = lambda: [sys.executable, fake, pid_file]
if out == "-":
    runner.run_lerobot_train(["--steps=1"])
else:  # a whole experiment whose first stage is that training
    runner.StageRunner.run_stage = lambda self, stage: runner.run_lerobot_train(["--steps=1"])
    ex.Experiment(ex.ExperimentConfig(preset="tiny", output_dir=out, progress=False)).run()
"""


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")  # dead; a zombie only waits for init to reap it


def _start_parent(tmp_path: Path, out: str) -> tuple[subprocess.Popen, int]:
    fake = tmp_path / "fake_train.py"
    fake.write_text(_FAKE_TRAIN)
    pid_file = tmp_path / "child.pid"
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    parent = subprocess.Popen(
        [sys.executable, "-c", _PARENT, str(fake), str(pid_file), out],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.time() + 30
    while not pid_file.exists() and parent.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    if not pid_file.exists():
        parent.kill()
        pytest.fail(f"the fake training never started: {parent.communicate()[0][-2000:]}")
    return parent, int(pid_file.read_text())


def _wait_gone(pid: int, seconds: float) -> bool:
    deadline = time.time() + seconds
    while not _gone(pid) and time.time() < deadline:
        time.sleep(0.05)
    return _gone(pid)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_training_child_dies_with_the_experiment(tmp_path, sig):
    parent, child = _start_parent(tmp_path, "-")
    try:
        assert not _gone(child)
        os.kill(parent.pid, sig)  # the experiment's pid only, not its process group
        parent.wait(timeout=10)
        assert _wait_gone(child, 5.0), f"lerobot-train (pid {child}) outlived its experiment killed by {sig.name}"
        if sig == signal.SIGTERM:  # passed on, waited for, then the experiment ends by it too
            assert parent.returncode == -signal.SIGTERM
    finally:
        if not _gone(child):
            os.kill(child, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()


@pytest.mark.slow
def test_a_second_experiment_on_a_busy_output_dir_is_refused(tmp_path, monkeypatch, capsys):
    import fcntl

    from lerobot_advcurio.cli.experiment import main

    out = tmp_path / "exp"
    out.mkdir()
    monkeypatch.setattr(
        StageRunner, "run_stage", lambda self, stage: pytest.fail(f"stage {stage.name} ran beside a running experiment")
    )
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT)  # what a running experiment holds
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(fd, f"{os.getpid()}\n".encode())
        with pytest.raises(SystemExit) as exited:
            main(["--preset=tiny", "--progress=false", f"--output_dir={out}"])
    finally:
        os.close(fd)
    err = capsys.readouterr().err
    assert exited.value.code == 2
    assert err.count("\n") == 1 and err.startswith("advcurio-experiment: error: "), err
    assert f"another advcurio-experiment is running in {out} (pid {os.getpid()})" in err
    assert [p.name for p in out.iterdir()] == [".lock"]  # nothing written


@pytest.mark.slow
def test_a_killed_experiment_frees_its_output_dir_and_its_training_holds_it_meanwhile(tmp_path, monkeypatch, capsys):
    import fcntl

    from lerobot_advcurio.cli.experiment import main

    out = tmp_path / "exp"
    parent, child = _start_parent(tmp_path, str(out))
    try:
        monkeypatch.setattr(
            StageRunner,
            "run_stage",
            lambda self, stage: pytest.fail(f"stage {stage.name} ran beside a running experiment"),
        )
        with pytest.raises(SystemExit) as exited:
            main(["--preset=tiny", "--progress=false", f"--output_dir={out}"])
        assert exited.value.code == 2
        assert f"is running in {out} (pid {parent.pid})" in capsys.readouterr().err
        # the training inherited the lock: it stays taken as long as any of them lives
        assert any(
            os.path.realpath(f"/proc/{child}/fd/{fd}") == str((out / ".lock").resolve())
            for fd in os.listdir(f"/proc/{child}/fd")
        )
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=10)
        assert _wait_gone(child, 5.0)
        fd = os.open(out / ".lock", os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free again: the kernel released it
        finally:
            os.close(fd)
    finally:
        if not _gone(child):
            os.kill(child, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()


# ----------------------------------------------------------------------------------------------
# errors inside the experiment are one line


def _fake_dataset(root: Path, features: dict) -> Path:
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps({"codebase_version": "v3.0", "features": features}))
    return root


@pytest.mark.slow
def test_domain_a_data_without_images_is_refused_at_config_resolution(tmp_path, monkeypatch, capsys):
    from lerobot_advcurio.cli.experiment import main
    from lerobot_advcurio.data.collect import dataset_features

    good = json.loads(json.dumps(dataset_features((48, 64), video=True)))
    no_images = _fake_dataset(tmp_path / "no_images", {k: v for k, v in good.items() if "images" not in k})
    cfg = {"preset": "tiny", "domain_a_repo_id": "local/a"}
    with pytest.raises(
        ExperimentError, match=r"has no 'observation.images.top' \(video or image of shape \[48, 64, 3\]\)"
    ):
        ExperimentConfig(**cfg, domain_a_root=str(no_images)).resolve()
    small = _fake_dataset(
        tmp_path / "small", {**good, "observation.images.top": {**good["observation.images.top"], "shape": [32, 32, 3]}}
    )
    with pytest.raises(ExperimentError, match=r"'observation.images.top' is video of shape \[32, 32, 3\]"):
        ExperimentConfig(**cfg, domain_a_root=str(small)).resolve()
    no_action = _fake_dataset(tmp_path / "no_action", {k: v for k, v in good.items() if k != "action"})
    with pytest.raises(ExperimentError, match="has no 'action'"):
        ExperimentConfig(**cfg, domain_a_root=str(no_action)).resolve()
    ExperimentConfig(**cfg, domain_a_root=str(_fake_dataset(tmp_path / "good", good))).resolve()

    monkeypatch.setattr(StageRunner, "run_stage", lambda self, stage: pytest.fail(f"stage {stage.name} ran"))
    out = tmp_path / "exp"
    with pytest.raises(SystemExit) as exited:
        main(
            [
                "--preset=tiny",
                "--progress=false",
                f"--output_dir={out}",
                "--domain_a_repo_id=local/a",
                f"--domain_a_root={no_images}",
            ]
        )
    err = capsys.readouterr().err
    assert exited.value.code == 2 and err.count("\n") == 1 and "observation.images.top" in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "error, code, words",
    [
        ("collection", 2, "refuses to touch"),
        ("enospc", 1, "no space left on device writing"),
        ("erofs", 1, "cannot write"),
    ],
    ids=["CollectionError", "ENOSPC", "EROFS"],
)
@pytest.mark.slow
def test_a_stage_error_is_one_line(tmp_path, monkeypatch, capsys, error, code, words):
    import errno

    from lerobot_advcurio.cli.experiment import main
    from lerobot_advcurio.data.collect import CollectionError
    from lerobot_advcurio.experiments.transfer.stages import collection

    out = tmp_path / "exp"
    where = out / "datasets" / "a_random.staging"

    def collect(ex, *args, **kwargs):
        if error == "collection":
            raise CollectionError(
                f"{where} holds files the collector did not write; it refuses to touch them: move them away"
            )
        no = errno.ENOSPC if error == "enospc" else errno.EROFS
        raise OSError(no, os.strerror(no), str(where / "episode_000000.npz"))

    monkeypatch.setattr(collection, "collect", collect)
    with pytest.raises(SystemExit) as exited:
        main(["--preset=tiny", "--progress=false", f"--output_dir={out}"])
    err = capsys.readouterr().err
    assert exited.value.code == code
    assert err.count("\n") == 1 and err.startswith("advcurio-experiment: error: ") and words in err, err
    assert str(where) in err  # names the path


@pytest.mark.slow
def test_the_stage_bar_counts_exactly_the_stages_that_run(tiny_four_arm):
    """The experiment's overall bar (and its ETA) is sized by planned_stages: the stages run() wrote."""
    out = tiny_four_arm[0]
    planned = Experiment(ExperimentConfig(preset="tiny", output_dir=str(out), progress=False)).planned_stages()
    assert sorted(planned) == sorted(p.stem for p in (out / "stages").glob("*.json"))
    assert len(planned) == len(set(planned)) and planned[-1] == "report"


@pytest.mark.slow
def test_an_evaluated_dataset_is_built_once_and_rebuilt_when_its_files_change(tiny_four_arm):
    from lerobot_advcurio.data.frames import dataset_windows, forget
    from lerobot_advcurio.policy.runner import load_policy

    out = tiny_four_arm[0]
    policy, _, _ = load_policy(out / "train" / "pretrain" / "checkpoints" / "last" / "pretrained_model")
    root = out / "datasets" / "heldout_random"
    forget(root)
    first = dataset_windows(policy.config, "local/advcurio_heldout_random", root)
    again = dataset_windows(policy.config, "local/advcurio_heldout_random", root)
    assert again[0] is first[0] and again[1] == first[1]
    info = root / "meta" / "info.json"
    os.utime(info, ns=(info.stat().st_atime_ns, info.stat().st_mtime_ns + 1_000_000))  # the dataset "changed"
    rebuilt = dataset_windows(policy.config, "local/advcurio_heldout_random", root)
    assert rebuilt[0] is not first[0] and rebuilt[1] == first[1]
    item, ref = rebuilt[0][rebuilt[1][0]], first[0][first[1][0]]
    assert all(torch.equal(item[k], ref[k]) for k in ref if isinstance(ref[k], torch.Tensor))
    forget(root)
