"""Training stages: lerobot-train runs (the pretraining of M and D, the disagreement arm's ensemble,
every fine-tune), each resumed from its last checkpoint, in this process or as a child."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from lerobot_advcurio.experiments.runner import run_lerobot_train
from lerobot_advcurio.experiments.transfer.presets import cem_overrides


def train(ex, output_dir: Path, args: list[str], steps: int, name: str = "train") -> dict:
    """One ``lerobot-train ARGS`` run, resumed from its last checkpoint (a run killed before its first
    checkpoint starts over). In this process by default, else as a child process
    (``--subprocess_training``); either way LeRobot's training and stock checkpoints."""
    threads = _fixed_threads(ex, name)  # before anything is touched: fewer threads never train
    last = output_dir / "checkpoints" / "last" / "pretrained_model"
    step_file = output_dir / "checkpoints" / "last" / "training_state" / "training_step.json"
    done = json.loads(step_file.read_text())["step"] if step_file.is_file() else 0
    if done >= steps and (last / "model.safetensors").is_file():
        pass  # finished before the stage marker was written
    elif (last / "train_config.json").is_file():
        ex.say(f"[{name}] resuming from its step-{done} checkpoint")
        _record(ex, {"event": "training resumed", "stage": name, "from_step": done})
        _lerobot_train(ex, [f"--config_path={last / 'train_config.json'}", "--resume=true"], name)
    else:
        if output_dir.exists():  # died before the first checkpoint: start over
            ex.say(f"[{name}] no checkpoint from the interrupted run: starting over")
            _record(ex, {"event": "training restarted (no checkpoint)", "stage": name})
            shutil.rmtree(output_dir)
        _lerobot_train(ex, args + [f"--output_dir={output_dir}"], name)
    if not (last / "model.safetensors").is_file():
        raise RuntimeError(f"lerobot-train finished without a checkpoint at {last}")
    result = {"checkpoint": str(last)}
    if threads is not None:
        result["torch_threads"] = threads
    return result


def _record(ex, event: dict) -> None:
    runner = getattr(ex, "runner", None)
    if runner is not None:
        runner.record_event(event)


def _fixed_threads(ex, name: str) -> int | None:
    """The run's fixed training thread count (``--train_threads``), made this process's (in-process
    training) or None. A process that cannot have them raises :class:`ExperimentError` (one line)."""
    threads = getattr(ex.cfg, "train_threads", None)
    if threads is None or ex.cfg.subprocess_training:  # a child gets them through OMP_NUM_THREADS
        return threads
    from lerobot_advcurio.experiments.transfer.presets import ExperimentError
    from lerobot_advcurio.threads import ThreadsUnavailableError, require

    try:
        require(threads)
    except ThreadsUnavailableError as e:
        raise ExperimentError(f"[{name}] {e}") from None
    return threads


def _lerobot_train(ex, args: list[str], name: str) -> None:
    if ex.cfg.subprocess_training:
        run_lerobot_train(args, threads=getattr(ex.cfg, "train_threads", None))
    else:
        from lerobot_advcurio.policy.training import train as train_in_process

        train_in_process(args, progress=ex.cfg.progress, desc=name)


def pretrain(ex) -> dict:
    from lerobot_advcurio.data.frames import forget

    result = train(ex, ex.out / "train" / "pretrain", pretrain_args(ex), ex.p.pretrain_steps, "pretrain")
    forget(ex.dataset("a_random")[1])  # domain A's decoded frames: no later stage reads them
    return result


def pretrain_ensemble(ex) -> dict:
    """The disagreement arm's ensemble: M's pretraining with ``ensemble_size`` predictors, for
    ``ensemble_steps`` steps (with its scheduled-sampling decay scaled to them, so that its rollouts
    are trained closed-loop by the end like M's)."""
    steps = ex.p.ensemble_steps or ex.p.pretrain_steps
    return train(
        ex,
        ex.out / "train" / "pretrain_ensemble",
        pretrain_args(ex, steps) + [f"--policy.ensemble_size={ex.p.ensemble_size}"],
        steps,
        "pretrain_ensemble",
    )


def pretrain_args(ex, steps: int | None = None) -> list[str]:
    from lerobot_advcurio.data.lerobot_io import video_backend

    p = ex.p
    steps = steps or p.pretrain_steps
    schedule_k = p.scheduled_sampling_k * steps / p.pretrain_steps
    repo_id, root = ex.dataset("a_random")
    return [
        "--policy.type=advcurio",
        f"--policy.preset={p.model_preset}",
        f"--policy.device={ex.cfg.device}",
        "--policy.push_to_hub=false",
        f"--policy.scheduled_sampling_k={schedule_k}",
        *[f"--policy.{k}={str(v).lower()}" for k, v in cem_overrides(p).items() if v is not None],
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--dataset.video_backend={video_backend()}",
        f"--steps={steps}",
        f"--batch_size={p.pretrain_batch_size}",
        f"--save_freq={max(1, steps // 4)}",
        f"--log_freq={max(1, steps // 10)}",
        "--num_workers=0",
        "--trackio.enable=false",
        f"--seed={ex.cfg.pretrain_seed}",
    ]


def finetune_args(
    ex,
    dataset: tuple[str, Path],
    episodes: int,
    steps: int,
    seed: int,
    save_freq: int | None = None,
    schedule: list[str] = (),
) -> list[str]:
    """A fine-tune of the pretrained model on the first ``episodes`` episodes of ``dataset``
    (repo id, root): the same flags for every arm and run but the data and seed; ``schedule`` are
    extra optimizer flags placed first (``decisive.cosine_args``), ``save_freq`` defaults to the end."""
    from lerobot_advcurio.data.lerobot_io import video_backend

    repo_id, root = dataset
    return [
        *schedule,
        f"--policy.path={ex.pretrained()}",
        f"--policy.device={ex.cfg.device}",
        "--policy.push_to_hub=false",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--dataset.video_backend={video_backend()}",
        f"--dataset.episodes=[{','.join(str(i) for i in range(episodes))}]",
        f"--steps={steps}",
        f"--batch_size={ex.p.finetune_batch_size}",
        f"--save_freq={save_freq or steps}",
        f"--log_freq={max(1, steps // 5)}",
        "--num_workers=0",
        "--trackio.enable=false",
        f"--seed={seed}",
    ]
