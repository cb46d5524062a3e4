"""Validation-only study that chooses the model-level run's fine-tune steps at the primary's arm size N.

    python tools/budget_study.py OUTPUT_DIR STUDY_JSON

On a *validation* model (the ``small`` preset pretrained with ``--pretrain_seed=VALIDATION_MODEL_SEED``,
a seed no unit of the run uses) and domain-B *validation* data only (episode seeds from 960000, two
draws; evaluated on 8 episodes from 975000; no held-out set is collected or read), it fine-tunes on
N = 2 and on 2N = 4 random episodes with a checkpoint every 10 steps up to 120, and records each
checkpoint's validation L2. Two rules are applied to the mean N curve: the decisive design's
(``choose_budget``: the first grid value after which the next improves by < 1 %) and the smallest
grid value within 1 % of the curve's minimum; a choice at either end of the grid is flagged (the
grid must then be extended before it is used). The 2N curve at the chosen budget shows whether the
sanity row (2N against N) could be an overfitting artefact of the N arm.

Training stages run at two torch threads (fixed). Resumable: rerun the same command. Writes
STUDY_JSON.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

VALIDATION_MODEL_SEED = 2000  # the units' pretraining seeds start above it
N, DRAWS, EVERY, TOP = 2, 2, 10, 120


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    out, study_json = Path(argv[0]), Path(argv[1])
    from lerobot_advcurio.experiments.runner import Stage
    from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment, choose_budget
    from lerobot_advcurio.experiments.transfer.presets import ExperimentConfig
    from lerobot_advcurio.experiments.transfer.seeds import VALIDATION_B_SEED, VALIDATION_EVAL_SEED, validation_seed
    from lerobot_advcurio.experiments.transfer.stages import collection, evaluation, training

    cfg = ExperimentConfig(
        preset="small",
        design="decisive",
        output_dir=str(out),
        progress=False,
        pretrain_seed=VALIDATION_MODEL_SEED,
        train_threads=2,
    )
    exp = DecisiveExperiment(cfg)
    p = exp.p

    def stage(name, make, summary, kind):
        return exp.runner.run_stage(Stage(name, make, summary, kind=kind))

    stage(
        "collect_a",
        lambda: collection.collect(exp, "a_random", "A", "random", p.domain_a_episodes, first_episode_seed=0),
        lambda r: f"domain A: {r['episodes']} random episodes",
        "collect_random",
    )
    stage(
        "pretrain", lambda: training.pretrain(exp), lambda r: f"pretrained (seed {VALIDATION_MODEL_SEED})", "pretrain"
    )
    stage(
        "study_eval_set",
        lambda: collection.collect(exp, "study_eval", "B", "random", 8, VALIDATION_EVAL_SEED),
        lambda r: f"validation set: {r['episodes']} episodes",
        "collect_random",
    )
    eval_set = exp.dataset("study_eval")

    def l2(checkpoint: Path, path: Path) -> float:
        return float(evaluation.evaluate_on(exp, checkpoint, eval_set, path)["l2"])

    pretrained = stage(
        "study_pretrained",
        lambda: {"l2": l2(exp.pretrained(), out / "study" / "eval_pretrained.json")},
        lambda r: f"pretrained validation L2 {r['l2']:.5f}",
        "evaluate",
    )["l2"]

    def run(draw: int, episodes: int) -> dict:
        name = f"study_random_{draw}"
        collection.collect(exp, name, "B", "random", 2 * N, first_episode_seed=validation_seed(draw))
        folder = out / "study" / f"draw{draw}_n{episodes}"
        seed = VALIDATION_B_SEED + draw
        args = training.finetune_args(exp, exp.dataset(name), episodes, TOP, seed=seed, save_freq=EVERY)
        training.train(exp, folder, args, TOP, f"study_draw{draw}_n{episodes}")
        curve = {}
        for s in range(EVERY, TOP + 1, EVERY):
            ckpt = folder / "checkpoints" / f"{s:06d}" / "pretrained_model"
            curve[str(s)] = l2(ckpt, folder / f"eval_{s}.json")
        return {"episodes": episodes, "draw": draw, "curve": curve}

    runs = {}
    for draw in range(DRAWS):
        for episodes in (N, 2 * N):
            key = f"draw{draw}_n{episodes}"
            runs[key] = stage(
                f"study_{key}",
                lambda draw=draw, episodes=episodes: run(draw, episodes),
                lambda r: f"validation L2 by steps {r['curve']}",
                "finetune",
            )

    def mean_curve(episodes: int) -> dict[int, float]:
        curves = [r["curve"] for r in runs.values() if r["episodes"] == episodes]
        return {int(s): sum(c[s] for c in curves) / len(curves) for s in curves[0]}

    curve_n, curve_2n = mean_curve(N), mean_curve(2 * N)
    chosen = choose_budget(curve_n, 0.01)
    grid = sorted(curve_n)
    # on this fine grid of single checkpoints the 1 % rule stops at the first flat step; the budget
    # the run uses is the smallest grid value within 1 % of the mean N curve's minimum
    near_min = min(s for s in grid if curve_n[s] <= 1.01 * min(curve_n.values()))
    study = {
        "what": f"validation L2 (8 random domain-B episodes from seed {VALIDATION_EVAL_SEED}) after fine-tuning the "
        f"small model pretrained with seed {VALIDATION_MODEL_SEED} on N = {N} and 2N = {2 * N} random validation "
        f"episodes ({DRAWS} draws, seeds from {VALIDATION_B_SEED} + 1000 draw), batch {p.finetune_batch_size}, "
        "constant learning rate, two torch threads",
        "pretrained_l2": pretrained,
        "runs": {k: {**v, "seconds": v.get("seconds")} for k, v in runs.items()},
        "mean_curve_n": {str(k): v for k, v in curve_n.items()},
        "mean_curve_2n": {str(k): v for k, v in curve_2n.items()},
        "rule": "the smallest grid value after which the next improves the mean N curve by < 1 %",
        "chosen_steps": chosen,
        "at_grid_end": chosen in (grid[0], grid[-1]),
        "best_n_steps": min(curve_n, key=curve_n.get),
        "best_2n_steps": min(curve_2n, key=curve_2n.get),
        "l2_n_at_chosen": curve_n[chosen],
        "l2_2n_at_chosen": curve_2n[chosen],
        "near_min_rule": "the smallest grid value whose mean N validation L2 is within 1 % of the curve's minimum",
        "near_min_steps": near_min,
        "near_min_at_grid_end": near_min in (grid[0], grid[-1]),
        "l2_n_at_near_min": curve_n[near_min],
        "l2_2n_at_near_min": curve_2n[near_min],
    }
    study_json.parent.mkdir(parents=True, exist_ok=True)
    study_json.write_text(json.dumps(study, indent=2) + "\n")
    keys = ("chosen_steps", "at_grid_end", "best_n_steps", "best_2n_steps", "near_min_steps", "near_min_at_grid_end")
    print(json.dumps({k: study[k] for k in keys}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
