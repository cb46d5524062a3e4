"""The decisive comparison: do curious data beat random data? One pre-registered endpoint.

``advcurio-experiment --design=decisive`` runs, for the preset's model scale:

1. domain A and pretraining, the three held-out domain-B sets and the push-task calibration, exactly
   as the four-arm experiment makes them (same seeds, same stages);
2. **the fine-tune budget, chosen on validation data only**: random domain-B data at the largest N
   (2 N) from validation episode seeds, fine-tuned for the largest step count of ``budget_grid``
   with a checkpoint at every grid value; each checkpoint's L2 on a validation set (its own episode
   seeds) is measured, and the budget is the smallest grid value after which the next one improves
   validation L2 by less than ``stop_improvement`` (the largest when every step helps). No held-out
   set is read;
3. per seed: random episodes (2 N) and curious episodes (N) from the same episode seeds (the same
   initial scenes), then three fine-tunes of the pretrained model with the chosen budget: random
   on its first N, random on all 2 N, curious on its N; each evaluated on the three held-out sets;
4. the report (``report.decisive``): the pre-registration, the sanity row (random 2 N against
   random N: can the experiment see data at all?), the primary verdict with its t interval, and
   the secondary rows (each held-out set), Holm-corrected.

The design is data (:class:`DecisiveDesign`, :data:`DESIGNS`); its stage plan is
``transfer.plan.decisive_plan``, which the progress bar, resume and the report all read. Stage bodies
are the four-arm experiment's (``transfer.stages``); this module adds the validation, the budget
choice, the three fine-tunes per seed and the pre-registration.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from lerobot_advcurio.experiments.results_io import write_json
from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.arms import ARM_ENTRIES
from lerobot_advcurio.experiments.transfer.experiment import Experiment
from lerobot_advcurio.experiments.transfer.layout import HELDOUT_SETS
from lerobot_advcurio.experiments.transfer.presets import (
    B_SEED_BASE,
    COLLECTIONS,
    DEFAULT_PRETRAIN_SEED,
    DESIGNS,
    RUNS,
    VALIDATION_B_SEED,
    VALIDATION_EVAL_SEED,
    DecisiveDesign,
    ExperimentError,
    reproducibility_flags,
)
from lerobot_advcurio.experiments.transfer.seeds import validation_seed
from lerobot_advcurio.experiments.transfer.stages import evaluation, training

REPO_ROOT = Path(__file__).resolve().parents[3]  # a fixed budget's source is a committed file


def cosine_args(steps: int, lr: float, betas: tuple[float, float], grad_clip_norm: float) -> list[str]:
    """lerobot-train flags for LeRobot's Adam and cosine scheduler in place of the policy's
    constant-rate preset: the same Adam (the policy's two parameter groups keep their own rates,
    which the schedule scales alike), decayed to 1 % of them at ``steps``, no warm-up."""
    return [
        "--use_policy_training_preset=false",
        "--optimizer.type=adam",
        f"--optimizer.lr={lr}",
        f"--optimizer.betas=[{betas[0]},{betas[1]}]",
        f"--optimizer.grad_clip_norm={grad_clip_norm}",
        "--scheduler.type=cosine_decay_with_warmup",
        "--scheduler.num_warmup_steps=0",
        f"--scheduler.num_decay_steps={steps}",
        f"--scheduler.peak_lr={lr}",
        f"--scheduler.decay_lr={lr / 100}",
    ]


def choose_budget(curve: dict[int, float], stop_improvement: float) -> int:
    """The smallest budget after which the next one improves validation L2 by less than
    ``stop_improvement`` (relative); the largest budget when every step helps."""
    steps = sorted(curve)
    for a, b in zip(steps, steps[1:], strict=False):
        if curve[b] > curve[a] * (1.0 - stop_improvement):
            return a
    return steps[-1]


class DecisiveExperiment(Experiment):
    """The decisive design on top of the four-arm experiment's stage bodies (see the module doc)."""

    ARMS = tuple(a for a in ARM_ENTRIES if a.name in COLLECTIONS)
    DESIGN = "decisive"

    def __init__(self, cfg, design: DecisiveDesign | None = None):
        super().__init__(cfg)
        if design is None and cfg.preset not in DESIGNS:
            raise ExperimentError(
                f"--design=decisive has no design for preset {cfg.preset!r}; presets with one: {', '.join(DESIGNS)}"
            )
        self.design = DESIGNS[cfg.preset] if design is None else design
        self.p = dataclasses.replace(self.p, oracle_replans=self.design.oracle_replans)
        if self.cfg.domain_a_root is not None:
            raise ExperimentError("--design=decisive pretrains on its own sim domain-A data: drop --domain_a_root")

    # -- bookkeeping --------------------------------------------------------------------------
    def plan(self):
        from lerobot_advcurio.experiments.transfer.plan import decisive_plan

        return decisive_plan(self)

    def prepare(self) -> None:
        """The four-arm experiment's settings check, the design's, and the pre-registration's."""
        super().prepare()
        path = self.out / "design.json"
        design = {"design": "decisive", **self.design.record()}
        if path.exists() and json.loads(path.read_text()) != json.loads(json.dumps(design)):
            raise ExperimentError(f"{self.out} holds a decisive run of another design; use another --output_dir")
        write_json(path, design)
        self.check_preregistration(decisive_command(self.cfg))

    def check_preregistration(self, command: str) -> None:
        """The run's folder holds its pre-registration; a folder whose pre-registration says
        something else is refused (the design, seeds or command changed)."""
        path = self.out / "preregistration.md"
        text = self.preregistration(command) + "\n"
        if path.is_file():  # e.g. the committed copy, put there before the run (notes may follow the text)
            if not path.read_text().startswith(text):
                raise ExperimentError(
                    f"{path} pre-registers another run (its design, seeds or command differ); use another --output_dir"
                )
            return
        self.out.mkdir(parents=True, exist_ok=True)
        path.write_text(text)

    def budget_file(self) -> Path:
        return self.out / "budget.json"

    def chosen_steps(self) -> int:
        return int(json.loads(self.budget_file().read_text())["steps"])

    def run_eval(self, seed: int, run: str, heldout: str) -> Path:
        return self.out / f"seed_{seed}" / "eval" / heldout / f"{run}.json"

    def run_dir(self, seed: int, run: str) -> Path:
        return self.out / f"seed_{seed}" / "train" / run

    # -- stage bodies -------------------------------------------------------------------------
    def _finetune_args(self, dataset: tuple[str, Path], episodes: int, steps: int, seed: int, save_freq: int):
        schedule = []
        if self.design.schedule == "cosine":  # the pretrained policy's own Adam settings, decayed
            c = json.loads((self.pretrained() / "config.json").read_text())
            schedule = cosine_args(steps, c["predictor_lr"], tuple(c["predictor_betas"]), c["grad_clip_norm"])
        return training.finetune_args(self, dataset, episodes, steps, seed, save_freq=save_freq, schedule=schedule)

    def _evaluate_on(self, checkpoint: Path, path: Path) -> float:
        return float(evaluation.evaluate_on(self, checkpoint, self.dataset("validation_eval"), path)["l2"])

    def validate(self, v: int) -> dict:
        """Validation run ``v``: random 2 N episodes from validation seeds, one fine-tune to the
        largest budget with a checkpoint at every grid value, each checkpoint's validation L2."""
        d = self.design
        name = f"validation_random_{v}"
        from lerobot_advcurio.experiments.transfer.stages.collection import collect

        collect(self, name, "B", "random", 2 * d.n, first_episode_seed=validation_seed(v))
        data = self.dataset(name)
        out = self.out / "validation" / f"run_{v}"
        seed = VALIDATION_B_SEED + v
        curve = {}
        if d.schedule == "constant":  # one run, a checkpoint at every grid value
            step = _gcd(d.budget_grid)
            top = max(d.budget_grid)
            args = self._finetune_args(data, 2 * d.n, top, seed=seed, save_freq=step)
            training.train(self, out, args, top, f"validation_{v}_finetune")
            for steps in d.budget_grid:
                checkpoint = out / "checkpoints" / f"{steps:06d}" / "pretrained_model"
                curve[steps] = self._evaluate_on(checkpoint, out / f"eval_{steps}.json")
        else:  # a decayed schedule ends at its own last step: one run per grid value
            for steps in d.budget_grid:
                run = out / f"steps_{steps}"
                args = self._finetune_args(data, 2 * d.n, steps, seed=seed, save_freq=steps)
                training.train(self, run, args, steps, f"validation_{v}_finetune_{steps}")
                checkpoint = run / "checkpoints" / "last" / "pretrained_model"
                curve[steps] = self._evaluate_on(checkpoint, out / f"eval_{steps}.json")
        return {"curve": {str(k): v for k, v in curve.items()}}

    @property
    def scripted_task(self) -> bool:
        """Whether the held-out task set is made without a model (``task_set="scripted"``)."""
        return self.design.task_set == "scripted"

    def choose(self) -> dict:
        d = self.design
        if d.budget_steps is not None:  # fixed before the run by a committed validation study
            study = json.loads((REPO_ROOT / d.budget_source).read_text())
            result = {
                "steps": d.budget_steps,
                "rule": f"fixed before the run, chosen at N = {d.n} on a validation model ({d.budget_source})",
                "mean_validation_l2": study["mean_curve_n"],
                "runs": len([r for r in study["runs"].values() if r["episodes"] == d.n]),
            }
            write_json(self.budget_file(), result)
            return result
        curves = [
            {
                int(k): v
                for k, v in json.loads((self.runner.stages_dir / f"validation_{v}.json").read_text())["curve"].items()
            }
            for v in range(d.validation_seeds)
        ]
        mean = {s: sum(c[s] for c in curves) / len(curves) for s in d.budget_grid}
        steps = choose_budget(mean, d.stop_improvement)
        result = {
            "steps": steps,
            "rule": f"smallest grid value after which the next improves mean validation L2 by < {d.stop_improvement:.0%}",
            "mean_validation_l2": {str(k): v for k, v in mean.items()},
            "runs": len(curves),
        }
        write_json(self.budget_file(), result)
        return result

    def finetune(self, seed: int, run: str) -> dict:
        arm, episodes = {"random_n": ("random", self.design.n), "random_2n": ("random", 2 * self.design.n)}.get(
            run, ("curious", self.design.n)
        )
        steps = self.chosen_steps()
        return training.train(
            self,
            self.run_dir(seed, run),
            self._finetune_args(self.dataset(f"b_{arm}", seed), episodes, steps, seed=seed, save_freq=steps),
            steps,
            f"seed{seed}_{run}_finetune",
        )

    def preregistration(self, command: str) -> str:
        """The pre-registration of this run, from its design, preset and seeds (markdown)."""
        d, p = self.design, self.p
        from lerobot_advcurio.experiments.decision import Z_80, Z_975, seeds_for_power, t_quantile

        n_seeds = len(p.seeds)
        t = t_quantile(0.975, n_seeds - 1) if n_seeds > 1 else float("nan")
        wanted = seeds_for_power(d.assumed_sd_pct, d.effect_pct)
        if n_seeds > 2:
            shift = d.effect_pct * math.sqrt(n_seeds - 2) / d.assumed_sd_pct - Z_975
            power = 0.5 * (1 + math.erf(shift / math.sqrt(2)))
            detectable = (Z_975 + Z_80) * d.assumed_sd_pct / math.sqrt(n_seeds - 2)
            power_line = (
                f"with {n_seeds} seeds the power for a {d.effect_pct:g} % gain is {power:.0%}, and 80 % power is "
                f"reached for a gain of {detectable:.1f} %"
            )
        else:
            power_line = f"{n_seeds} seed(s): no power (a preview)"
        return "\n".join(
            [
                "- **Question**: does fine-tuning on curiously collected domain-B data lower held-out prediction "
                "error more than the same amount of randomly collected data?",
                f"- **Primary endpoint**: per seed, the paired % difference of full-frame L2, "
                f"100 (L2_random - L2_curious) / L2_random, averaged over the three held-out sets "
                f"({', '.join(HELDOUT_SETS)}), for models fine-tuned on N = {d.n} episodes of each arm.",
                f"- **Decision rule**: two-sided 95 % t interval over seeds (t = {t:.3f} at {n_seeds - 1} df): "
                f"**yes** if its lower bound > 0; **no** if its upper bound < +{d.margin_pct:g} % (no useful "
                "gain); otherwise **inconclusive**. No spread or fewer than two seeds: inconclusive.",
                f"- **Sanity row, first**: random 2N = {2 * d.n} against random N = {d.n} by the same interval; "
                "unless it says yes, the primary is not read as evidence.",
                f"- **Seeds**: {list(p.seeds)} ({n_seeds}).",
                f"- **Power**: the endpoint's per-seed SD in the committed `{d.sd_source}` run "
                f"(`docs/results/{d.sd_source}/metrics.json`) was {d.assumed_sd_pct:g} %; "
                f"{wanted} seeds would detect a {d.effect_pct:g} % gain at 80 % power (two-sided 5 %); "
                f"{power_line}.",
                f"- **Budgets**: domain A {p.domain_a_episodes} random episodes, pretraining {p.pretrain_steps} "
                f"steps of batch {p.pretrain_batch_size} (`{p.model_preset}` model); per seed and arm the same "
                f"episode seeds ({B_SEED_BASE} + 1000 seed + i); curious CEM {p.cem_samples} samples x "
                f"{p.cem_iterations} iterations, {p.cem_elites} elites, replan every {p.replan_interval} steps; "
                f"fine-tune batch {p.finetune_batch_size}, the same steps for every run, learning rate "
                + (
                    "constant (the policy's preset)"
                    if d.schedule == "constant"
                    else "cosine-decayed from the pretrained policy's rates to 1 % of them at the last step"
                )
                + ".",
                (
                    f"- **Fine-tune steps, chosen on validation data only**: {d.validation_seeds} run(s) of random "
                    f"2N episodes from validation seeds ({VALIDATION_B_SEED}+), validation set of "
                    f"{d.validation_episodes} episodes ({VALIDATION_EVAL_SEED}+); grid {list(d.budget_grid)}; the "
                    f"smallest value after which the next improves mean validation L2 by < {d.stop_improvement:.0%}."
                    if d.budget_steps is None
                    else f"- **Fine-tune steps, fixed before the run**: {d.budget_steps}, chosen at N = {d.n} on a "
                    f"validation model (`{d.budget_source}`)."
                ),
                *(
                    ["- **Held-out task set**: the push tasks solved by a straight scripted push (no model)."]
                    if d.task_set == "scripted"
                    else []
                ),
                "- **Secondary, each family Holm-corrected**: the primary comparison on each held-out set "
                f"alone (three); the oracle on the pretrained model that planned every curious arm, "
                f"{d.oracle_replans} replans: Spearman rho(D's unrealism, M's true error) and the same with the "
                "commanded motion partialled out (two).",
                *reproducibility_lines(self.cfg),
                f"- **Command**: `{command}`",
            ]
        )

    def report(self, *_) -> dict:
        from lerobot_advcurio.experiments.transfer.report.decisive import write_decisive_results

        l2 = {
            str(seed): {run: {h: _l2(self.run_eval(seed, run, h)) for h in HELDOUT_SETS} for run in RUNS}
            for seed in self.p.seeds
        }
        pretrained = {h: _l2(layout.pretrained_eval(self.out, h)) for h in HELDOUT_SETS}
        oracle_path = layout.oracle_file(self.out, "pretrained")
        records = json.loads(oracle_path.read_text())["records"] if oracle_path.is_file() else []
        oracle = {
            key: [r[key] for r in records if r.get(key) is not None]
            for key in ("rho", "rho_given_motion", "rho_motion_error")
        }
        return write_decisive_results(
            self.out,
            design=self.design.record(),
            preset=self.cfg.preset,
            seeds=list(self.p.seeds),
            l2=l2,
            pretrained_l2=pretrained,
            oracle=oracle,
            budget=json.loads(self.budget_file().read_text()),
            timings=dict(self.timings),
            settings=self.settings,
        )


def _l2(path: Path) -> float | None:
    return float(json.loads(path.read_text())["l2"]) if path.is_file() else None


def _gcd(values) -> int:
    import math

    g = 0
    for v in values:
        g = math.gcd(g, int(v))
    return g


def reproducibility_lines(cfg) -> list[str]:
    """The pre-registration's lines on the pretraining seed and the training threads, where the
    run sets them (runs before these flags existed pre-registered neither)."""
    lines = []
    if cfg.pretrain_seed != DEFAULT_PRETRAIN_SEED:
        lines.append(f"- **Pretraining seed**: {cfg.pretrain_seed}.")
    if cfg.train_threads is not None:
        lines.append(
            f"- **Threads**: every training stage runs with {cfg.train_threads} torch thread(s), "
            "fixed (the count changes a trained model's bits); a stage that cannot have them stops."
        )
    return lines


def decisive_command(cfg) -> str:
    """The command that makes (and resumes) this run."""
    args = ["advcurio-experiment", "--design=decisive", f"--preset={cfg.preset}", f"--output_dir={cfg.output_dir}"]
    if cfg.seeds is not None:
        args.append(f"--seeds=[{','.join(map(str, cfg.seeds))}]")
    args += reproducibility_flags(cfg)
    return " ".join(args)
