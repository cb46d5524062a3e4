"""The domain-transfer experiment, end to end (the paper's "online training" procedure, steps 1-4),
with the rules of a fair comparison fixed before any arm collects.

1. Domain A: random sim data (or an existing dataset, e.g. converted RoboNet), then joint
   pretraining of the predictor M and the discriminator D with LeRobot's training entry point;
   a K-member predictor ensemble is pretrained the same way for the ``disagreement`` arm.
2. Held-out domain-B sets, made once from seeds disjoint from every arm and before any arm
   collects (``HELDOUT_SEEDS``): ``random`` (random episodes), ``interaction`` (scripted grasps
   and pushes) and ``task`` (the pretrained model's push-to-goal rollouts), the first two with
   object masks and finger contact (``data.annotations``). The push task is calibrated on
   validation scenes (``VALIDATION_TASK_SEED``) so that the pretrained model alone solves some
   of it; held-out sets never choose a setting.
3. Domain B, per seed: ``n_max`` episodes per arm (``ARMS``: random, curious, curious_online,
   disagreement) from the same episode seeds (same initial scenes), then per N in
   ``sample_counts`` the same fine-tune of the pretrained model on each arm's first N episodes.
4. Every model on every held-out set (full-frame, object-pixel and contact-window L2, PSNR,
   SSIM, per step) and, for the largest N, the calibrated push-to-goal control. The oracle check
   (does D's realism track M's true error?) runs on the pretrained model and on the online arm's
   last refit.

Every stage writes its outputs under ``output_dir`` (paths in ``experiments.transfer.layout``) and a
marker ``stages/<name>.json`` (with its wall time) when it completes; a rerun skips completed
stages, so a killed experiment resumes where it stopped (collections resume from their staged
episodes, training from its last checkpoint).

Training (the pretraining and every fine-tune) runs lerobot-train's pipeline in this process
(``policy.training``: the weights and checkpoints of a stock ``lerobot-train`` run), and every
dataset's frames are decoded once for all the runs and evaluations that read it (``data.frames``);
``--subprocess_training=true`` starts the stock ``lerobot-train`` CLI for each run instead.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from lerobot_advcurio.experiments.results_io import jsonable, mean_se, write_json
from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.layout import ARMS, HELDOUT_SETS
from lerobot_advcurio.sim.spec import IMAGE_SIZE

B_SEED_BASE = 100_000  # domain-B arm collection seeds: B_SEED_BASE + 1000 * seed + episode
# held-out domain-B sets: disjoint from every arm's seeds and from each other (< 10_000 episodes each)
HELDOUT_SEEDS = {"random": 900_000, "interaction": 910_000, "task": 920_000}
CONTROL_SEED = HELDOUT_SEEDS["random"]
CONTROL_TASK_SEED = 700_000  # push-to-goal task scenes: CONTROL_TASK_SEED + 1000 * seed + task
VALIDATION_TASK_SEED = 950_000  # the scenes that calibrate the push task (never evaluated on)
DOMAIN_A_HELDOUT_SEED = 500_000  # held-out domain-A episodes (domain A collects from seed 0)
CALIBRATION_BAND = (0.2, 0.6)  # pretrained-only success wanted from the calibrated push task
# What domain-A data must hold to pretrain the model that is then fine-tuned on the domain-B sim data
# (collected at 48 x 64 with the sim's 5-D state and action: see Experiment.collect)
DOMAIN_A_FEATURES = {
    "observation.images.top": (("video", "image"), (48, 64, 3)),
    "observation.state": (("float32",), (5,)),
    "action": (("float32",), (5,)),
}
LOCK_NAME = ".lock"  # <output_dir>/.lock: held (flock) by the one experiment running there
LOCK_GRACE_S = 10.0  # how long a new run waits for a lock still held by the children of a dead run


class ExperimentError(ValueError):
    """Bad experiment input; the message says what to fix."""


@dataclass(frozen=True)
class ExperimentPreset:
    """The size of one experiment (see ``EXPERIMENT_PRESETS``)."""

    model_preset: str
    domain_a_episodes: int
    pretrain_steps: int
    pretrain_batch_size: int
    scheduled_sampling_k: float
    n_max: int
    sample_counts: tuple[int, ...]
    control_episodes: int
    finetune_steps: int
    finetune_batch_size: int
    seeds: tuple[int, ...]
    episode_length: int
    cem_samples: int
    cem_iterations: int
    cem_elites: int
    replan_interval: int
    cem_bf16: bool | None  # None: where the CPU or GPU computes bf16 natively (emulated bf16 is slower)
    control_tasks: int
    control_steps: int  # the longest push-task episode the calibration may pick
    heldout_episodes: int = 2  # episodes of the interaction and task held-out sets (random: control_episodes)
    ensemble_size: int = 4  # predictors of the disagreement arm's ensemble (MAX's K)
    online_every: int = 2  # curious_online: refit M and D every this many episodes
    online_steps: int = 10  # training steps per refit
    control_distances: tuple[float, ...] = (0.04, 0.06)  # push distances the calibration tries, easiest first
    validation_tasks: int = 2  # validation scenes per calibration candidate
    oracle_replans: int = 2
    oracle_candidates: int = 4
    ensemble_steps: int | None = None  # the ensemble's pretraining steps (None: pretrain_steps, like M)
    eval_stride: int = 1  # held-out windows start every this many frames (the same for every model)


EXPERIMENT_PRESETS: dict[str, ExperimentPreset] = {
    # A test runs this: every stage, minutes on 2 cores; the numbers mean nothing.
    "tiny": ExperimentPreset(
        model_preset="tiny",
        domain_a_episodes=6,
        pretrain_steps=40,
        pretrain_batch_size=4,
        scheduled_sampling_k=20.0,
        n_max=2,
        sample_counts=(1, 2),
        control_episodes=2,
        finetune_steps=10,
        finetune_batch_size=4,
        seeds=(0,),
        episode_length=14,
        cem_samples=16,
        cem_iterations=2,
        cem_elites=4,
        replan_interval=4,
        cem_bf16=False,
        control_tasks=2,
        control_steps=4,
        heldout_episodes=2,
        ensemble_size=2,
        online_every=1,
        online_steps=2,
        control_distances=(0.04, 0.06),
        validation_tasks=2,
        oracle_replans=2,
        oracle_candidates=4,
    ),
    # The committed results: every stage at a scale 2 CPU cores finish in about 100 minutes.
    "small": ExperimentPreset(
        model_preset="small",
        domain_a_episodes=150,
        pretrain_steps=600,
        pretrain_batch_size=8,
        scheduled_sampling_k=90.0,
        n_max=10,
        sample_counts=(5, 10),
        control_episodes=8,
        finetune_steps=25,
        finetune_batch_size=8,
        seeds=(0, 1, 2, 3, 4),
        episode_length=30,
        cem_samples=32,
        cem_iterations=2,
        cem_elites=6,
        replan_interval=4,
        cem_bf16=None,
        control_tasks=20,
        control_steps=8,
        heldout_episodes=8,
        ensemble_size=4,
        online_every=3,
        online_steps=20,
        control_distances=(0.04, 0.06, 0.08),
        validation_tasks=10,
        oracle_replans=4,
        oracle_candidates=12,
        ensemble_steps=100,
        eval_stride=2,
    ),
    # ./run.sh main: a first run of every stage on 2 CPU cores in minutes (7 on a fast VM); its numbers
    # are a preview (one seed, one N), the committed results come from `small`.
    "quick": ExperimentPreset(
        model_preset="small",
        domain_a_episodes=60,
        pretrain_steps=150,
        pretrain_batch_size=8,
        scheduled_sampling_k=22.5,
        n_max=4,
        sample_counts=(4,),
        control_episodes=4,
        finetune_steps=20,
        finetune_batch_size=8,
        seeds=(0,),
        episode_length=30,
        cem_samples=24,
        cem_iterations=2,
        cem_elites=4,
        replan_interval=4,
        cem_bf16=None,
        control_tasks=8,
        control_steps=8,
        heldout_episodes=4,
        ensemble_size=2,
        online_every=2,
        online_steps=10,
        control_distances=(0.04, 0.06, 0.08),
        validation_tasks=6,
        oracle_replans=4,
        oracle_candidates=8,
        ensemble_steps=50,
        eval_stride=2,
    ),
    # The paper's scale (650 trajectories x 30 steps per policy, RoboNet-size model): for a GPU.
    "paper": ExperimentPreset(
        model_preset="paper",
        domain_a_episodes=2000,
        pretrain_steps=20000,
        pretrain_batch_size=16,
        scheduled_sampling_k=900.0,
        n_max=650,
        sample_counts=(50, 100, 200, 400, 650),
        control_episodes=100,
        finetune_steps=2000,
        finetune_batch_size=16,
        seeds=(0, 1, 2),
        episode_length=30,
        cem_samples=200,
        cem_iterations=3,
        cem_elites=10,
        replan_interval=2,
        cem_bf16=False,
        control_tasks=50,
        control_steps=20,
        heldout_episodes=100,
        ensemble_size=4,
        online_every=50,
        online_steps=500,
        control_distances=(0.04, 0.05, 0.06, 0.08),
        validation_tasks=20,
        oracle_replans=32,
        oracle_candidates=16,
    ),
}


@dataclass
class ExperimentConfig:
    """``advcurio-experiment`` settings.

    Args:
        preset: ``tiny`` (a test: minutes), ``small`` (2 CPU cores, under an hour; the README's
            results) or ``paper`` (the paper's scale, for a GPU).
        output_dir: everything goes here; rerunning with the same folder resumes.
        seeds: override the preset's seeds (each seed repeats steps 2-4).
        sample_counts: override the preset's N values (episodes per arm used for fine-tuning).
        pretrain_steps / finetune_steps: override the preset's training steps.
        domain_a_repo_id / domain_a_root: pretrain on this existing LeRobotDataset (e.g. from
            ``advcurio-convert-robonet``) instead of collecting domain-A sim data.
        device: torch device for training, collection and evaluation (``cuda`` on a GPU).
        progress: tqdm progress bars (per training step, with an ETA; per collected episode).
        design: ``arms`` (the four arms at every N, three held-out sets, control, oracle) or
            ``decisive`` (the pre-registered curious-vs-random comparison at one N, with its
            sanity row and a fine-tune budget chosen on validation data: ``transfer.decisive``;
            presets ``tiny``, ``quick``, ``small``).
        preregistration: with ``--design=decisive``, write the run's pre-registration to this file
            and exit (commit it before the run).
        subprocess_training: run each pretraining / fine-tune as its own ``lerobot-train`` process
            (the stock CLI). By default they run in this process, built from lerobot-train's own
            pieces (``policy.training``): the same weights and the same stock checkpoints,
            without a process start, and with each dataset's frames decoded once.
    """

    preset: str = "small"
    output_dir: str = "outputs/experiment"
    seeds: list[int] | None = None
    sample_counts: list[int] | None = None
    pretrain_steps: int | None = None
    finetune_steps: int | None = None
    domain_a_repo_id: str | None = None
    domain_a_root: str | None = None
    device: str = "cpu"
    progress: bool = True
    subprocess_training: bool = False
    design: str = "arms"
    preregistration: str | None = None

    def resolve(self) -> ExperimentPreset:
        """The preset with this config's overrides, validated."""
        if self.preset not in EXPERIMENT_PRESETS:
            raise ExperimentError(f"unknown preset {self.preset!r}; valid presets: {', '.join(EXPERIMENT_PRESETS)}")
        p = EXPERIMENT_PRESETS[self.preset]
        over: dict = {}
        if self.seeds is not None:
            over["seeds"] = tuple(int(s) for s in self.seeds)
        if self.sample_counts is not None:
            counts = tuple(sorted({int(n) for n in self.sample_counts}))
            over["sample_counts"] = counts
            over["n_max"] = max(counts) if counts else 0
        if self.pretrain_steps is not None:
            over["pretrain_steps"] = int(self.pretrain_steps)
        if self.finetune_steps is not None:
            over["finetune_steps"] = int(self.finetune_steps)
        p = dataclasses.replace(p, **over)
        if not p.seeds or len(set(p.seeds)) != len(p.seeds) or min(p.seeds) < 0:
            raise ExperimentError(f"--seeds must be distinct non-negative integers, got {list(p.seeds)}")
        if not p.sample_counts or min(p.sample_counts) < 1:
            raise ExperimentError(f"--sample_counts must be positive integers, got {list(p.sample_counts)}")
        for name in ("pretrain_steps", "finetune_steps"):
            if getattr(p, name) < 1:
                raise ExperimentError(f"--{name} must be >= 1, got {getattr(p, name)}")
        if (self.domain_a_repo_id is None) != (self.domain_a_root is None):
            raise ExperimentError("give both --domain_a_repo_id and --domain_a_root (an existing dataset), or neither")
        if self.domain_a_root is not None and not (Path(self.domain_a_root) / "meta" / "info.json").is_file():
            raise ExperimentError(f"--domain_a_root {self.domain_a_root} is not a LeRobotDataset (no meta/info.json)")
        if self.domain_a_root is not None:
            check_domain_a_features(Path(self.domain_a_root))
        return p


def check_domain_a_features(root: Path) -> None:
    """Raise :class:`ExperimentError` unless the dataset at ``root`` has ``DOMAIN_A_FEATURES``."""
    info = root / "meta" / "info.json"
    try:
        features = json.loads(info.read_text())["features"]
        if not isinstance(features, dict):
            raise TypeError("features is not a mapping")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ExperimentError(
            f"--domain_a_root {root}: cannot read the features of {info} ({e}); point it at a LeRobotDataset"
        ) from None
    for key, (dtypes, shape) in DOMAIN_A_FEATURES.items():
        want = f"{' or '.join(dtypes)} of shape {list(shape)}"
        ft = features.get(key)
        if not isinstance(ft, dict):
            raise ExperimentError(
                f"--domain_a_root {root} has no {key!r} ({want}); it has {', '.join(sorted(features))}. "
                "Pretraining needs camera images, state and action: convert RoboNet with advcurio-convert-robonet "
                "or collect with advcurio-collect --image_size=[48,64]"
            )
        got_shape = [int(v) for v in ft.get("shape", ())] if isinstance(ft.get("shape"), (list, tuple)) else None
        if ft.get("dtype") not in dtypes or got_shape != list(shape):
            raise ExperimentError(
                f"--domain_a_root {root}: {key!r} is {ft.get('dtype')} of shape {got_shape}, the experiment needs "
                f"{want} (the domain-B data it is fine-tuned on)"
            )


def arm_budgets(p: ExperimentPreset) -> dict[str, dict]:
    """What each arm gets: the same episodes, seeds and fine-tune for every arm (asserted)."""
    budgets = {
        arm: {
            "episodes_per_seed": p.n_max,
            "episode_length": p.episode_length,
            "episode_seeds": {s: [B_SEED_BASE + 1000 * s, B_SEED_BASE + 1000 * s + p.n_max - 1] for s in p.seeds},
            "sample_counts": list(p.sample_counts),
            "finetune_steps": p.finetune_steps,
            "finetune_batch_size": p.finetune_batch_size,
            "seeds": list(p.seeds),
        }
        for arm in ARMS
    }
    assert all(budgets[arm] == budgets["random"] for arm in ARMS), "every arm must get the same budget"
    return budgets


def heldout_seed_ranges(p: ExperimentPreset) -> dict[str, list[int]]:
    """First and last episode seed of every held-out set, arm collection and task range (for the
    report, and for the test that they are disjoint)."""
    ranges = {
        f"heldout_{name}": [seed, seed + (p.control_episodes if name == "random" else p.heldout_episodes) - 1]
        for name, seed in HELDOUT_SEEDS.items()
    }
    for s in p.seeds:
        ranges[f"arms_seed{s}"] = [B_SEED_BASE + 1000 * s, B_SEED_BASE + 1000 * s + p.n_max - 1]
        ranges[f"control_tasks_seed{s}"] = [
            CONTROL_TASK_SEED + 1000 * s,
            CONTROL_TASK_SEED + 1000 * s + p.control_tasks - 1,
        ]
    ranges["validation_tasks"] = [VALIDATION_TASK_SEED, VALIDATION_TASK_SEED + p.validation_tasks - 1]
    return ranges


# ----------------------------------------------------------------------------------------------
# Stages


class Experiment:
    """Runs the stages in order; see the module docstring."""

    def __init__(self, cfg: ExperimentConfig):
        self.cfg = cfg
        self.p = cfg.resolve()
        self.out = Path(cfg.output_dir)
        self.stages_dir = self.out / "stages"
        self.timings: dict[str, float] = {}
        self.log_lines: list[str] = []

    # -- bookkeeping --------------------------------------------------------------------------
    def _check_settings(self) -> None:
        """A resumed experiment must use the settings it started with."""
        settings = {
            "preset": self.cfg.preset,
            **jsonable(dataclasses.asdict(self.p)),
            "domain_a_repo_id": self.cfg.domain_a_repo_id,
            "domain_a_root": self.cfg.domain_a_root,
        }
        path = self.out / "settings.json"
        if path.exists():
            old = json.loads(path.read_text())
            if old != settings:
                diff = {k: (old.get(k), v) for k, v in settings.items() if old.get(k) != v}
                raise ExperimentError(
                    f"{self.out} holds an experiment with other settings (theirs, yours): {diff}; "
                    "use another --output_dir"
                )
        else:
            self.out.mkdir(parents=True, exist_ok=True)
            write_json(path, settings)
        self.settings = settings

    def stage(self, name: str, fn, summary) -> dict:
        marker = self.stages_dir / f"{name}.json"
        if marker.exists():
            result = json.loads(marker.read_text())
            self.timings[name] = result["seconds"]
            self._say(f"[{name}] done earlier ({result['seconds']:.0f} s): skipped")
            self._advance(name)
            return result
        t0 = time.perf_counter()
        result = fn() or {}
        result["seconds"] = time.perf_counter() - t0
        write_json(marker, result)
        self.timings[name] = result["seconds"]
        self._say(f"[{name}] {summary(result)} ({result['seconds']:.0f} s)")
        self._advance(name)
        return result

    def _advance(self, name: str) -> None:
        bar = getattr(self, "_bar", None)
        if bar is not None:
            bar.set_postfix_str(name, refresh=False)
            bar.update(1)

    def _say(self, line: str) -> None:
        self.log_lines.append(line)
        bar = getattr(self, "_bar", None)
        if bar is not None and not bar.disable:
            bar.write(line)  # above the bars, which stay at the bottom
        else:
            print(line, flush=True)

    # -- paths --------------------------------------------------------------------------------
    def dataset(self, name: str, seed: int | None = None) -> tuple[str, Path]:
        if name == "a_random" and self.cfg.domain_a_root is not None:
            return self.cfg.domain_a_repo_id, Path(self.cfg.domain_a_root)
        folder = self.out / "datasets" if seed is None else self.out / f"seed_{seed}" / "datasets"
        suffix = "" if seed is None else f"_s{seed}"
        return f"local/advcurio_{name}{suffix}", folder / name

    def pretrained(self) -> Path:
        return self.out / "train" / "pretrain" / "checkpoints" / "last" / "pretrained_model"

    def ensemble_pretrained(self) -> Path:
        """The disagreement arm's K-predictor ensemble, pretrained like M on domain A."""
        return self.out / "train" / "pretrain_ensemble" / "checkpoints" / "last" / "pretrained_model"

    def refits_folder(self, seed: int) -> Path:
        """The online arm's refit checkpoints (``<dataset root>.refits``, see ``policy.online``)."""
        root = self.dataset("b_curious_online", seed)[1]
        return root.with_name(root.name + ".refits")

    def finetuned(self, seed: int, arm: str, n: int) -> Path:
        return layout.finetune_checkpoint(self.out, seed, arm, n)

    # -- stage bodies -------------------------------------------------------------------------
    def collect(
        self,
        name: str,
        domain: str,
        policy: str,
        episodes: int,
        first_episode_seed: int,
        run_seed: int | None = None,
        annotations: bool = False,
    ) -> dict:
        """``episodes`` episodes of ``policy`` (``random``, ``scripted``, ``task``, or an arm) from
        episode seeds ``first_episode_seed + i`` into dataset ``name`` (of experiment seed
        ``run_seed``, None for the shared datasets); planning time and replans are recorded."""
        from lerobot_advcurio.data.collect import CollectionSpec, checkpoint_id, collect
        from lerobot_advcurio.sim.domains import get_domain
        from lerobot_advcurio.sim.env import BinArmEnv

        repo_id, root = self.dataset(name, run_seed)
        env = BinArmEnv(domain=domain, image_size=IMAGE_SIZE, episode_length=self.p.episode_length)
        refit, planner = None, None
        try:
            if policy == "random":
                from lerobot_advcurio.data.random_policy import RandomPolicy

                actor, policy_id = RandomPolicy(seed=first_episode_seed), "random"
            elif policy == "scripted":
                from lerobot_advcurio.data.scripted_policy import InteractionPolicies

                actor, policy_id = InteractionPolicies([env], seed=first_episode_seed), "scripted"
            else:
                from lerobot_advcurio.policy.runner import EnvPolicy

                checkpoint = self.ensemble_pretrained() if policy == "disagreement" else self.pretrained()
                overrides = self._cem_overrides()
                if policy == "disagreement":
                    overrides["planning_objective"] = "disagreement"
                if policy == "task":
                    overrides["planning_objective"] = "goal_distance"
                actor = EnvPolicy.from_checkpoint(
                    checkpoint, device=self.cfg.device, task=get_domain(domain).task, **overrides
                )
                planner = actor.policy
                policy_id = f"{policy}:{checkpoint_id(checkpoint)}"
                if policy == "curious_online":
                    from lerobot_advcurio.policy.online import OnlineRefit

                    refit = OnlineRefit(
                        actor,
                        every=self.p.online_every,
                        steps=self.p.online_steps,
                        batch_size=self.p.finetune_batch_size,
                        seed=first_episode_seed,
                        source=checkpoint,
                        progress=self.cfg.progress,
                    )
                if policy == "task":
                    from lerobot_advcurio.experiments.transfer.control import GoalPerEpisode

                    calibration = json.loads(layout.calibration_file(self.out).read_text())
                    actor = GoalPerEpisode(actor, env, calibration["distance_m"])
                    policy_id += f":push{calibration['distance_m']}"
            spec = CollectionSpec(
                domain=domain,
                policy=policy_id,
                seed=first_episode_seed,
                image_size=IMAGE_SIZE,
                video=True,
                episode_length=self.p.episode_length,
                autograsp=True,
                repo_id=repo_id,
                online_update_every=self.p.online_every if refit is not None else 0,
                online_update_steps=self.p.online_steps if refit is not None else 0,
                heldout_annotations=annotations,
            )
            timer = _PlanTimer(planner)
            with timer:
                summary = collect(
                    env, actor, spec, root, episodes, resume=True, progress=self.cfg.progress, refit=refit
                )
        finally:
            env.close()
        out = {
            "root": str(root),
            "repo_id": repo_id,
            "episodes": episodes,
            "seed": first_episode_seed,
            "grasp_fraction": summary.get("grasp_fraction"),
            "planning_s": timer.seconds,
            "replans": timer.calls,
        }
        for key in ("refits", "refit_steps", "refit_seconds"):
            if key in summary:
                out[key] = summary[key]
        return out

    def collect_arm(self, seed: int, arm: str) -> dict:
        """An arm's domain-B collection for ``seed`` and its compute record (``layout.compute_file``).

        Planning time and replans count the episodes collected by this call (a collection resumed
        after a kill times only the rest; the time per replan stays comparable); FLOPs per replan
        are counted on one replan of the arm's planner."""
        flops = self.replan_flops(arm) if arm != "random" else None
        t0 = time.perf_counter()
        result = self.collect(
            f"b_{arm}", "B", arm, self.p.n_max, first_episode_seed=B_SEED_BASE + 1000 * seed, run_seed=seed
        )
        compute = {
            "collect_s": time.perf_counter() - t0,
            "planning_s": result["planning_s"],
            "replans": result["replans"],
            "flops_per_replan": flops,
            "refit_s": result.get("refit_seconds"),
            "refits": result.get("refits"),
        }
        write_json(layout.compute_file(self.out, seed, arm), compute)
        return {**result, "compute": str(layout.compute_file(self.out, seed, arm))}

    def replan_flops(self, arm: str) -> float:
        """FLOPs of one replan of ``arm``'s planner (convolutions and matmuls, torch's counter) from a
        domain-B start frame; scored in one thread, which the counter sees (the scores are the same)."""
        import torch
        from torch.utils.flop_counter import FlopCounterMode

        from lerobot_advcurio.policy.runner import EnvPolicy
        from lerobot_advcurio.sim.env import BinArmEnv

        checkpoint = self.ensemble_pretrained() if arm == "disagreement" else self.pretrained()
        overrides = {**self._cem_overrides(), "cem_workers": 1}
        if arm == "disagreement":
            overrides["planning_objective"] = "disagreement"
        actor = EnvPolicy.from_checkpoint(checkpoint, device=self.cfg.device, **overrides)
        env = BinArmEnv(domain="B", image_size=IMAGE_SIZE, episode_length=self.p.episode_length)
        try:
            obs, _ = env.reset(seed=HELDOUT_SEEDS["random"])
            actor.reset(seed=0)
            # the first action is one replan; FlopCounterMode cannot see through spectral norm under
            # inference mode (EnvPolicy's own call): no_grad instead
            with torch.random.fork_rng(), torch.no_grad(), FlopCounterMode(display=False) as counter:
                actor.policy.select_action(actor._batch(obs))
            return float(counter.get_total_flops())
        finally:
            env.close()

    def _cem_overrides(self) -> dict:
        from lerobot_advcurio.planning.cem import CEMConfig

        p = self.p
        # The planner's sampling settings are the planner's defaults (visual_foresight's: start from the
        # random-collection spread, execute the best candidate), set here so a checkpoint trained with
        # other values plans the same way.
        return {
            "cem_samples": p.cem_samples,
            "cem_iterations": p.cem_iterations,
            "cem_elites": p.cem_elites,
            "replan_interval": p.replan_interval,
            "cem_bf16": p.cem_bf16,
            "cem_init_std": CEMConfig.init_std,
            "cem_execute": CEMConfig.execute,
        }

    def train(self, output_dir: Path, args: list[str], steps: int, name: str = "train") -> dict:
        """One ``lerobot-train ARGS`` run, resumed from its last checkpoint (a run killed before its
        first checkpoint starts over). In this process by default, else as a child process
        (``--subprocess_training``); either way LeRobot's training and stock checkpoints."""
        last = output_dir / "checkpoints" / "last" / "pretrained_model"
        step_file = output_dir / "checkpoints" / "last" / "training_state" / "training_step.json"
        done = json.loads(step_file.read_text())["step"] if step_file.is_file() else 0
        if done >= steps and (last / "model.safetensors").is_file():
            pass  # finished before the stage marker was written
        elif (last / "train_config.json").is_file():
            self._say(f"[{name}] resuming from its step-{done} checkpoint")
            self._lerobot_train([f"--config_path={last / 'train_config.json'}", "--resume=true"], name)
        else:
            if output_dir.exists():  # died before the first checkpoint: start over
                self._say(f"[{name}] no checkpoint from the interrupted run: starting over")
                shutil.rmtree(output_dir)
            self._lerobot_train(args + [f"--output_dir={output_dir}"], name)
        if not (last / "model.safetensors").is_file():
            raise RuntimeError(f"lerobot-train finished without a checkpoint at {last}")
        return {"checkpoint": str(last)}

    def _lerobot_train(self, args: list[str], name: str) -> None:
        if self.cfg.subprocess_training:
            run_lerobot_train(args)
        else:
            from lerobot_advcurio.policy.training import train

            train(args, progress=self.cfg.progress, desc=name)

    def pretrain(self) -> dict:
        from lerobot_advcurio.data.frames import forget

        result = self.train(self.out / "train" / "pretrain", self.pretrain_args(), self.p.pretrain_steps, "pretrain")
        forget(self.dataset("a_random")[1])  # domain A's decoded frames: no later stage reads them
        return result

    def pretrain_ensemble(self) -> dict:
        """The disagreement arm's ensemble: M's pretraining with ``ensemble_size`` predictors, for
        ``ensemble_steps`` steps (with its scheduled-sampling decay scaled to them, so that its
        rollouts are trained closed-loop by the end like M's)."""
        steps = self.p.ensemble_steps or self.p.pretrain_steps
        return self.train(
            self.out / "train" / "pretrain_ensemble",
            self.pretrain_args(steps) + [f"--policy.ensemble_size={self.p.ensemble_size}"],
            steps,
            "pretrain_ensemble",
        )

    def pretrain_args(self, steps: int | None = None) -> list[str]:
        from lerobot_advcurio.data.lerobot_io import video_backend

        p = self.p
        steps = steps or p.pretrain_steps
        schedule_k = p.scheduled_sampling_k * steps / p.pretrain_steps
        repo_id, root = self.dataset("a_random")
        return [
            "--policy.type=advcurio",
            f"--policy.preset={p.model_preset}",
            f"--policy.device={self.cfg.device}",
            "--policy.push_to_hub=false",
            f"--policy.scheduled_sampling_k={schedule_k}",
            *[f"--policy.{k}={str(v).lower()}" for k, v in self._cem_overrides().items() if v is not None],
            f"--dataset.repo_id={repo_id}",
            f"--dataset.root={root}",
            f"--dataset.video_backend={video_backend()}",
            f"--steps={steps}",
            f"--batch_size={p.pretrain_batch_size}",
            f"--save_freq={max(1, steps // 4)}",
            f"--log_freq={max(1, steps // 10)}",
            "--num_workers=0",
            "--wandb.enable=false",
            "--seed=1000",
        ]

    def finetune_args(self, seed: int, arm: str, n: int) -> list[str]:
        from lerobot_advcurio.data.lerobot_io import video_backend

        p = self.p
        repo_id, root = self.dataset(f"b_{arm}", seed)
        return [
            f"--policy.path={self.pretrained()}",
            f"--policy.device={self.cfg.device}",
            "--policy.push_to_hub=false",
            f"--dataset.repo_id={repo_id}",
            f"--dataset.root={root}",
            f"--dataset.video_backend={video_backend()}",
            f"--dataset.episodes=[{','.join(str(i) for i in range(n))}]",
            f"--steps={p.finetune_steps}",
            f"--batch_size={p.finetune_batch_size}",
            f"--save_freq={p.finetune_steps}",
            f"--log_freq={max(1, p.finetune_steps // 5)}",
            "--num_workers=0",
            "--wandb.enable=false",
            f"--seed={seed}",
        ]

    def evaluate(self, checkpoint: Path, paths: dict[str, Path]) -> dict:
        """The model at ``checkpoint`` on each held-out set in ``paths`` (set -> output file)."""
        from lerobot_advcurio.experiments.transfer.prediction import evaluate_prediction
        from lerobot_advcurio.policy.runner import load_policy

        policy, pre, _ = load_policy(checkpoint, device=self.cfg.device)
        out = {}
        for heldout, path in paths.items():
            repo_id, root = self.dataset(f"heldout_{heldout}")
            metrics = evaluate_prediction(
                policy, pre, repo_id, root, stride=self.p.eval_stride, progress=self.cfg.progress
            )
            write_json(path, metrics)
            out[heldout] = {
                "l2": metrics["l2"],
                "copy_last_frame_l2": metrics["copy_last_frame_l2"],
                "object_l2": metrics.get("object_l2"),
                "file": str(path),
            }
        return out

    def evaluate_domain_a(self) -> dict:
        from lerobot_advcurio.experiments.transfer.prediction import evaluate_prediction
        from lerobot_advcurio.policy.runner import load_policy

        policy, pre, _ = load_policy(self.pretrained(), device=self.cfg.device)
        metrics = evaluate_prediction(
            policy, pre, *self.dataset("a_heldout"), stride=self.p.eval_stride, progress=self.cfg.progress
        )
        path = layout.domain_a_eval(self.out)
        write_json(path, metrics)
        return {
            "l2": metrics["l2"],
            "copy_last_frame_l2": metrics["copy_last_frame_l2"],
            "ratio_to_copy_last": metrics["l2"] / metrics["copy_last_frame_l2"]
            if metrics["copy_last_frame_l2"] > 0
            else None,
            "file": str(path),
        }

    def _push_actor(self, checkpoint: Path):
        from lerobot_advcurio.policy.runner import EnvPolicy
        from lerobot_advcurio.sim.domains import get_domain

        return EnvPolicy.from_checkpoint(
            checkpoint,
            device=self.cfg.device,
            task=get_domain("B").task,
            planning_objective="goal_distance",
            **self._cem_overrides(),
        )

    def calibrate_control(self) -> dict:
        """Pick the push task's distance and step count on validation scenes: the easiest setting
        (shortest push, most steps first) whose pretrained-only success lies in ``CALIBRATION_BAND``;
        if none does, the one closest to the band's middle (``in_band`` false)."""
        from lerobot_advcurio.experiments.transfer.control import evaluate_control, make_push_tasks
        from lerobot_advcurio.sim.env import BinArmEnv

        p = self.p
        low, high = CALIBRATION_BAND
        candidates = [
            (d, steps)
            for d in sorted(p.control_distances)
            for steps in sorted({p.control_steps, max(p.control_steps // 2, 1)}, reverse=True)
        ]
        actor = self._push_actor(self.pretrained())
        env = BinArmEnv(domain="B", image_size=IMAGE_SIZE, episode_length=max(p.control_steps, 1))
        tried = []
        try:
            for distance, steps in candidates:
                tasks = make_push_tasks(env, p.validation_tasks, seed=VALIDATION_TASK_SEED, distance=distance)
                result = evaluate_control(
                    env, actor, tasks, steps, progress=self.cfg.progress, desc=f"calibrate {distance} m / {steps} steps"
                )
                tried.append(
                    {
                        "distance_m": distance,
                        "steps": steps,
                        "success_rate": result["success_rate"],
                        "mean_final_distance": result["mean_final_distance"],
                    }
                )
                if low <= result["success_rate"] <= high:
                    break
        finally:
            env.close()
        in_band = [c for c in tried if low <= c["success_rate"] <= high]
        best = in_band[0] if in_band else min(tried, key=lambda c: abs(c["success_rate"] - (low + high) / 2))
        calibration = {
            "distance_m": best["distance_m"],
            "steps": best["steps"],
            "validation_success_rate": best["success_rate"],
            "validation_tasks": p.validation_tasks,
            "validation_seed": VALIDATION_TASK_SEED,
            "band": list(CALIBRATION_BAND),
            "in_band": bool(in_band),
            "candidates": tried,
        }
        write_json(layout.calibration_file(self.out), calibration)
        return {k: calibration[k] for k in ("distance_m", "steps", "validation_success_rate", "in_band")}

    def control(self, checkpoint: Path, seed: int, path: Path, desc: str) -> dict:
        from lerobot_advcurio.experiments.transfer.control import evaluate_control, make_push_tasks
        from lerobot_advcurio.sim.env import BinArmEnv

        calibration = json.loads(layout.calibration_file(self.out).read_text())
        steps = int(calibration["steps"])
        env = BinArmEnv(domain="B", image_size=IMAGE_SIZE, episode_length=max(steps, 1))
        try:
            tasks = make_push_tasks(
                env,
                self.p.control_tasks,
                seed=CONTROL_TASK_SEED + 1000 * seed,
                distance=float(calibration["distance_m"]),
            )
            result = evaluate_control(
                env, self._push_actor(checkpoint), tasks, steps, progress=self.cfg.progress, desc=desc
            )
        finally:
            env.close()
        result["distance_m"], result["steps"] = float(calibration["distance_m"]), steps
        write_json(path, result)
        return {
            "success_rate": result["success_rate"],
            "mean_final_distance": result["mean_final_distance"],
            "file": str(path),
        }

    def oracle(self, checkpoint: Path, name: str) -> dict:
        from lerobot_advcurio.experiments.transfer.oracle import oracle_check
        from lerobot_advcurio.policy.runner import load_policy

        policy, pre, post = load_policy(checkpoint, device=self.cfg.device)
        for key, value in self._cem_overrides().items():
            setattr(policy.config, key, value)
        p = self.p
        result = oracle_check(
            policy,
            pre,
            post,
            domain="B",
            replans=p.oracle_replans,
            candidates=min(p.oracle_candidates, p.cem_samples),
            episode_length=max(p.episode_length, policy.config.context_frames + policy.config.horizon),
            progress=self.cfg.progress,
        )
        write_json(layout.oracle_file(self.out, name), result)
        return {"rho": result["rho"]["mean"], "file": str(layout.oracle_file(self.out, name))}

    def last_refit(self, seed: int) -> Path:
        refits = sorted(
            p for p in self.refits_folder(seed).glob("refit_*") if p.is_dir() and not p.name.endswith(".tmp")
        )
        if not refits:
            raise RuntimeError(f"the online arm of seed {seed} has no refit in {self.refits_folder(seed)}")
        return refits[-1]

    # -- the procedure ------------------------------------------------------------------------
    def run(self) -> dict:
        """All stages, holding ``<output_dir>/.lock`` throughout: one experiment per folder. With
        ``progress``, a bar over the stages (with an ETA) above each stage's own bars."""
        from tqdm.auto import tqdm

        lock = lock_output_dir(self.out)
        try:
            names = self.planned_stages()
            self._bar = tqdm(
                total=len(names), desc="experiment", unit="stage", disable=not self.cfg.progress, dynamic_ncols=True
            )
            try:
                return self._run()
            finally:
                self._bar.close()
                self._bar = None
        finally:
            unlock_output_dir(lock)

    def planned_stages(self) -> list[str]:
        """The names of the stages :meth:`run` runs, in order (nothing is run)."""
        names: list[str] = []
        self._run(stage=lambda name, fn, summary: names.append(name) or {})
        return names

    def _run(self, stage=None) -> dict:
        """The stages in order, each through ``stage`` (default :meth:`stage`)."""
        stage = stage or self.stage
        p = self.p
        self._check_settings()
        budgets = arm_budgets(p)
        sim_a = self.cfg.domain_a_root is None

        # 1. domain A and pretraining
        if sim_a:
            stage(
                "collect_a",
                lambda: self.collect("a_random", "A", "random", p.domain_a_episodes, first_episode_seed=0),
                lambda r: f"domain A: {r['episodes']} random episodes -> {r['root']}",
            )
        stage(
            "pretrain", self.pretrain, lambda r: f"pretrained M + D for {p.pretrain_steps} steps -> {r['checkpoint']}"
        )
        stage(
            "pretrain_ensemble",
            self.pretrain_ensemble,
            lambda r: f"pretrained a {p.ensemble_size}-predictor ensemble for the disagreement arm",
        )
        # 2. held-out sets and settings, before any arm collects
        stage(
            "heldout_random",
            lambda: self.collect(
                "heldout_random",
                "B",
                "random",
                p.control_episodes,
                first_episode_seed=HELDOUT_SEEDS["random"],
                annotations=True,
            ),
            lambda r: f"held-out random: {r['episodes']} episodes (seeds from {HELDOUT_SEEDS['random']})",
        )
        stage(
            "heldout_interaction",
            lambda: self.collect(
                "heldout_interaction",
                "B",
                "scripted",
                p.heldout_episodes,
                first_episode_seed=HELDOUT_SEEDS["interaction"],
                annotations=True,
            ),
            lambda r: (
                f"held-out interaction: {r['episodes']} scripted episodes (seeds from {HELDOUT_SEEDS['interaction']})"
            ),
        )
        stage(
            "calibrate_control",
            self.calibrate_control,
            lambda r: (
                f"push task: {r['distance_m']} m in {r['steps']} steps, pretrained-only success "
                f"{100 * r['validation_success_rate']:.0f}% on validation scenes"
                f"{'' if r['in_band'] else ' (no candidate in the band: closest taken)'}"
            ),
        )
        stage(
            "heldout_task",
            lambda: self.collect(
                "heldout_task",
                "B",
                "task",
                p.heldout_episodes,
                first_episode_seed=HELDOUT_SEEDS["task"],
                annotations=True,
            ),
            lambda r: f"held-out task: {r['episodes']} push-to-goal rollouts (seeds from {HELDOUT_SEEDS['task']})",
        )
        stage(
            "evaluate_pretrained",
            lambda: self.evaluate(self.pretrained(), {h: layout.pretrained_eval(self.out, h) for h in HELDOUT_SETS}),
            lambda r: "pretrained only: L2 " + ", ".join(f"{h} {r[h]['l2']:.5f}" for h in HELDOUT_SETS),
        )
        if sim_a:
            stage(
                "heldout_a",
                lambda: self.collect(
                    "a_heldout", "A", "random", p.control_episodes, first_episode_seed=DOMAIN_A_HELDOUT_SEED
                ),
                lambda r: f"held-out domain A: {r['episodes']} random episodes",
            )
            stage(
                "evaluate_domain_a",
                self.evaluate_domain_a,
                lambda r: (
                    f"pretrained on held-out domain A: L2 {r['l2']:.5f} vs copy-last-frame "
                    f"{r['copy_last_frame_l2']:.5f}"
                ),
            )
        stage(
            "oracle_pretrained",
            lambda: self.oracle(self.pretrained(), "pretrained"),
            lambda r: f"oracle on the pretrained model: Spearman rho {r['rho']:+.2f}",
        )
        # 3-4. per seed: the arms, the fine-tunes, the evaluations, the control
        for seed in p.seeds:
            for arm in ARMS:  # same episode seeds for every arm: the same initial scenes
                stage(
                    f"seed{seed}_collect_{arm}",
                    lambda arm=arm, seed=seed: self.collect_arm(seed, arm),
                    lambda r, arm=arm: f"domain B: {r['episodes']} {arm} episodes -> {r['root']}",
                )
            stage(
                f"seed{seed}_oracle_online",
                lambda seed=seed: self.oracle(self.last_refit(seed), layout.online_last_name(seed)),
                lambda r: f"oracle on the online arm's last refit: Spearman rho {r['rho']:+.2f}",
            )
            for n in p.sample_counts:
                for arm in ARMS:
                    tag = f"seed{seed}_{arm}_n{n}"
                    stage(
                        f"{tag}_finetune",
                        lambda seed=seed, arm=arm, n=n, tag=tag: self.train(
                            self.out / f"seed_{seed}" / "train" / f"{arm}_n{n}",
                            self.finetune_args(seed, arm, n),
                            p.finetune_steps,
                            f"{tag}_finetune",
                        ),
                        lambda r, arm=arm, n=n: f"fine-tuned on {n} {arm} episodes",
                    )
                    stage(
                        f"{tag}_evaluate",
                        lambda seed=seed, arm=arm, n=n: self.evaluate(
                            self.finetuned(seed, arm, n),
                            {h: layout.arm_eval(self.out, seed, h, arm, n) for h in HELDOUT_SETS},
                        ),
                        lambda r, arm=arm, n=n: (
                            f"{arm} N={n}: L2 " + ", ".join(f"{h} {r[h]['l2']:.5f}" for h in HELDOUT_SETS)
                        ),
                    )
            n = max(p.sample_counts)
            stage(  # the baseline of the baselines: how well the model controls before any fine-tune
                f"seed{seed}_control_pretrained",
                lambda seed=seed: self.control(
                    self.pretrained(),
                    seed,
                    layout.control_file(self.out, seed, layout.PRETRAINED_ONLY, 0),
                    desc="control pretrained",
                ),
                lambda r: f"push-to-goal with the pretrained model alone: success {100 * r['success_rate']:.0f}%",
            )
            for arm in ARMS:
                stage(
                    f"seed{seed}_control_{arm}",
                    lambda seed=seed, arm=arm, n=n: self.control(
                        self.finetuned(seed, arm, n),
                        seed,
                        layout.control_file(self.out, seed, arm, n),
                        desc=f"control {arm}",
                    ),
                    lambda r, arm=arm, n=n: (
                        f"push-to-goal with the {arm} N={n} model: success {100 * r['success_rate']:.0f}%"
                    ),
                )
        # wall time = the stages' own times, so a resumed experiment reports its full cost
        metrics = stage(
            "report", lambda: self.report(budgets, sum(self.timings.values())), lambda r: f"report -> {r['report']}"
        )
        return metrics

    # -- results ------------------------------------------------------------------------------
    def report(self, budgets: dict, wall_s: float) -> dict:
        """The report stage: reads the arms' datasets and draws example predictions with the
        checkpoints, then hands plain data to :func:`.report.write_results`."""
        from lerobot_advcurio.experiments.transfer.exploration import dataset_columns
        from lerobot_advcurio.experiments.transfer.prediction import example_predictions
        from lerobot_advcurio.experiments.transfer.report import load_json, reproduce_command, write_results
        from lerobot_advcurio.policy.runner import load_policy

        p, out = self.p, Path(self.out)
        columns = {
            arm: {s: dataset_columns(layout.arm_repo_id(s, arm), layout.arm_dataset(out, s, arm)) for s in p.seeds}
            for arm in ARMS
        }
        seed, n = p.seeds[0], max(p.sample_counts)
        models = {"pretrained": self.pretrained(), **{f"{arm} N={n}": self.finetuned(seed, arm, n) for arm in ARMS}}
        loaded = {}
        for name, path in models.items():
            policy, pre, _ = load_policy(path, device=self.cfg.device)
            loaded[name] = (policy, pre)
        examples = {}
        for heldout in HELDOUT_SETS:
            windows = load_json(layout.pretrained_eval(out, heldout))["windows"]
            examples[heldout] = example_predictions(
                loaded,
                layout.heldout_repo_id(heldout),
                layout.heldout_dataset(out, heldout),
                which=windows // 2,
                include_context=True,
            )
        return write_results(
            out,
            preset=self.cfg.preset,
            settings=self.settings,
            seeds=p.seeds,
            sample_counts=p.sample_counts,
            columns=columns,
            budgets=budgets,
            timings={**self.timings, "total_before_report": wall_s},
            command=reproduce_command(self.cfg),
            examples=examples,
        )


# ----------------------------------------------------------------------------------------------
# helpers


class _PlanTimer:
    """Counts the replans of ``policy`` (an AdvCurioPolicy, or None) and their seconds while active."""

    def __init__(self, policy):
        self.policy, self.calls, self.seconds = policy, 0, 0.0

    def __enter__(self):
        if self.policy is not None:
            plan = self.policy.plan

            def timed(*args, **kwargs):
                t0 = time.perf_counter()
                try:
                    return plan(*args, **kwargs)
                finally:
                    self.calls += 1
                    self.seconds += time.perf_counter() - t0

            self.policy.plan = timed
        return self

    def __exit__(self, *exc):
        if self.policy is not None:
            del self.policy.plan
        return False


def lerobot_train_command() -> list[str]:
    """LeRobot's training entry point in this interpreter (``lerobot-train``)."""
    exe = Path(sys.executable).with_name("lerobot-train")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "lerobot.scripts.lerobot_train"]


# The training child runs this first (Linux): the kernel SIGKILLs it when the experiment dies, however
# it dies (a SIGKILL of its pid included); then it becomes the training command (same pid). If the
# experiment died before prctl took effect, the child is already an orphan: it quits.
_DIE_WITH_PARENT = (
    "import ctypes, os, signal, sys\n"
    "if ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0) != 0:\n"  # PR_SET_PDEATHSIG
    "    sys.exit(f'cannot set the parent-death signal: {os.strerror(ctypes.get_errno())}')\n"
    "if os.getppid() != int(sys.argv[1]):\n"
    "    os._exit(1)\n"
    "os.execvp(sys.argv[2], sys.argv[2:])\n"
)
_FORWARDED = (signal.SIGINT, signal.SIGTERM)
_HELD_LOCKS: set[int] = set()  # fds of the output-dir locks this process holds; training children inherit them


def run_lerobot_train(args: list[str]) -> None:
    """``lerobot-train ARGS`` as a child that never outlives this process: on Linux the kernel kills it
    when this process dies; SIGINT / SIGTERM sent to this process are passed on to it and, once it has
    exited, take their usual effect here. It inherits the output-dir lock, so that lock stays taken
    while it lives."""
    env = {**os.environ, "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1")}
    cmd = lerobot_train_command() + list(args)
    if sys.platform.startswith("linux"):
        cmd = [sys.executable, "-I", "-S", "-c", _DIE_WITH_PARENT, str(os.getpid()), *cmd]
    returncode = _run_child(cmd, env)
    if returncode != 0:
        raise RuntimeError(f"lerobot-train failed (exit {returncode}): {' '.join(args)}")


def _run_child(cmd: list[str], env: dict) -> int:
    """Run ``cmd`` in its own process group (so a terminal's Ctrl-C reaches it once, through us), pass
    SIGINT / SIGTERM on to it, wait for it; its exit status."""
    proc: subprocess.Popen | None = None
    received: list[int] = []

    def forward(signum, frame):
        received.append(signum)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signum)

    handlers = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread
        handlers = {sig: signal.signal(sig, forward) for sig in _FORWARDED}
    try:
        proc = subprocess.Popen(
            cmd, env=env, stdin=subprocess.DEVNULL, process_group=0, pass_fds=tuple(sorted(_HELD_LOCKS))
        )
        for sig in received:  # arrived while the child was being started
            proc.send_signal(sig)
        returncode = proc.wait()
    except BaseException:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        raise
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)
    for sig in dict.fromkeys(received):  # now the signals do here what they would have done
        signal.raise_signal(sig)
    return returncode


def _lock_holder(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid: int | None) -> bool:
    if pid is None:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def lock_output_dir(out: Path) -> int | None:
    """Take ``out/.lock`` (flock, released by the kernel when the holder dies) or raise
    :class:`ExperimentError` naming the experiment that holds it. Returns the lock's fd."""
    try:
        import fcntl
    except ImportError:  # no flock on this platform: no lock
        return None
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    deadline = time.monotonic() + LOCK_GRACE_S
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            holder = _lock_holder(path)
            # the experiment that wrote its pid is gone but the lock is still held: its training child
            # is being killed with it; wait for that a moment
            if _alive(holder) or time.monotonic() > deadline:
                os.close(fd)
                if _alive(holder):
                    who = f"pid {holder}"
                elif holder is None:
                    who = "pid unknown"
                else:
                    who = f"pid {holder}, exited, but processes it started still hold {path}"
                raise ExperimentError(
                    f"another advcurio-experiment is running in {out} ({who}); wait for it to finish or stop "
                    f"it, or use another --output_dir"
                ) from None
            time.sleep(0.1)
        except BaseException:
            os.close(fd)
            raise
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    _HELD_LOCKS.add(fd)
    return fd


def unlock_output_dir(fd: int | None) -> None:
    if fd is not None:
        _HELD_LOCKS.discard(fd)
        os.close(fd)  # releases the flock (the file stays: deleting it would race a new run)


__all__ = [
    "ARMS",
    "EXPERIMENT_PRESETS",
    "Experiment",
    "ExperimentConfig",
    "ExperimentError",
    "ExperimentPreset",
    "arm_budgets",
    "mean_se",
]
