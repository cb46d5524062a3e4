"""The transfer experiment's sizes and settings: the presets (``tiny`` ... ``paper``), the
``advcurio-experiment`` config that picks and overrides one, the episode-seed ranges that keep
every held-out set, arm collection and task disjoint, the planner settings every planning stage
uses, and the decisive design per preset (:data:`DESIGNS`) with docs/cli.md's table of them all.

Nothing here runs anything: ``transfer.plan`` turns a resolved preset into the stages, and
``transfer.experiment`` runs them.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from lerobot_advcurio.experiments.transfer.seeds import (  # noqa: F401 - the seed scheme's names, here too
    B_SEED_BASE,
    CONTROL_SEED,
    CONTROL_TASK_SEED,
    DOMAIN_A_HELDOUT_SEED,
    HELDOUT_SEEDS,
    VALIDATION_B_SEED,
    VALIDATION_EVAL_SEED,
    VALIDATION_TASK_SEED,
    overlaps,
)

CALIBRATION_BAND = (0.2, 0.6)  # pretrained-only success wanted from the calibrated push task
# What domain-A data must hold to pretrain the model that is then fine-tuned on the domain-B sim data
# (collected at 48 x 64 with the sim's 5-D state and action: see Experiment.collect)
DOMAIN_A_FEATURES = {
    "observation.images.top": (("video", "image"), (48, 64, 3)),
    "observation.state": (("float32",), (5,)),
    "action": (("float32",), (5,)),
}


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


DEFAULT_PRETRAIN_SEED = 1000  # the pretraining's --seed (every run before --pretrain_seed had it)


@dataclass
class ExperimentConfig:
    """``advcurio-experiment`` settings.

    Args:
        preset: the experiment's size (``--help`` lists each preset from its settings).
        output_dir: everything goes here; rerunning with the same folder resumes.
        seeds: override the preset's seeds (each seed repeats steps 2-4).
        sample_counts: override the preset's N values (episodes per arm used for fine-tuning).
        pretrain_steps / finetune_steps: override the preset's training steps.
        domain_a_repo_id / domain_a_root: pretrain on this existing LeRobotDataset (e.g. from
            ``advcurio-convert-robonet``) instead of collecting domain-A sim data.
        device: torch device for training, collection and evaluation (``cuda`` on a GPU).
        progress: tqdm progress bars (per training step, with an ETA; per collected episode).
        design: ``arms`` (the four arms at every N, three held-out sets, control, oracle),
            ``decisive`` (the pre-registered curious-vs-random comparison at one N, with its
            sanity row and a fine-tune budget chosen on validation data) or ``models`` (the
            decisive comparison repeated over pretrained models, each model a unit of its own).
        preregistration: with ``--design=decisive``, write the run's pre-registration to this file
            and exit (commit it before the run).
        pretrain_seed: ``--seed`` of the pretraining (initial weights, data order, draws).
        train_threads: torch threads of every training stage, fixed (the count changes a trained
            model's bits); a stage that cannot have them stops. None: what is free at the start.
        units: with ``--design=models``, only the models with these pretraining seeds.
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
    pretrain_seed: int = DEFAULT_PRETRAIN_SEED
    train_threads: int | None = None
    units: list[int] | None = None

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
        if clash := overlaps(p):  # a fine-tune's episodes on an evaluation scene, or two sets sharing one
            raise ExperimentError(
                f"--seeds={list(p.seeds)}: domain-B episode seeds would meet ({clash[0]}); choose seeds whose "
                "ranges stay apart (0 to 99 always do: experiments.transfer.seeds)"
            )
        if not p.sample_counts or min(p.sample_counts) < 1:
            raise ExperimentError(f"--sample_counts must be positive integers, got {list(p.sample_counts)}")
        for name in ("pretrain_steps", "finetune_steps"):
            if getattr(p, name) < 1:
                raise ExperimentError(f"--{name} must be >= 1, got {getattr(p, name)}")
        if self.pretrain_seed < 0:
            raise ExperimentError(f"--pretrain_seed must be a non-negative integer, got {self.pretrain_seed}")
        if self.train_threads is not None:
            from lerobot_advcurio.threads import usable_cores

            if not 1 <= self.train_threads <= usable_cores():
                raise ExperimentError(
                    f"--train_threads={self.train_threads}: this machine has {usable_cores()} usable core(s); "
                    f"give 1 to {usable_cores()}"
                )
        if (self.domain_a_repo_id is None) != (self.domain_a_root is None):
            raise ExperimentError("give both --domain_a_repo_id and --domain_a_root (an existing dataset), or neither")
        if self.domain_a_root is not None and not (Path(self.domain_a_root) / "meta" / "info.json").is_file():
            raise ExperimentError(f"--domain_a_root {self.domain_a_root} is not a LeRobotDataset (no meta/info.json)")
        if self.domain_a_root is not None:
            check_domain_a_features(Path(self.domain_a_root))
        return p


def reproducibility_flags(cfg: ExperimentConfig) -> list[str]:
    """``--pretrain_seed`` and ``--train_threads`` as a command gives them, where not the defaults."""
    flags = []
    if getattr(cfg, "pretrain_seed", DEFAULT_PRETRAIN_SEED) != DEFAULT_PRETRAIN_SEED:
        flags.append(f"--pretrain_seed={cfg.pretrain_seed}")
    if getattr(cfg, "train_threads", None) is not None:
        flags.append(f"--train_threads={cfg.train_threads}")
    return flags


def cem_overrides(p: ExperimentPreset) -> dict:
    """The planner settings of every planning stage, set on each checkpoint it loads. The sampling
    settings are the planner's defaults (visual_foresight's: start from the random-collection spread,
    execute the best candidate), so that a checkpoint trained with other values plans the same way."""
    from lerobot_advcurio.planning.cem import CEMConfig

    return {
        "cem_samples": p.cem_samples,
        "cem_iterations": p.cem_iterations,
        "cem_elites": p.cem_elites,
        "replan_interval": p.replan_interval,
        "cem_bf16": p.cem_bf16,
        "cem_init_std": CEMConfig.init_std,
        "cem_execute": CEMConfig.execute,
    }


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


# ----------------------------------------------------------------------------------------------
# the decisive design (``transfer.decisive``)

COLLECTIONS = ("random", "curious")  # the two arms that collect; random is fine-tuned at N and at 2 N
RUNS = ("random_n", "random_2n", "curious_n")  # the three fine-tunes of every seed
SCHEDULES = ("constant", "cosine")
# the held-out task set: the pretrained model's push rollouts, or a scripted push (model-free)
TASK_SETS = ("planned", "scripted")


@dataclass(frozen=True)
class DecisiveDesign:
    """What the decisive run compares and how it decides (pre-registered with the seeds).

    Args:
        n: episodes per arm at the endpoint; random is also collected and fine-tuned at 2 N.
        budget_grid: fine-tune step counts the validation stage chooses from (increasing).
        stop_improvement: the budget stops growing where the next grid value improves validation L2
            by less than this fraction.
        validation_seeds: how many validation runs (random 2 N data each) choose the budget; their
            mean validation L2 decides.
        validation_episodes: episodes of the validation evaluation set.
        margin_pct: the primary "no" bound: an upper CI bound below this (%) means no useful gain.
        oracle_replans: replans of the oracle check on the pretrained model that planned every
            curious arm (secondary; after the seeds).
        assumed_sd_pct / effect_pct: the power calculation's per-seed SD of the endpoint and the gain
            it should detect at 80 % power.
        sd_source: the committed metrics file (under ``docs/results``) that ``assumed_sd_pct`` comes
            from: ``small`` (the four-arm run, curious vs random at N = 10, the three sets averaged)
            or a decisive run's folder (``decisive_small``, ``decisive_small2``: its primary
            endpoint); a test recomputes it.
        schedule: the fine-tune learning rate over its steps: ``constant`` (the policy's training
            preset) or ``cosine`` (LeRobot's ``cosine_decay_with_warmup`` from the policy's rates to
            1 % of them at the last step, no warm-up). With ``cosine`` every grid value of the
            validation stage is its own run (an intermediate checkpoint has not decayed).
    """

    n: int
    budget_grid: tuple[int, ...]
    stop_improvement: float = 0.01
    validation_seeds: int = 2
    validation_episodes: int = 8
    margin_pct: float = 3.0
    oracle_replans: int = 2
    # the power calculation: the endpoint's per-seed SD measured in the committed four-arm `small`
    # run (docs/results/small/metrics.json, curious vs random at N = 10, the three sets averaged;
    # a test recomputes it) and the gain worth detecting
    assumed_sd_pct: float = 7.24
    effect_pct: float = 5.0
    sd_source: str = "small"
    schedule: str = "constant"
    # a model-level run's units: the task set made without a model, the budget fixed by a study
    task_set: str = "planned"
    budget_steps: int | None = None
    budget_source: str | None = None

    def __post_init__(self):
        if self.n < 1 or not self.budget_grid or list(self.budget_grid) != sorted(set(self.budget_grid)):
            raise ExperimentError(f"a decisive design needs n >= 1 and an increasing budget grid, got {self}")
        if min(self.budget_grid) < 1 or self.validation_seeds < 1 or self.validation_episodes < 1:
            raise ExperimentError(f"budget grid, validation seeds and episodes must be positive, got {self}")
        if self.schedule not in SCHEDULES:
            raise ExperimentError(f"schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}")
        if self.task_set not in TASK_SETS:
            raise ExperimentError(f"task_set must be one of {', '.join(TASK_SETS)}, got {self.task_set!r}")
        if (self.budget_steps is None) != (self.budget_source is None) or (self.budget_steps or 1) < 1:
            raise ExperimentError("a fixed budget needs budget_steps >= 1 and the budget_source it was chosen in")

    def record(self) -> dict:
        """``design.json``: every field but the unit-only ones at their defaults (older runs match)."""
        record = dataclasses.asdict(self)
        for name, default in (("task_set", "planned"), ("budget_steps", None), ("budget_source", None)):
            if record[name] == default:
                del record[name]
        return record


DESIGNS: dict[str, DecisiveDesign] = {
    "tiny": DecisiveDesign(n=1, budget_grid=(2, 4), validation_seeds=1, validation_episodes=2),
    # ./run.sh main: small's design (N = 2, the same grid) at one seed, with one validation run and a short oracle
    "quick": DecisiveDesign(
        n=2,
        budget_grid=(25, 50, 100),
        validation_seeds=1,
        validation_episodes=4,
        oracle_replans=4,
        assumed_sd_pct=7.21,
        sd_source="decisive_small",
    ),
    # N = 2: on validation data (docs/results/decisive_small2/validation_study.json) five episodes
    # already saturate a fine-tune (100-400 steps alike, and no worse than 20 in the first decisive
    # run), so the amount of data can only show at a few episodes; one episode is ~20 % worse
    "small": DecisiveDesign(
        n=2,
        budget_grid=(25, 50, 100),
        validation_seeds=2,
        validation_episodes=8,
        oracle_replans=32,
        # the second decisive run measured the endpoint's spread at this very design (N = 2, 100 steps)
        assumed_sd_pct=6.22,
        sd_source="decisive_small2",
    ),
}


PRESET_TABLE_START = "<!-- presets:start (written by `python tools/write_results.py presets`) -->"
PRESET_TABLE_END = "<!-- presets:end -->"


def preset_table() -> str:
    """docs/cli.md's table of the experiment presets, from :data:`EXPERIMENT_PRESETS` and
    :data:`DESIGNS` (a test keeps the page equal to it)."""
    rows = [
        "| preset | model | domain A | pretrain | four arms: N, fine-tune | decisive: N, fine-tune grid | CEM | seeds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, p in EXPERIMENT_PRESETS.items():
        d = DESIGNS.get(name)
        decisive = f"{d.n} (and {2 * d.n}), {'/'.join(map(str, d.budget_grid))} steps" if d else "-"
        seeds = ", ".join(map(str, p.seeds))
        rows.append(
            f"| {name} | {p.model_preset} | {p.domain_a_episodes} eps | {p.pretrain_steps} steps, batch "
            f"{p.pretrain_batch_size} | {', '.join(map(str, p.sample_counts))}; {p.finetune_steps} steps, batch "
            f"{p.finetune_batch_size} | {decisive} | {p.cem_samples}x{p.cem_iterations}, replan every "
            f"{p.replan_interval} | {seeds} |"
        )
    return "\n".join(rows)
