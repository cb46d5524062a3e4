"""lerobot-train's training run inside this process: the same result, without a process start.

``lerobot-train ARGS`` in a fresh process spends ~25 s before its first step on a tiny run
(importing torch and LeRobot, building the dataset, decoding its video on every sample, building
the policy). :func:`train` takes the same ARGS and runs the same training here, built from
LeRobot's own pieces in lerobot-train's order, so that the random streams are drawn in the same
sequence and the weights come out equal to float tolerance (a test compares them with a stock
``lerobot-train`` run):

- the arguments are parsed by LeRobot's parser into a ``TrainPipelineConfig`` (``--policy.path``,
  ``--config_path=.../train_config.json --resume=true`` and every other flag mean what they mean
  to lerobot-train) and validated by it;
- seeding (``set_seed``), the accelerate ``Accelerator`` (LeRobot's own ``make_accelerator``:
  device, precision and topology from the config), the dataset (``make_train_eval_datasets``),
  the policy (``make_policy``; a resume takes the checkpoint's weights), the processors
  (``make_pre_post_processors`` with lerobot-train's overrides), optimizer and scheduler
  (``make_optimizer_and_scheduler``), the resume state (``resume_before_prepare`` /
  ``resume_after_prepare``), the DataLoader and its sampler position (lerobot-train's
  ``make_dataloaders``), the update step (lerobot-train's own ``update_policy``) and the
  checkpoints (``save_checkpoint`` + ``update_last_checkpoint``:
  ``checkpoints/<step>/{pretrained_model,training_state}`` and the ``last`` link), so a
  checkpoint written here is a stock one: ``lerobot-train --policy.path`` and
  ``--config_path=... --resume=true`` take it, and this resumes theirs;
- one difference: the dataset's camera frames come from :mod:`lerobot_advcurio.data.frames`
  (decoded once per process, the samples equal to LeRobotDataset's).

What one process makes safe to repeat: LeRobot's logging setup is not called (it replaces the
root logger's handlers); the global random states and the cuDNN / TF32 switches that training sets
are restored afterwards (so a stage that trains leaves the experiment's own random streams as a
child process would have); accelerate's process-wide state is reset after each run, and nothing
of the run (policy, optimizer, data loader) stays referenced once it returns.

Not supported here (refused with the option's name; use lerobot-train): multi-process or remote
training, reward models, PEFT, streaming datasets, held-out eval splits, env evaluation during
training, tracking (``--trackio.enable=true``: LeRobot 0.7 tracks with trackio by default, this
process does not track), sample weighting, pushing to the hub.
"""

import contextlib
import logging
import random
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm


class TrainArgsError(ValueError):
    """lerobot-train's parser refused the arguments (the message has its error)."""


@contextlib.contextmanager
def _as_command_line(args: list[str]):
    """LeRobot's config parser reads ``sys.argv`` (and two module-level dicts it fills from a
    ``--config_path`` file): present ``args`` as lerobot-train's command line meanwhile."""
    from lerobot.configs import parser

    saved_argv = sys.argv
    saved = {name: dict(getattr(parser, name)) for name in ("_config_path_args", "_config_yaml_overrides")}
    sys.argv = ["lerobot-train", *args]
    for name in saved:
        getattr(parser, name).clear()
    try:
        yield
    finally:
        sys.argv = saved_argv
        for name, value in saved.items():
            getattr(parser, name).clear()
            getattr(parser, name).update(value)


_HELP_TEXTS: dict = {}


@contextlib.contextmanager
def _help_texts_looked_up_once():
    """draccus finds the help text of every config field by scanning its class's source again, at
    every parse: ~1 s of each parse of a ``TrainPipelineConfig``, more than a tiny fine-tune's
    own overhead. The lookup is a pure function of (class, field name), so while our parser runs
    it is answered from a process-wide memo (where draccus has no such function, nothing changes)."""
    try:
        from draccus.wrappers import docstring
    except ImportError:
        yield
        return
    lookup = getattr(docstring, "get_attribute_docstring", None)
    if lookup is None:
        yield
        return

    def memoised(cls, field_name):
        key = (cls, field_name)
        if key not in _HELP_TEXTS:
            _HELP_TEXTS[key] = lookup(cls, field_name)
        return _HELP_TEXTS[key]

    docstring.get_attribute_docstring = memoised
    try:
        yield
    finally:
        docstring.get_attribute_docstring = lookup


def parse_train_args(args: list[str]):
    """The validated ``TrainPipelineConfig`` that ``lerobot-train ARGS`` would train with."""
    import io

    from lerobot.configs import parser
    from lerobot.configs.train import TrainPipelineConfig

    from lerobot_advcurio.policy import configuration_advcurio  # noqa: F401  (registers --policy.type=advcurio)

    def config_of(cfg: TrainPipelineConfig):  # the parser takes the config class from this annotation
        return cfg

    wrapped = parser.wrap()(config_of)
    err = io.StringIO()
    # the dataset config's default video backend is probed at every parse; where torchcodec is installed
    # but cannot load, the probe logs a page-long traceback each time (the flags name the backend anyway)
    probe = logging.getLogger("lerobot.utils.import_utils")
    probe_level = probe.level
    probe.setLevel(logging.ERROR)
    with _as_command_line(list(args)), _help_texts_looked_up_once():
        try:
            with contextlib.redirect_stderr(err):
                cfg = wrapped()
            cfg.validate()
        except SystemExit as e:  # the parser exits on a bad flag: here, an error instead
            lines = [line for line in err.getvalue().splitlines() if line.strip()]
            raise TrainArgsError(
                f"lerobot-train refused its arguments ({lines[-1] if lines else f'exit {e.code}'}): {' '.join(args)}"
            ) from None
        finally:
            probe.setLevel(probe_level)
    return cfg


def _asked_for_tracking(args: list[str]) -> bool:
    """Whether ``args`` turn tracking on in so many words (trackio is on by default in LeRobot 0.7's
    config; a run that does not ask for it trains here untracked)."""
    flags = [a.split("=", 1)[1].strip().lower() for a in args if a.startswith("--trackio.enable=")]
    return bool(flags) and flags[-1] in ("true", "1", "yes")


def _unsupported(cfg, args: list[str]) -> list[str]:
    policy = cfg.policy
    checks = {
        "--job.target (remote)": cfg.job.is_remote,
        "--reward_model": cfg.is_reward_model_training,
        "--peft": cfg.peft is not None,
        "--dataset.streaming": cfg.dataset.streaming,
        "--dataset.eval_split": cfg.dataset.eval_split > 0 or cfg.eval_steps > 0,
        "--env (evaluation during training)": cfg.env is not None and cfg.env_eval_freq > 0,
        "--trackio.enable=true": _asked_for_tracking(args),
        "--sample_weighting": cfg.sample_weighting is not None,
        "--policy.push_to_hub": bool(getattr(policy, "push_to_hub", False)),
        "--save_checkpoint_to_hub": cfg.save_checkpoint_to_hub,
    }
    return [name for name, bad in checks.items() if bad]


@contextlib.contextmanager
def _restored_process_state():
    """Give back the global random states and the backend switches a training run changes."""
    py, np_state, cpu = random.getstate(), np.random.get_state(), torch.get_rng_state()
    cuda = torch.cuda.get_rng_state_all() if torch.cuda.is_available() and torch.cuda.is_initialized() else None
    flags = (torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark, torch.backends.cuda.matmul.allow_tf32)
    try:
        yield
    finally:
        random.setstate(py)
        np.random.set_state(np_state)
        torch.set_rng_state(cpu)
        if cuda is not None:
            torch.cuda.set_rng_state_all(cuda)
        (torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark, torch.backends.cuda.matmul.allow_tf32) = (
            flags
        )
        from accelerate.state import AcceleratorState, GradientState

        AcceleratorState._reset_state(reset_partial_state=True)  # the next run builds its own, as a new process would
        GradientState._reset_state()


def train(args: list[str], progress: bool = True, desc: str = "train") -> dict:
    """Run ``lerobot-train ARGS`` in this process (see the module docstring); a summary dict.

    ``progress``: a tqdm bar over the steps (rate and ETA), else silent.
    """
    cfg = parse_train_args(args)
    bad = _unsupported(cfg, args)
    if bad:
        raise NotImplementedError(f"in-process training does not support {', '.join(bad)}; run lerobot-train")
    from lerobot.distributed import make_accelerator

    with _restored_process_state():
        accelerator = make_accelerator(cfg)  # lerobot-train's own: device, precision, topology
        if accelerator.num_processes != 1:
            raise NotImplementedError(
                "in-process training runs one process; use torchrun --nproc_per_node=N -m lerobot.scripts.lerobot_train"
            )
        try:
            return _run(cfg, accelerator, progress, desc)
        finally:
            accelerator.free_memory()


def _run(cfg, accelerator, progress: bool, desc: str) -> dict:
    from lerobot.common.train_utils import (
        get_step_checkpoint_dir,
        resume_after_prepare,
        resume_before_prepare,
        save_checkpoint,
        should_save_checkpoint,
        update_last_checkpoint,
    )
    from lerobot.datasets.factory import make_train_eval_datasets
    from lerobot.distributed import ParallelDims, finalize_sharded_policy
    from lerobot.optim.factory import make_optimizer_and_scheduler
    from lerobot.policies import make_policy, make_pre_post_processors
    from lerobot.processor import rename_batch_keys, rename_stats
    from lerobot.scripts.lerobot_train import make_dataloaders, update_policy
    from lerobot.utils.constants import PRETRAINED_MODEL_DIR
    from lerobot.utils.logging_utils import AverageMeter, MetricsTracker
    from lerobot.utils.random_utils import set_seed
    from lerobot.utils.utils import cycle

    from lerobot_advcurio.data.frames import cached_frames_dataset

    started = time.perf_counter()
    # -- the order of lerobot-train's train(): each piece draws from the seeded streams in turn --
    parallel_dims = ParallelDims.from_config(cfg.parallelism, accelerator.num_processes, accelerator.device.type)
    if cfg.seed is not None:
        set_seed(cfg.seed, accelerator=accelerator)
    device = accelerator.device
    torch.backends.cudnn.deterministic = bool(cfg.cudnn_deterministic)
    torch.backends.cudnn.benchmark = not cfg.cudnn_deterministic
    if cfg.tf32 is not None:
        torch.backends.cuda.matmul.allow_tf32 = cfg.tf32
        torch.backends.cudnn.allow_tf32 = cfg.tf32

    dataset, eval_dataset = make_train_eval_datasets(cfg)
    dataset = cached_frames_dataset(dataset)
    # a resumed run takes its weights and processors from the checkpoint
    resume_dir = cfg.checkpoint_path / PRETRAINED_MODEL_DIR if cfg.resume and cfg.checkpoint_path else None
    active = cfg.trainable_config
    policy = make_policy(cfg=active, ds_meta=dataset.meta, rename_map=cfg.rename_map, pretrained_path=resume_dir)

    processors_from = resume_dir or active.pretrained_path
    stats = rename_stats(dataset.meta.stats, cfg.rename_map)
    kwargs: dict = {}
    if not processors_from or not cfg.resume:
        kwargs["dataset_stats"] = stats
    if processors_from is not None:
        features = {**policy.config.input_features, **policy.config.output_features}
        pre_over = {
            "device_processor": {"device": device.type},
            "normalizer_processor": {"features": features, "norm_map": policy.config.normalization_mapping},
            "rename_observations_processor": {"rename_map": cfg.rename_map},
        }
        post_over = {
            "unnormalizer_processor": {
                "features": policy.config.output_features,
                "norm_map": policy.config.normalization_mapping,
            }
        }
        if not cfg.resume:  # a resumed run keeps the checkpoint's statistics
            pre_over["normalizer_processor"]["stats"] = stats
            post_over["unnormalizer_processor"]["stats"] = stats
        if getattr(active, "use_relative_actions", False):
            pre_over["relative_actions_processor"] = {
                "enabled": True,
                "exclude_joints": getattr(active, "relative_exclude_joints", []),
                "action_names": getattr(active, "action_feature_names", None),
            }
            post_over["absolute_actions_processor"] = {"enabled": True}
        kwargs["preprocessor_overrides"], kwargs["postprocessor_overrides"] = pre_over, post_over
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=active,
        pretrained_path=processors_from,
        pretrained_revision=getattr(active, "pretrained_revision", None),
        **kwargs,
    )
    optimizer, lr_scheduler = make_optimizer_and_scheduler(cfg, policy)

    step = resume_before_prepare(cfg) if cfg.resume else 0  # the step and the random states
    start_step = step
    dataloader, _ = make_dataloaders(cfg, dataset, eval_dataset, step, parallel_dims)
    sampler = dataloader.sampler
    policy, optimizer, dataloader, lr_scheduler = accelerator.prepare(policy, optimizer, dataloader, lr_scheduler)
    finalize_sharded_policy(policy, parallel_dims)
    if cfg.resume:
        resume_after_prepare(cfg, accelerator, policy, optimizer, lr_scheduler, None)
        dataloader.set_epoch(sampler.state_dict()["epoch"])

    tracker = MetricsTracker(
        cfg.batch_size,
        dataset.num_frames,
        dataset.num_episodes,
        {
            "loss": AverageMeter("loss", ":.3f", reduction="mean"),
            "grad_norm": AverageMeter("grdn", ":.3f"),
            "lr": AverageMeter("lr", ":0.1e"),
            "update_s": AverageMeter("updt_s", ":.3f", reduction="max"),
            "dataloading_s": AverageMeter("data_s", ":.3f", reduction="max"),
        },
        initial_step=step,
        dp_world_size=parallel_dims.dp_world_size,
    )
    camera_keys = list(dataset.meta.camera_keys)
    dl_iter = cycle(dataloader)
    policy.train()
    bar = tqdm(
        total=cfg.steps, initial=step, desc=desc, unit="step", disable=not progress, leave=False, dynamic_ncols=True
    )
    last: dict = {}
    checkpoints: list[str] = []
    try:
        for _ in range(step, cfg.steps):
            t0 = time.perf_counter()
            batch = next(dl_iter)
            for key in camera_keys:
                if key in batch and batch[key].dtype == torch.uint8:
                    batch[key] = batch[key].to(dtype=torch.float32) / 255.0
            batch = preprocessor(rename_batch_keys(batch, cfg.rename_map))
            tracker.dataloading_s = time.perf_counter() - t0
            tracker, output = update_policy(
                tracker,
                policy,
                batch,
                optimizer,
                cfg.optimizer.grad_clip_norm,
                accelerator=accelerator,
                lr_scheduler=lr_scheduler,
            )
            step += 1
            tracker.step()
            bar.update(1)
            last = {k: float(v) for k, v in (output or {}).items() if isinstance(v, (int, float))}
            if cfg.log_freq > 0 and step % cfg.log_freq == 0:
                tracker.reduce_across_ranks()
                bar.set_postfix({k: f"{v:.4g}" for k, v in list(last.items())[:3]}, refresh=False)
                tracker.reset_averages()
            if cfg.save_checkpoint and should_save_checkpoint(step, cfg.save_freq, cfg.steps):
                where = get_step_checkpoint_dir(cfg.output_dir, cfg.steps, step)
                save_checkpoint(
                    checkpoint_dir=where,
                    step=step,
                    cfg=cfg,
                    policy=policy,
                    optimizer=optimizer,
                    scheduler=lr_scheduler,
                    preprocessor=preprocessor,
                    postprocessor=postprocessor,
                    accelerator=accelerator,
                )
                update_last_checkpoint(where)
                checkpoints.append(str(where))
    finally:
        bar.close()
        dl_iter.close()
    return {
        "output_dir": str(Path(cfg.output_dir)),
        "start_step": start_step,
        "steps": step,
        "checkpoints": checkpoints,
        "last": last,
        "seconds": time.perf_counter() - started,
    }


__all__ = ["TrainArgsError", "parse_train_args", "train"]
