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
4. the report (``decisive_report``): the pre-registration, the sanity row (random 2 N against
   random N: can the experiment see data at all?), the primary verdict with its t interval, and
   the secondary rows (each held-out set), Holm-corrected.

The design is data (:class:`DecisiveDesign`, :data:`DESIGNS`); the stage plan is :meth:`plan`,
which the progress bar, resume and the report all read. Stage bodies are the four-arm
experiment's (collection, training in this process, evaluation): this class only orders them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from lerobot_advcurio.experiments.results_io import write_json
from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.experiment import (
    B_SEED_BASE,
    HELDOUT_SEEDS,
    Experiment,
    ExperimentError,
)
from lerobot_advcurio.experiments.transfer.layout import HELDOUT_SETS

# validation: fine-tune data from these episode seeds (+ 1000 v + i), evaluated on episodes from
# VALIDATION_EVAL_SEED; disjoint from the arms (100_000 + 1000 s), the held-out sets (900_000+),
# the push-task scenes (700_000+, 950_000+) and the oracle's contexts (800_000+)
VALIDATION_B_SEED = 960_000
VALIDATION_EVAL_SEED = 975_000
ARMS = ("random", "curious")  # the two collections; random is fine-tuned at N and at 2 N
RUNS = ("random_n", "random_2n", "curious_n")  # the three fine-tunes of every seed
SCHEDULES = ("constant", "cosine")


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
            or ``decisive_small`` (the first decisive run's primary endpoint); a test recomputes it.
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

    def __post_init__(self):
        if self.n < 1 or not self.budget_grid or list(self.budget_grid) != sorted(set(self.budget_grid)):
            raise ExperimentError(f"a decisive design needs n >= 1 and an increasing budget grid, got {self}")
        if min(self.budget_grid) < 1 or self.validation_seeds < 1 or self.validation_episodes < 1:
            raise ExperimentError(f"budget grid, validation seeds and episodes must be positive, got {self}")
        if self.schedule not in SCHEDULES:
            raise ExperimentError(f"schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}")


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
        assumed_sd_pct=7.21,
        sd_source="decisive_small",
    ),
}


PRESET_TABLE_START = "<!-- presets:start (written by `python tools/write_results.py presets`) -->"
PRESET_TABLE_END = "<!-- presets:end -->"


def preset_table() -> str:
    """docs/cli.md's table of the experiment presets, from :data:`EXPERIMENT_PRESETS` and
    :data:`DESIGNS` (a test keeps the page equal to it)."""
    from lerobot_advcurio.experiments.transfer.experiment import EXPERIMENT_PRESETS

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

    def __init__(self, cfg):
        super().__init__(cfg)
        if cfg.preset not in DESIGNS:
            raise ExperimentError(
                f"--design=decisive has no design for preset {cfg.preset!r}; presets with one: {', '.join(DESIGNS)}"
            )
        self.design = DESIGNS[cfg.preset]
        self.p = dataclasses.replace(self.p, oracle_replans=self.design.oracle_replans)
        if self.cfg.domain_a_root is not None:
            raise ExperimentError("--design=decisive pretrains on its own sim domain-A data: drop --domain_a_root")

    # -- bookkeeping --------------------------------------------------------------------------
    def _check_settings(self) -> None:
        super()._check_settings()
        path = self.out / "design.json"
        design = {"design": "decisive", **dataclasses.asdict(self.design)}
        if path.exists() and json.loads(path.read_text()) != json.loads(json.dumps(design)):
            raise ExperimentError(f"{self.out} holds a decisive run of another design; use another --output_dir")
        write_json(path, design)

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
    def _finetune_args(self, repo_id: str, root: Path, episodes: int, steps: int, seed: int, save_freq: int):
        from lerobot_advcurio.data.lerobot_io import video_backend

        schedule = []
        if self.design.schedule == "cosine":  # the pretrained policy's own Adam settings, decayed
            c = json.loads((self.pretrained() / "config.json").read_text())
            schedule = cosine_args(steps, c["predictor_lr"], tuple(c["predictor_betas"]), c["grad_clip_norm"])
        return [
            *schedule,
            f"--policy.path={self.pretrained()}",
            f"--policy.device={self.cfg.device}",
            "--policy.push_to_hub=false",
            f"--dataset.repo_id={repo_id}",
            f"--dataset.root={root}",
            f"--dataset.video_backend={video_backend()}",
            f"--dataset.episodes=[{','.join(str(i) for i in range(episodes))}]",
            f"--steps={steps}",
            f"--batch_size={self.p.finetune_batch_size}",
            f"--save_freq={save_freq}",
            f"--log_freq={max(1, steps // 5)}",
            "--num_workers=0",
            "--wandb.enable=false",
            f"--seed={seed}",
        ]

    def _evaluate_on(self, checkpoint: Path, repo_id: str, root: Path, path: Path) -> float:
        from lerobot_advcurio.experiments.transfer.prediction import evaluate_prediction
        from lerobot_advcurio.policy.runner import load_policy

        policy, pre, _ = load_policy(checkpoint, device=self.cfg.device)
        metrics = evaluate_prediction(policy, pre, repo_id, root, stride=self.p.eval_stride, progress=self.cfg.progress)
        write_json(path, metrics)
        return float(metrics["l2"])

    def validate(self, v: int) -> dict:
        """Validation run ``v``: random 2 N episodes from validation seeds, one fine-tune to the
        largest budget with a checkpoint at every grid value, each checkpoint's validation L2."""
        d = self.design
        name = f"validation_random_{v}"
        self.collect(name, "B", "random", 2 * d.n, first_episode_seed=VALIDATION_B_SEED + 1000 * v)
        repo_id, root = self.dataset(name)
        out = self.out / "validation" / f"run_{v}"
        eval_repo, eval_root = self.dataset("validation_eval")
        seed = VALIDATION_B_SEED + v
        curve = {}
        if d.schedule == "constant":  # one run, a checkpoint at every grid value
            step = _gcd(d.budget_grid)
            top = max(d.budget_grid)
            args = self._finetune_args(repo_id, root, 2 * d.n, top, seed=seed, save_freq=step)
            self.train(out, args, top, f"validation_{v}_finetune")
            for steps in d.budget_grid:
                checkpoint = out / "checkpoints" / f"{steps:06d}" / "pretrained_model"
                curve[steps] = self._evaluate_on(checkpoint, eval_repo, eval_root, out / f"eval_{steps}.json")
        else:  # a decayed schedule ends at its own last step: one run per grid value
            for steps in d.budget_grid:
                run = out / f"steps_{steps}"
                args = self._finetune_args(repo_id, root, 2 * d.n, steps, seed=seed, save_freq=steps)
                self.train(run, args, steps, f"validation_{v}_finetune_{steps}")
                checkpoint = run / "checkpoints" / "last" / "pretrained_model"
                curve[steps] = self._evaluate_on(checkpoint, eval_repo, eval_root, out / f"eval_{steps}.json")
        return {"curve": {str(k): v for k, v in curve.items()}}

    def choose(self) -> dict:
        d = self.design
        curves = [
            {int(k): v for k, v in json.loads((self.stages_dir / f"validation_{v}.json").read_text())["curve"].items()}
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
        repo_id, root = self.dataset(f"b_{arm}", seed)
        steps = self.chosen_steps()
        return self.train(
            self.run_dir(seed, run),
            self._finetune_args(repo_id, root, episodes, steps, seed=seed, save_freq=steps),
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
                f"- **Fine-tune steps, chosen on validation data only**: {d.validation_seeds} run(s) of random "
                f"2N episodes from validation seeds ({VALIDATION_B_SEED}+), validation set of "
                f"{d.validation_episodes} episodes ({VALIDATION_EVAL_SEED}+); grid {list(d.budget_grid)}; the "
                f"smallest value after which the next improves mean validation L2 by < {d.stop_improvement:.0%}.",
                "- **Secondary, each family Holm-corrected**: the primary comparison on each held-out set "
                f"alone (three); the oracle on the pretrained model that planned every curious arm, "
                f"{d.oracle_replans} replans: Spearman rho(D's unrealism, M's true error) and the same with the "
                "commanded motion partialled out (two).",
                f"- **Command**: `{command}`",
            ]
        )

    # -- the plan -----------------------------------------------------------------------------
    def _run(self, stage=None) -> dict:
        stage = stage or self.stage
        p, d = self.p, self.design
        self._check_settings()
        self.check_preregistration(decisive_command(self.cfg))
        stage(
            "collect_a",
            lambda: self.collect("a_random", "A", "random", p.domain_a_episodes, first_episode_seed=0),
            lambda r: f"domain A: {r['episodes']} random episodes -> {r['root']}",
        )
        stage("pretrain", self.pretrain, lambda r: f"pretrained M + D for {p.pretrain_steps} steps")
        for heldout, policy, episodes in (
            ("random", "random", p.control_episodes),
            ("interaction", "scripted", p.heldout_episodes),
        ):
            stage(
                f"heldout_{heldout}",
                lambda heldout=heldout, policy=policy, episodes=episodes: self.collect(
                    f"heldout_{heldout}", "B", policy, episodes, HELDOUT_SEEDS[heldout], annotations=True
                ),
                lambda r, heldout=heldout: f"held-out {heldout}: {r['episodes']} episodes",
            )
        stage("calibrate_control", self.calibrate_control, lambda r: f"push task: {r['distance_m']} m")
        stage(
            "heldout_task",
            lambda: self.collect(
                "heldout_task", "B", "task", p.heldout_episodes, HELDOUT_SEEDS["task"], annotations=True
            ),
            lambda r: f"held-out task: {r['episodes']} push-to-goal rollouts",
        )
        stage(
            "evaluate_pretrained",
            lambda: self.evaluate(self.pretrained(), {h: layout.pretrained_eval(self.out, h) for h in HELDOUT_SETS}),
            lambda r: "pretrained only: L2 " + ", ".join(f"{h} {r[h]['l2']:.5f}" for h in HELDOUT_SETS),
        )
        # the budget, from validation data only (before any fine-tune is evaluated on a held-out set)
        stage(
            "validation_eval_set",
            lambda: self.collect("validation_eval", "B", "random", d.validation_episodes, VALIDATION_EVAL_SEED),
            lambda r: f"validation set: {r['episodes']} random episodes (seeds from {VALIDATION_EVAL_SEED})",
        )
        for v in range(d.validation_seeds):
            stage(
                f"validation_{v}",
                lambda v=v: self.validate(v),
                lambda r: "validation L2 by steps: " + ", ".join(f"{k}: {x:.5f}" for k, x in r["curve"].items()),
            )
        stage("choose_budget", self.choose, lambda r: f"fine-tune budget: {r['steps']} steps ({r['rule']})")
        for seed in p.seeds:
            first = B_SEED_BASE + 1000 * seed
            for arm, episodes in (("random", 2 * d.n), ("curious", d.n)):
                stage(
                    f"seed{seed}_collect_{arm}",
                    lambda arm=arm, episodes=episodes, seed=seed, first=first: self.collect(
                        f"b_{arm}", "B", arm, episodes, first_episode_seed=first, run_seed=seed
                    ),
                    lambda r, arm=arm: f"domain B: {r['episodes']} {arm} episodes",
                )
            for run in RUNS:
                stage(
                    f"seed{seed}_{run}_finetune",
                    lambda seed=seed, run=run: self.finetune(seed, run),
                    lambda r, run=run: f"fine-tuned {run}",
                )
                stage(
                    f"seed{seed}_{run}_evaluate",
                    lambda seed=seed, run=run: self.evaluate(
                        self.run_dir(seed, run) / "checkpoints" / "last" / "pretrained_model",
                        {h: self.run_eval(seed, run, h) for h in HELDOUT_SETS},
                    ),
                    lambda r, run=run: f"{run}: L2 " + ", ".join(f"{h} {r[h]['l2']:.5f}" for h in HELDOUT_SETS),
                )
        # secondary, after every seed: does D's unrealism track M's true error on the model that planned?
        stage(
            "oracle_pretrained",
            lambda: self.oracle(self.pretrained(), "pretrained"),
            lambda r: f"oracle on the pretrained model that planned: Spearman rho {r['rho']:+.2f}",
        )
        return stage("report", self.report, lambda r: f"report -> {r['report']}")

    def report(self, *_) -> dict:
        from lerobot_advcurio.experiments.transfer.decisive_report import write_decisive_results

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
            design=dataclasses.asdict(self.design),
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


def decisive_command(cfg) -> str:
    """The command that makes (and resumes) this run."""
    args = ["advcurio-experiment", "--design=decisive", f"--preset={cfg.preset}", f"--output_dir={cfg.output_dir}"]
    if cfg.seeds is not None:
        args.append(f"--seeds=[{','.join(map(str, cfg.seeds))}]")
    return " ".join(args)
