"""The transfer experiment's designs as stage plans: which stages run, in which order, what each reads
and writes, and the body that makes it (``transfer.stages``).

:func:`arms_plan` is the four-arm design (every arm of ``ex.arms`` at every N, three held-out sets,
control, oracle); :func:`decisive_plan` is the pre-registered curious-vs-random design
(``transfer.decisive``). Both are built from the resolved preset without running anything, so the
progress bar, ``planned_stages``, resume and the compute accounting all read the same list.
"""

from __future__ import annotations

from lerobot_advcurio.experiments.runner import Stage
from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.layout import HELDOUT_SETS
from lerobot_advcurio.experiments.transfer.presets import (
    DOMAIN_A_HELDOUT_SEED,
    HELDOUT_SEEDS,
    RUNS,
    VALIDATION_EVAL_SEED,
)
from lerobot_advcurio.experiments.transfer.seeds import arm_seed
from lerobot_advcurio.experiments.transfer.stages import collection, evaluation, training


def _l2_line(r: dict) -> str:
    return ", ".join(f"{h} {r[h]['l2']:.5f}" for h in HELDOUT_SETS)


def shared_stages(ex) -> list[Stage]:
    """Domain A and pretraining, then the held-out domain-B sets and the push task's calibration,
    before any arm collects; both designs start with these."""
    p, out = ex.p, ex.out
    plan = []
    if ex.cfg.domain_a_root is None:
        plan.append(
            Stage(
                "collect_a",
                lambda: collection.collect(ex, "a_random", "A", "random", p.domain_a_episodes, first_episode_seed=0),
                lambda r: f"domain A: {r['episodes']} random episodes -> {r['root']}",
                kind="collect_random",
                output=ex.dataset("a_random")[1],
            )
        )
    plan.append(
        Stage(
            "pretrain",
            lambda: training.pretrain(ex),
            lambda r: f"pretrained M + D for {p.pretrain_steps} steps -> {r['checkpoint']}",
            kind="pretrain",
            inputs=("collect_a",) if ex.cfg.domain_a_root is None else (),
            output=ex.pretrained(),
        )
    )
    if ex.needs_ensemble:
        plan.append(
            Stage(
                "pretrain_ensemble",
                lambda: training.pretrain_ensemble(ex),
                lambda r: f"pretrained a {p.ensemble_size}-predictor ensemble for the disagreement arm",
                kind="pretrain",
                inputs=plan[-1].inputs,
                output=ex.checkpoint("ensemble"),
            )
        )
    for heldout, policy, episodes in (
        ("random", "random", p.control_episodes),
        ("interaction", "scripted", p.heldout_episodes),
    ):
        plan.append(
            Stage(
                f"heldout_{heldout}",
                lambda heldout=heldout, policy=policy, episodes=episodes: collection.collect(
                    ex, f"heldout_{heldout}", "B", policy, episodes, HELDOUT_SEEDS[heldout], annotations=True
                ),
                lambda r, heldout=heldout, policy=policy: (
                    f"held-out {heldout}: {r['episodes']} {'scripted ' if policy == 'scripted' else ''}episodes "
                    f"(seeds from {HELDOUT_SEEDS[heldout]})"
                ),
                kind="collect_random",
                group=heldout,
                output=layout.heldout_dataset(out, heldout),
            )
        )
    if not ex.scripted_task:
        plan += _planned_task_stages(ex)
    else:  # the task set without a model: no calibration, nothing read from the pretraining
        plan.append(
            Stage(
                "heldout_task",
                lambda: collection.collect(
                    ex,
                    "heldout_task",
                    "B",
                    "task_scripted",
                    p.heldout_episodes,
                    HELDOUT_SEEDS["task"],
                    annotations=True,
                ),
                lambda r: (
                    f"held-out task: {r['episodes']} scripted straight pushes (seeds from {HELDOUT_SEEDS['task']})"
                ),
                kind="collect_random",
                group="task",
                output=layout.heldout_dataset(out, "task"),
            )
        )
    plan.append(
        Stage(
            "evaluate_pretrained",
            lambda: evaluation.evaluate(ex, ex.pretrained(), {h: layout.pretrained_eval(out, h) for h in HELDOUT_SETS}),
            lambda r: "pretrained only: L2 " + _l2_line(r),
            kind="evaluate",
            group=layout.PRETRAINED_ONLY,
            inputs=("pretrain", *(f"heldout_{h}" for h in HELDOUT_SETS)),
            output=layout.pretrained_eval(out, HELDOUT_SETS[0]).parent,
        )
    )
    return plan


def _planned_task_stages(ex) -> list[Stage]:
    """The push task's calibration on the pretrained model, then the held-out task set of its
    push-to-goal rollouts."""
    p, out = ex.p, ex.out
    plan = []
    plan.append(
        Stage(
            "calibrate_control",
            lambda: evaluation.calibrate_control(ex),
            lambda r: (
                f"push task: {r['distance_m']} m in {r['steps']} steps, pretrained-only success "
                f"{100 * r['validation_success_rate']:.0f}% on validation scenes"
                f"{'' if r['in_band'] else ' (no candidate in the band: closest taken)'}"
            ),
            kind="control",
            inputs=("pretrain",),
            output=layout.calibration_file(out),
        )
    )
    plan.append(
        Stage(
            "heldout_task",
            lambda: collection.collect(
                ex, "heldout_task", "B", "task", p.heldout_episodes, HELDOUT_SEEDS["task"], annotations=True
            ),
            lambda r: f"held-out task: {r['episodes']} push-to-goal rollouts (seeds from {HELDOUT_SEEDS['task']})",
            kind="collect_planning",
            group="task",
            inputs=("pretrain", "calibrate_control"),
            output=layout.heldout_dataset(out, "task"),
        )
    )
    return plan


def arms_plan(ex) -> list[Stage]:
    """The four-arm design (module docstring of ``transfer.experiment``), for the arms ``ex.arms``."""
    p, out = ex.p, ex.out
    plan = shared_stages(ex)
    if ex.cfg.domain_a_root is None:
        plan += [
            Stage(
                "heldout_a",
                lambda: collection.collect(
                    ex, "a_heldout", "A", "random", p.control_episodes, first_episode_seed=DOMAIN_A_HELDOUT_SEED
                ),
                lambda r: f"held-out domain A: {r['episodes']} random episodes",
                kind="collect_random",
                output=ex.dataset("a_heldout")[1],
            ),
            Stage(
                "evaluate_domain_a",
                lambda: evaluation.evaluate_domain_a(ex),
                lambda r: (
                    f"pretrained on held-out domain A: L2 {r['l2']:.5f} vs copy-last-frame {r['copy_last_frame_l2']:.5f}"
                ),
                kind="evaluate",
                inputs=("pretrain", "heldout_a"),
                output=layout.domain_a_eval(out),
            ),
        ]
    plan.append(
        Stage(
            "oracle_pretrained",
            lambda: evaluation.oracle(ex, ex.pretrained(), "pretrained"),
            lambda r: f"oracle on the pretrained model: Spearman rho {r['rho']:+.2f}",
            kind="oracle",
            inputs=("pretrain",),
            output=layout.oracle_file(out, "pretrained"),
        )
    )
    for seed in p.seeds:
        plan += _seed_stages(ex, seed)
    # wall time = the stages' own times, so a resumed experiment reports its full cost
    plan.append(
        Stage(
            "report",
            lambda: ex.report(sum(ex.runner.timings.values())),
            lambda r: f"report -> {r['report']}",
            kind="report",
            inputs=tuple(s.name for s in plan),
            output=out / "metrics.json",
        )
    )
    return plan


def _seed_stages(ex, seed: int) -> list[Stage]:
    """One seed of the four-arm design: every arm collects (the same episode seeds: the same initial
    scenes), the online arms' oracle, a fine-tune and evaluation per arm and N, then the control."""
    p, out = ex.p, ex.out
    plan = []
    for arm in ex.arms:
        plan.append(
            Stage(
                f"seed{seed}_collect_{arm.name}",
                lambda arm=arm: collection.collect_arm(ex, seed, arm),
                lambda r, arm=arm: f"domain B: {r['episodes']} {arm.name} episodes -> {r['root']}",
                kind="collect_planning" if arm.checkpoint is not None else "collect_random",
                group=arm.name,
                seed=seed,
                inputs=arm.needs,
                output=layout.arm_dataset(out, seed, arm.name),
            )
        )
    for arm in (a for a in ex.arms if a.online):
        plan.append(
            Stage(
                f"seed{seed}_oracle_online",
                lambda arm=arm: evaluation.oracle(
                    ex, evaluation.last_refit(ex, seed, arm.name), layout.online_last_name(seed)
                ),
                lambda r: f"oracle on the online arm's last refit: Spearman rho {r['rho']:+.2f}",
                kind="oracle",
                group=arm.name,
                seed=seed,
                inputs=(f"seed{seed}_collect_{arm.name}",),
                output=layout.oracle_file(out, layout.online_last_name(seed)),
            )
        )
    heldout = tuple(f"heldout_{h}" for h in HELDOUT_SETS)
    for n in p.sample_counts:
        for arm in ex.arms:
            tag = f"seed{seed}_{arm.name}_n{n}"
            plan.append(
                Stage(
                    f"{tag}_finetune",
                    lambda arm=arm, n=n, tag=tag: training.train(
                        ex,
                        out / f"seed_{seed}" / "train" / f"{arm.name}_n{n}",
                        training.finetune_args(ex, ex.dataset(f"b_{arm.name}", seed), n, p.finetune_steps, seed),
                        p.finetune_steps,
                        f"{tag}_finetune",
                    ),
                    lambda r, arm=arm, n=n: f"fine-tuned on {n} {arm.name} episodes",
                    kind="finetune",
                    group=arm.name,
                    seed=seed,
                    inputs=("pretrain", f"seed{seed}_collect_{arm.name}"),
                    output=layout.finetune_checkpoint(out, seed, arm.name, n),
                )
            )
            plan.append(
                Stage(
                    f"{tag}_evaluate",
                    lambda arm=arm, n=n: evaluation.evaluate(
                        ex,
                        layout.finetune_checkpoint(out, seed, arm.name, n),
                        {h: layout.arm_eval(out, seed, h, arm.name, n) for h in HELDOUT_SETS},
                    ),
                    lambda r, arm=arm, n=n: f"{arm.name} N={n}: L2 " + _l2_line(r),
                    kind="evaluate",
                    group=arm.name,
                    seed=seed,
                    inputs=(f"{tag}_finetune", *heldout),
                    output=layout.arm_eval(out, seed, HELDOUT_SETS[0], arm.name, n).parent,
                )
            )
    top = max(p.sample_counts)  # the control runs with the models of the largest N
    plan.append(  # the baseline of the baselines: how well the model controls before any fine-tune
        Stage(
            f"seed{seed}_control_pretrained",
            lambda: evaluation.control(
                ex,
                ex.pretrained(),
                seed,
                layout.control_file(out, seed, layout.PRETRAINED_ONLY, 0),
                desc="control pretrained",
            ),
            lambda r: f"push-to-goal with the pretrained model alone: success {100 * r['success_rate']:.0f}%",
            kind="control",
            group=layout.PRETRAINED_ONLY,
            seed=seed,
            inputs=("pretrain", "calibrate_control"),
            output=layout.control_file(out, seed, layout.PRETRAINED_ONLY, 0),
        )
    )
    for arm in ex.arms:
        plan.append(
            Stage(
                f"seed{seed}_control_{arm.name}",
                lambda arm=arm: evaluation.control(
                    ex,
                    layout.finetune_checkpoint(out, seed, arm.name, top),
                    seed,
                    layout.control_file(out, seed, arm.name, top),
                    desc=f"control {arm.name}",
                ),
                lambda r, arm=arm: (
                    f"push-to-goal with the {arm.name} N={top} model: success {100 * r['success_rate']:.0f}%"
                ),
                kind="control",
                group=arm.name,
                seed=seed,
                inputs=(f"seed{seed}_{arm.name}_n{top}_finetune", "calibrate_control"),
                output=layout.control_file(out, seed, arm.name, top),
            )
        )
    return plan


def _validation_stages(ex) -> list[Stage]:
    """The fine-tune budget's validation runs (random 2 N data from validation seeds, their own
    validation set): what ``choose_budget`` reads when the design does not fix the budget."""
    d, out = ex.design, ex.out
    plan = []
    plan.append(
        Stage(
            "validation_eval_set",
            lambda: collection.collect(
                ex, "validation_eval", "B", "random", d.validation_episodes, VALIDATION_EVAL_SEED
            ),
            lambda r: f"validation set: {r['episodes']} random episodes (seeds from {VALIDATION_EVAL_SEED})",
            kind="collect_random",
            output=ex.dataset("validation_eval")[1],
        )
    )
    for v in range(d.validation_seeds):
        plan.append(
            Stage(
                f"validation_{v}",
                lambda v=v: ex.validate(v),
                lambda r: "validation L2 by steps: " + ", ".join(f"{k}: {x:.5f}" for k, x in r["curve"].items()),
                kind="finetune",
                group="validation",
                inputs=("pretrain", "validation_eval_set"),
                output=out / "validation" / f"run_{v}",
            )
        )
    return plan


def decisive_plan(ex) -> list[Stage]:
    """The decisive design (``transfer.decisive``): the shared stages, the fine-tune budget from
    validation data only (before any fine-tune meets a held-out set), per seed random (2 N) and curious
    (N) data with three fine-tunes, then the oracle on the model that planned, and the report."""
    p, d, out = ex.p, ex.design, ex.out
    plan = shared_stages(ex)
    plan += _validation_stages(ex) if d.budget_steps is None else []
    plan.append(
        Stage(
            "choose_budget",
            ex.choose,
            lambda r: f"fine-tune budget: {r['steps']} steps ({r['rule']})",
            kind="choose",
            inputs=tuple(f"validation_{v}" for v in range(d.validation_seeds)) if d.budget_steps is None else (),
            output=ex.budget_file(),
        )
    )
    heldout = tuple(f"heldout_{h}" for h in HELDOUT_SETS)
    for seed in p.seeds:
        first = arm_seed(seed)
        for arm, episodes in (("random", 2 * d.n), ("curious", d.n)):
            plan.append(
                Stage(
                    f"seed{seed}_collect_{arm}",
                    lambda arm=arm, episodes=episodes, seed=seed, first=first: collection.collect(
                        ex, f"b_{arm}", "B", arm, episodes, first_episode_seed=first, run_seed=seed
                    ),
                    lambda r, arm=arm: f"domain B: {r['episodes']} {arm} episodes",
                    kind="collect_planning" if arm == "curious" else "collect_random",
                    group=arm,
                    seed=seed,
                    inputs=("pretrain",) if arm == "curious" else (),
                    output=layout.arm_dataset(out, seed, arm),
                )
            )
        for run in RUNS:
            arm = "curious" if run.startswith("curious") else "random"
            plan += [
                Stage(
                    f"seed{seed}_{run}_finetune",
                    lambda seed=seed, run=run: ex.finetune(seed, run),
                    lambda r, run=run: f"fine-tuned {run}",
                    kind="finetune",
                    group=run,
                    seed=seed,
                    inputs=("choose_budget", f"seed{seed}_collect_{arm}"),
                    output=ex.run_dir(seed, run),
                ),
                Stage(
                    f"seed{seed}_{run}_evaluate",
                    lambda seed=seed, run=run: evaluation.evaluate(
                        ex,
                        ex.run_dir(seed, run) / "checkpoints" / "last" / "pretrained_model",
                        {h: ex.run_eval(seed, run, h) for h in HELDOUT_SETS},
                    ),
                    lambda r, run=run: f"{run}: L2 " + _l2_line(r),
                    kind="evaluate",
                    group=run,
                    seed=seed,
                    inputs=(f"seed{seed}_{run}_finetune", *heldout),
                    output=ex.run_eval(seed, run, HELDOUT_SETS[0]).parent.parent,
                ),
            ]
    # secondary, after every seed: does D's unrealism track M's true error on the model that planned?
    plan.append(
        Stage(
            "oracle_pretrained",
            lambda: evaluation.oracle(ex, ex.pretrained(), "pretrained"),
            lambda r: f"oracle on the pretrained model that planned: Spearman rho {r['rho']:+.2f}",
            kind="oracle",
            inputs=("pretrain",),
            output=layout.oracle_file(out, "pretrained"),
        )
    )
    plan.append(
        Stage(
            "report",
            ex.report,
            lambda r: f"report -> {r['report']}",
            kind="report",
            inputs=tuple(s.name for s in plan),
            output=out / "report.md",
        )
    )
    return plan
