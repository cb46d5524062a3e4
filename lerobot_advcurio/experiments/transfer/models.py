"""The model-level run: how often do curious data help, with every pretrained model a unit?

``advcurio-experiment --design=models --preset=small --output_dir=DIR`` runs, for each pretraining
seed of the design (:class:`~.presets.ModelsDesign`), one self-contained unit in
``DIR/units/model_<seed>/``: the decisive design's stages (domain A, the pretraining with that seed,
the three held-out sets, made without any model, so the same bytes for every unit; per fine-tune
seed random 2 N and curious N data and the three fine-tunes; the oracle on that model) with the
budget fixed before the run and every training stage at the design's thread count. When a unit
finishes, its record (``report.models.unit_record``: per-seed endpoints, oracle, provenance) is
written to ``DIR/unit_results/model_<seed>.json``; committing that file is what makes the unit count.

``--units=[2001,2002]`` runs only those units (a run split over sessions or machines). The analysis
(:meth:`ModelsExperiment.analyse`, ``report.models``) reads only unit files, from ``DIR/unit_results``
after every call or from the committed copies, and writes ``DIR/metrics.json`` and ``DIR/report.md``;
with fewer units than pre-registered the report says it is an interim look.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from lerobot_advcurio.experiments.results_io import provenance, write_json
from lerobot_advcurio.experiments.runner import lock_output_dir, unlock_output_dir
from lerobot_advcurio.experiments.transfer.presets import (
    DEFAULT_PRETRAIN_SEED,
    DecisiveDesign,
    ExperimentConfig,
    ExperimentError,
)


@dataclass(frozen=True)
class ModelsDesign:
    """A model-level run (``--design=models``): every pretrained model is a unit.

    Unit ``k`` pretrains with ``pretrain_seeds[k]`` (on the one shared domain-A dataset: the question
    is what the pretraining itself does, so every model sees the same data, as users pretraining on
    RoboNet would) and runs the decisive design ``unit`` with its own fine-tune seeds
    ``first_seed + seeds_per_model * k + j``. The primary is over models (``report.models``).

    Args:
        unit: what each unit runs (its N, margin, oracle), with a fixed budget and the scripted task set.
        pretrain_seeds: one per model, in the order the units run.
        seeds_per_model: fine-tune seeds per model.
        first_seed: the first fine-tune seed (every seed's domain-B ranges must stay apart from the
            fixed ones: ``seeds.overlaps``, checked when the config resolves).
        train_threads: torch threads of every training stage, fixed.
        sigma_between_pct / sigma_within_pct: the variance components the size comes from, measured
            on ``sd_sources`` (a test recomputes them).
        effect_pct: the gain the power calculation is for.
    """

    unit: DecisiveDesign
    pretrain_seeds: tuple[int, ...]
    seeds_per_model: int
    first_seed: int
    train_threads: int
    sigma_between_pct: float
    sigma_within_pct: float
    sd_sources: tuple[str, ...]
    effect_pct: float = 5.0

    def __post_init__(self):
        if len(set(self.pretrain_seeds)) != len(self.pretrain_seeds) or len(self.pretrain_seeds) < 2:
            raise ExperimentError(f"a model-level design needs two or more distinct pretraining seeds, got {self}")
        if self.seeds_per_model < 1 or self.first_seed < 0:
            raise ExperimentError(f"seeds_per_model must be >= 1 and first_seed >= 0, got {self}")
        if self.last_seed >= 600:
            raise ExperimentError(f"fine-tune seeds reach {self.last_seed}: keep them below 600 (see first_seed)")
        if self.unit.budget_steps is None or self.unit.task_set != "scripted":
            raise ExperimentError("a model-level design's unit needs a fixed budget and the scripted task set")

    def seeds(self, k: int) -> list[int]:
        """The fine-tune seeds of unit ``k``."""
        return [self.first_seed + self.seeds_per_model * k + j for j in range(self.seeds_per_model)]

    @property
    def last_seed(self) -> int:
        return self.first_seed + self.seeds_per_model * len(self.pretrain_seeds) - 1

    def record(self) -> dict:
        return {**dataclasses.asdict(self), "unit": self.unit.record()}


MODELS_DESIGNS: dict[str, ModelsDesign] = {
    # a test: two tiny models of two seeds each
    "tiny": ModelsDesign(
        unit=DecisiveDesign(
            n=1,
            budget_grid=(2,),
            validation_seeds=1,
            validation_episodes=2,
            task_set="scripted",
            budget_steps=2,
            budget_source="tests/fixtures/budget_study_tiny.json",
        ),
        pretrain_seeds=(2001, 2002),
        seeds_per_model=2,
        first_seed=400,
        train_threads=1,
        sigma_between_pct=3.87,
        sigma_within_pct=6.46,
        sd_sources=("decisive_small2", "decisive_small3"),
    ),
    # The results run: 16 small models x 3 seeds (expected half-width 2.86 % from the two committed
    # decisive runs' variance components). Budget: docs/results/models_small/budget_study.json, on a
    # validation model (pretraining seed 2000) and validation data only. Its N = 2 curve falls from
    # 10 to 50 steps, is flat from 50 to 80 (5.52-5.57e-3) and noisy after (single checkpoints at a
    # constant rate). The decisive design's 1 % rule stops at 20 (20 -> 30 improves 0.9 %); after
    # seeing that, the budget is the smallest grid value within 1 % of the curve's minimum: 60. The
    # minimum itself (120) is the grid's end; the grid was not extended because N = 2 on another
    # model rose from 50 to 200 steps (docs/results/decisive_small2/validation_study.json).
    "small": ModelsDesign(
        unit=DecisiveDesign(
            n=2,
            budget_grid=(60,),
            validation_seeds=1,
            validation_episodes=8,
            oracle_replans=32,
            assumed_sd_pct=6.46,
            sd_source="decisive_small3",
            task_set="scripted",
            budget_steps=60,
            budget_source="docs/results/models_small/budget_study.json",
        ),
        pretrain_seeds=tuple(range(2001, 2017)),
        seeds_per_model=3,
        first_seed=400,
        train_threads=2,
        sigma_between_pct=3.87,
        sigma_within_pct=6.46,
        sd_sources=("decisive_small2", "decisive_small3"),
    ),
}


class ModelsExperiment:
    """The model-level design over :class:`DecisiveExperiment` units (see the module doc)."""

    def __init__(self, cfg: ExperimentConfig):
        if cfg.preset not in MODELS_DESIGNS:
            raise ExperimentError(
                f"--design=models has no design for preset {cfg.preset!r}; presets with one: {', '.join(MODELS_DESIGNS)}"
            )
        for flag in ("seeds", "sample_counts", "pretrain_steps", "finetune_steps", "domain_a_root"):
            if getattr(cfg, flag) is not None:
                raise ExperimentError(f"--design=models takes its models and seeds from its design: drop --{flag}")
        if cfg.train_threads is not None or cfg.pretrain_seed != DEFAULT_PRETRAIN_SEED:
            raise ExperimentError("--design=models fixes the threads and pretraining seeds itself: drop those flags")
        self.cfg = cfg
        self.design: ModelsDesign = MODELS_DESIGNS[cfg.preset]
        self.out = Path(cfg.output_dir)
        seeds = list(self.design.pretrain_seeds)
        chosen = seeds if cfg.units is None else [int(u) for u in cfg.units]
        unknown = [u for u in chosen if u not in seeds]
        if unknown:
            raise ExperimentError(f"--units {unknown} are not models of this design; its pretraining seeds: {seeds}")
        self.units = chosen

    # -- the units ------------------------------------------------------------------------------
    def unit_dir(self, pretrain_seed: int) -> Path:
        return self.out / "units" / f"model_{pretrain_seed}"

    def unit_file(self, pretrain_seed: int) -> Path:
        return self.out / "unit_results" / f"model_{pretrain_seed}.json"

    def unit_config(self, pretrain_seed: int) -> ExperimentConfig:
        k = self.design.pretrain_seeds.index(pretrain_seed)
        return ExperimentConfig(
            preset=self.cfg.preset,
            design="decisive",
            output_dir=str(self.unit_dir(pretrain_seed)),
            seeds=self.design.seeds(k),
            device=self.cfg.device,
            progress=self.cfg.progress,
            subprocess_training=self.cfg.subprocess_training,
            pretrain_seed=pretrain_seed,
            train_threads=self.design.train_threads,
        )

    def unit(self, pretrain_seed: int):
        from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment

        return DecisiveExperiment(self.unit_config(pretrain_seed), design=self.design.unit)

    def run_unit(self, pretrain_seed: int) -> dict:
        """Unit ``pretrain_seed`` to its end (resuming), then its record; a unit whose record exists is
        not run again."""
        from lerobot_advcurio.experiments.transfer.report.models import unit_record

        path = self.unit_file(pretrain_seed)
        if path.is_file():
            print(f"[model {pretrain_seed}] done earlier: {path}", flush=True)
            return json.loads(path.read_text())
        unit = self.unit(pretrain_seed)
        result = unit.run()
        metrics = json.loads(Path(result["metrics"]).read_text())
        threads = sorted(
            {
                json.loads(marker.read_text()).get("torch_threads")
                for marker in unit.runner.stages_dir.glob("*.json")
                if "torch_threads" in marker.read_text()
            }
            - {None}
        )
        record = unit_record(
            pretrain_seed,
            metrics,
            {**provenance(), "pretrain_seed": pretrain_seed, "train_threads": threads, "events": unit.runner.events()},
        )
        write_json(path, record)
        print(f"[model {pretrain_seed}] unit done: {path} (commit it)", flush=True)
        return record

    # -- the run --------------------------------------------------------------------------------
    def prepare(self) -> None:
        """The folder holds this design (``design.json``) and its pre-registration, or neither."""
        from lerobot_advcurio.experiments.transfer.experiment import check_folder_design

        check_folder_design(self.out, "models", self.cfg.preset)
        path = self.out / "design.json"
        record = {"design": "models", "preset": self.cfg.preset, **self.design.record()}
        if path.exists() and json.loads(path.read_text()) != json.loads(json.dumps(record)):
            raise ExperimentError(f"{self.out} holds a model-level run of another design; use another --output_dir")
        self.out.mkdir(parents=True, exist_ok=True)
        write_json(path, record)
        prereg = self.out / "preregistration.md"
        text = self.preregistration() + "\n"
        if prereg.is_file():
            if not prereg.read_text().startswith(text):
                raise ExperimentError(f"{prereg} pre-registers another run; use another --output_dir")
        else:
            prereg.write_text(text)

    def run(self) -> dict:
        lock = lock_output_dir(self.out, error=ExperimentError)
        try:
            self.prepare()
            for pretrain_seed in self.units:
                self.run_unit(pretrain_seed)
            return self.analyse(self.out / "unit_results")
        finally:
            unlock_output_dir(lock)

    def analyse(self, folder: Path) -> dict:
        """metrics.json and report.md from the unit files in ``folder`` (only those)."""
        from lerobot_advcurio.experiments.transfer.report.models import UNIT_SCHEMA, write_models_results

        units = []
        for path in sorted(Path(folder).glob("model_*.json")):
            record = json.loads(path.read_text())
            if record.get("schema") != UNIT_SCHEMA or record["pretrain_seed"] not in self.design.pretrain_seeds:
                raise ExperimentError(f"{path} is not a unit of this design")
            units.append(record)
        if not units:
            raise ExperimentError(f"no unit results in {folder}: run a unit first")
        prereg = self.out / "preregistration.md"
        study_path = Path(__file__).resolve().parents[3] / self.design.unit.budget_source
        study = json.loads(study_path.read_text()) if study_path.is_file() else None
        return write_models_results(
            self.out,
            {"design": "models", "preset": self.cfg.preset, **self.design.record()},
            units,
            planned_models=len(self.design.pretrain_seeds),
            preregistration=prereg.read_text() if prereg.is_file() else None,
            budget_study=study,
        )

    # -- the pre-registration --------------------------------------------------------------------
    def size(self) -> dict:
        """The expected half-width of the primary interval and the power for ``effect_pct``, from the
        design's variance components (normal approximation for the power)."""
        from lerobot_advcurio.experiments.decision import t_quantile

        d = self.design
        m, s = len(d.pretrain_seeds), d.seeds_per_model
        t = t_quantile(0.975, m - 1)

        def se(sigma_b: float) -> float:
            return math.sqrt((sigma_b**2 + d.sigma_within_pct**2 / s) / m)

        se0 = se(d.sigma_between_pct)
        power = 0.5 * (1 + math.erf((d.effect_pct / se0 - t) / math.sqrt(2)))
        return {
            "models": m,
            "seeds_per_model": s,
            "t": t,
            "half_width": t * se0,
            "power": power,
            "half_width_if_sigma_between_0": t * se(0.0),
            "half_width_if_sigma_between_doubled": t * se(2 * d.sigma_between_pct),
        }

    def command(self) -> str:
        return f"advcurio-experiment --design=models --preset={self.cfg.preset} --output_dir={self.cfg.output_dir}"

    def preregistration(self) -> str:
        from lerobot_advcurio.experiments.transfer.layout import HELDOUT_SETS
        from lerobot_advcurio.experiments.transfer.presets import B_SEED_BASE, EXPERIMENT_PRESETS, HELDOUT_SEEDS

        d, u, z = self.design, self.design.unit, self.size()
        p = EXPERIMENT_PRESETS[self.cfg.preset]
        units = ", ".join(f"{ps}: seeds {d.seeds(k)}" for k, ps in enumerate(d.pretrain_seeds))
        return "\n".join(
            [
                "- **Question**: across pretrained models, does fine-tuning on curiously collected domain-B data "
                "lower held-out prediction error more than the same amount of randomly collected data?",
                f"- **Unit**: a pretrained model. {len(d.pretrain_seeds)} models, each pretrained with its own seed on "
                f"one shared domain-A dataset ({p.domain_a_episodes} random episodes from seed 0, the same bytes for "
                "every model), each with its own fine-tune seeds. Models and seeds: " + units + ".",
                f"- **Primary endpoint**: per model, the mean over its {d.seeds_per_model} seeds of the per-seed paired "
                f"% difference of full-frame L2, 100 (L2_random - L2_curious) / L2_random, averaged over the three "
                f"held-out sets ({', '.join(HELDOUT_SETS)}), fine-tuned on N = {u.n} episodes of each arm.",
                f"- **Decision rule**: the mean over models with a two-sided 95 % t interval at m - 1 = "
                f"{len(d.pretrain_seeds) - 1} df (t = {z['t']:.3f}): **yes** if its lower bound > 0; **no** if its "
                f"upper bound < +{u.margin_pct:g} %; otherwise **inconclusive**.",
                f"- **Sanity row, first**: random 2N = {2 * u.n} against random N by the same interval over models "
                "(margin 0); unless it says yes, the primary is not read as evidence.",
                f"- **Size and power**: variance components from the committed runs "
                f"{', '.join(f'`docs/results/{x}/metrics.json`' for x in d.sd_sources)} (one-way random effects, "
                f"model as the group): sigma_between {d.sigma_between_pct:g} %, sigma_within {d.sigma_within_pct:g} % "
                f"per seed. With {z['models']} models x {z['seeds_per_model']} seeds the expected half-width is "
                f"{z['half_width']:.2f} % and the power for a {d.effect_pct:g} % gain {z['power']:.0%}. sigma_between "
                "rests on one degree of freedom (two models): its 95 % interval runs from about 0.45x to 32x the "
                f"estimate; the half-width would be {z['half_width_if_sigma_between_0']:.2f} % with sigma_between 0 "
                f"and {z['half_width_if_sigma_between_doubled']:.2f} % with it doubled. The run reports the "
                "components it measures.",
                f"- **Budgets**: pretraining {p.pretrain_steps} steps of batch {p.pretrain_batch_size} (`{p.model_preset}`"
                f" model); fine-tunes of batch {p.finetune_batch_size} for {u.budget_steps} steps, constant learning "
                f"rate, the same for every arm and model, fixed before the run at N = {u.n} on a validation model "
                f"(`{u.budget_source}`); per seed and arm the same episode seeds ({B_SEED_BASE} + 1000 seed + i); "
                f"curious CEM {p.cem_samples} samples x {p.cem_iterations} iterations, {p.cem_elites} elites, replan "
                f"every {p.replan_interval} steps; every training stage at {d.train_threads} torch threads.",
                f"- **Held-out sets, made without a model**: random ({HELDOUT_SEEDS['random']}+), scripted "
                f"interaction ({HELDOUT_SEEDS['interaction']}+) and the push tasks solved by a straight scripted push "
                f"({HELDOUT_SEEDS['task']}+); {p.control_episodes}, {p.heldout_episodes} and {p.heldout_episodes} "
                "episodes: the same bytes for every model.",
                "- **Secondary, one Holm family of four**: the primary on each held-out set alone (three); across "
                "models, Spearman(each model's oracle rho, its gain) (one), the oracle measured on the model that "
                f"planned ({u.oracle_replans} replans). Also reported, not tested: sigma_between, sigma_within, ICC, "
                "the number of models with a positive mean.",
                "- **Units and stopping**: each model is a unit, its record committed as it finishes "
                f"(`unit_results/model_<seed>.json`, to `docs/results/models_{self.cfg.preset}/units/`), never edited; "
                "the analysis reads only committed unit files. "
                "If the run stops early, the verdict is the rule applied to the committed units at their m - 1 df, "
                "labelled as an early stop. A unit is never dropped; one that fails is rerun from its start and the "
                "rerun recorded.",
                "- **Code**: the commit this pre-registration is committed in, checked out for every unit "
                "(each unit records its commit, CPU and torch).",
                "- **Machines**: the run may continue on other CPU classes. Each unit records its machine; before "
                "the first unit on a new CPU class, `tools/fingerprint.py` remakes a committed unit's pretrained "
                "model there and records whether its pretrained-only L2 is equal. Units are analysed as they are "
                "either way; the report names each unit's CPU.",
                f"- **Command**: `{self.command()}` (one model: add `--units=[SEED]`)",
            ]
        )


__all__ = ["ModelsExperiment"]
