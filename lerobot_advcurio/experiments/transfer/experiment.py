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

The design is data: the arms are entries (``transfer.arms``), the stages a plan
(``transfer.plan``), the sizes a preset (``transfer.presets``); what each stage does lives in
``transfer.stages``, and ``experiments.runner`` runs the plan. This module only joins them: an
:class:`Experiment` is the running experiment's paths and settings, which the stage bodies read.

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
from pathlib import Path

from lerobot_advcurio.experiments.results_io import jsonable, write_json
from lerobot_advcurio.experiments.runner import Stage, StageRunner, lock_output_dir, unlock_output_dir
from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.arms import ARM_ENTRIES, HELDOUT_COLLECTORS, Arm, arm_budgets
from lerobot_advcurio.experiments.transfer.layout import HELDOUT_SETS
from lerobot_advcurio.experiments.transfer.presets import (
    DEFAULT_PRETRAIN_SEED,
    EXPERIMENT_PRESETS,
    ExperimentConfig,
    ExperimentError,
    ExperimentPreset,
)


def folder_design(out: Path) -> tuple[str, str | None] | None:
    """(design, preset) of the experiment run in ``out``, or None for a folder without one: its
    ``design.json`` (decisive and model-level runs), else its ``settings.json`` (a four-arm run)."""
    design, settings = out / "design.json", out / "settings.json"
    preset = json.loads(settings.read_text()).get("preset") if settings.is_file() else None
    if design.is_file():
        record = json.loads(design.read_text())
        return record.get("design", "decisive"), record.get("preset", preset)
    if settings.is_file():
        return "arms", preset
    return None


def check_folder_design(out: Path, design: str, preset: str) -> None:
    """Raise :class:`ExperimentError` (one line naming both) if ``out`` holds a run of another design."""
    held = folder_design(out)
    if held is not None and held[0] != design:
        raise ExperimentError(
            f"{out} holds a --design={held[0]} run (preset {held[1]}); this is a --design={design} run (preset "
            f"{preset}): use another --output_dir"
        )


class Experiment:
    """One transfer experiment in ``cfg.output_dir``: its resolved preset, arms, paths and plan.

    Args:
        cfg: the ``advcurio-experiment`` settings.
        arms: the arms (``transfer.arms``), the baseline first; None: the design's (:attr:`ARMS`).
            Other arms than the design's are recorded in ``settings.json``.
    """

    ARMS: tuple[Arm, ...] = ARM_ENTRIES
    DESIGN = "arms"  # what ``--design`` names this class's runs

    def __init__(self, cfg: ExperimentConfig, arms: tuple[Arm, ...] | None = None):
        self.cfg = cfg
        self.p: ExperimentPreset = cfg.resolve()
        self.arms = tuple(self.ARMS if arms is None else arms)
        if len({a.name for a in self.arms}) != len(self.arms) or not self.arms:
            raise ExperimentError(f"arms need distinct names, got {[a.name for a in self.arms]}")
        self.out = Path(cfg.output_dir)
        self.runner = StageRunner(self.out, progress=cfg.progress)
        self.settings: dict | None = None

    @property
    def timings(self) -> dict[str, float]:
        return self.runner.timings

    def say(self, line: str) -> None:
        self.runner.say(line)

    # -- the plan -----------------------------------------------------------------------------
    def plan(self) -> list[Stage]:
        """The stages :meth:`run` runs, in order (``transfer.plan``); building it runs nothing."""
        from lerobot_advcurio.experiments.transfer.plan import arms_plan

        return arms_plan(self)

    def planned_stages(self) -> list[str]:
        return [stage.name for stage in self.plan()]

    def run(self) -> dict:
        """Every stage of the plan, holding ``<output_dir>/.lock`` throughout (one experiment per
        folder), under a bar over the stages; the report stage's result."""
        lock = lock_output_dir(self.out, error=ExperimentError)
        try:
            self.prepare()
            return self.runner.run(self.plan())
        finally:
            unlock_output_dir(lock)

    def prepare(self) -> None:
        """A resumed experiment must use the settings it started with (``settings.json``), and a folder
        holds one design: another one is refused before anything is written."""
        check_folder_design(self.out, self.DESIGN, self.cfg.preset)
        settings = {
            "preset": self.cfg.preset,
            **jsonable(dataclasses.asdict(self.p)),
            "domain_a_repo_id": self.cfg.domain_a_repo_id,
            "domain_a_root": self.cfg.domain_a_root,
        }
        if [a.name for a in self.arms] != [a.name for a in self.ARMS]:
            settings["arms"] = [a.name for a in self.arms]
        # recorded where they differ from the defaults, so that older runs' settings still match
        if self.cfg.pretrain_seed != DEFAULT_PRETRAIN_SEED:
            settings["pretrain_seed"] = self.cfg.pretrain_seed
        if self.cfg.train_threads is not None:
            settings["train_threads"] = self.cfg.train_threads
        path = self.out / "settings.json"
        if path.exists():
            old = json.loads(path.read_text())
            if old != settings:
                diff = {k: (old.get(k), settings.get(k)) for k in {*old, *settings} if old.get(k) != settings.get(k)}
                raise ExperimentError(
                    f"{self.out} holds an experiment with other settings (theirs, yours): {diff}; "
                    "use another --output_dir"
                )
        else:
            self.out.mkdir(parents=True, exist_ok=True)
            write_json(path, settings)
        self.settings = settings

    # -- paths --------------------------------------------------------------------------------
    def dataset(self, name: str, seed: int | None = None) -> tuple[str, Path]:
        if name == "a_random" and self.cfg.domain_a_root is not None:
            return self.cfg.domain_a_repo_id, Path(self.cfg.domain_a_root)
        folder = self.out / "datasets" if seed is None else self.out / f"seed_{seed}" / "datasets"
        suffix = "" if seed is None else f"_s{seed}"
        return f"local/advcurio_{name}{suffix}", folder / name

    def pretrained(self) -> Path:
        return self.checkpoint("pretrained")

    def checkpoint(self, which: str) -> Path:
        """``pretrained`` (M and D) or ``ensemble`` (the disagreement arm's K predictors, pretrained like M)."""
        run = {"pretrained": "pretrain", "ensemble": "pretrain_ensemble"}[which]
        return self.out / "train" / run / "checkpoints" / "last" / "pretrained_model"

    @property
    def scripted_task(self) -> bool:
        """Whether the held-out task set is made without a model (a model-level run's units)."""
        return False

    @property
    def needs_ensemble(self) -> bool:
        return any(a.checkpoint == "ensemble" for a in self.arms)

    def collector(self, name: str) -> Arm:
        """The arm called ``name``, else the held-out collector (``random``, ``scripted``, ``task``)."""
        for arm in (*self.arms, *HELDOUT_COLLECTORS.values()):
            if arm.name == name:
                return arm
        raise ExperimentError(f"no arm or collector is called {name!r}")

    # -- results ------------------------------------------------------------------------------
    def report(self, wall_s: float) -> dict:
        """The report stage: reads the arms' datasets and draws example predictions with the
        checkpoints, then hands plain data to :func:`.report.write_results`."""
        from lerobot_advcurio.experiments.transfer.exploration import dataset_columns
        from lerobot_advcurio.experiments.transfer.prediction import example_predictions
        from lerobot_advcurio.experiments.transfer.report import load_json, reproduce_command, write_results
        from lerobot_advcurio.policy.runner import load_policy

        p, out, names = self.p, self.out, [a.name for a in self.arms]
        columns = {
            arm: {s: dataset_columns(layout.arm_repo_id(s, arm), layout.arm_dataset(out, s, arm)) for s in p.seeds}
            for arm in names
        }
        seed, n = p.seeds[0], max(p.sample_counts)
        models = {
            "pretrained": self.pretrained(),
            **{f"{arm} N={n}": layout.finetune_checkpoint(out, seed, arm, n) for arm in names},
        }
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
            arms=names,
            columns=columns,
            budgets=arm_budgets(p, self.arms),
            timings={**self.timings, "total_before_report": wall_s},
            command=reproduce_command(self.cfg),
            examples=examples,
        )


__all__ = [
    "EXPERIMENT_PRESETS",
    "Experiment",
    "ExperimentConfig",
    "ExperimentError",
    "ExperimentPreset",
]
