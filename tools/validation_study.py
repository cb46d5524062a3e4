"""Validation-only study that sizes the decisive run's fine-tunes (N, steps, learning-rate schedule).

    python tools/validation_study.py OUTPUT_DIR STUDY_JSON

The committed decisive run could not see data: random 2N against N was inconclusive at 100
constant-lr steps. Before pre-registering a new run, this measures on domain-B *validation* data
only (episode seeds from 960000, evaluated on episodes from 975000; no held-out set is collected or
read) how validation L2 moves with the amount of random data (N = 5, 10, 20), the fine-tune steps
and the learning-rate schedule (constant, as LeRobot's policy preset, or cosine decay through
LeRobot's own ``--scheduler.type=cosine_decay_with_warmup``).

It runs the ``small`` experiment's own stages (domain A, pretraining) in OUTPUT_DIR, so a decisive
run in the same folder reuses them; its own stages are named ``study_*``. Resumable: rerun the same
command. Writes STUDY_JSON (validation L2 per variant and budget).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

VARIANTS = {  # name: (schedule, episodes, steps, checkpoint every); in the order they run
    "constant_n5": ("constant", 5, 400, 100),
    # constant_n5 was flat from 100 to 400 steps (and 2N = 20 at 100 steps in the first decisive
    # run's validation was no better): the amount of data shows, if anywhere, at smaller N
    "constant200_n1": ("constant", 1, 200, 50),
    "constant200_n2": ("constant", 2, 200, 50),
}


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    out, study_json = Path(argv[0]), Path(argv[1])
    from lerobot_advcurio.experiments.runner import Stage
    from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment, cosine_args
    from lerobot_advcurio.experiments.transfer.presets import VALIDATION_B_SEED, VALIDATION_EVAL_SEED, ExperimentConfig
    from lerobot_advcurio.experiments.transfer.stages import collection, evaluation, training

    exp = DecisiveExperiment(ExperimentConfig(preset="small", design="decisive", output_dir=str(out), progress=False))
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
        "pretrain",
        lambda: training.pretrain(exp),
        lambda r: f"pretrained M + D for {p.pretrain_steps} steps",
        "pretrain",
    )
    stage(
        "study_data",
        lambda: collection.collect(exp, "study_random_0", "B", "random", 20, first_episode_seed=VALIDATION_B_SEED),
        lambda r: f"validation data: {r['episodes']} random episodes",
        "collect_random",
    )
    stage(
        "study_eval_set",
        lambda: collection.collect(exp, "study_eval", "B", "random", 8, VALIDATION_EVAL_SEED),
        lambda r: f"validation set: {r['episodes']} episodes",
        "collect_random",
    )
    data, eval_set = exp.dataset("study_random_0"), exp.dataset("study_eval")

    def l2(checkpoint: Path, path: Path) -> float:
        return float(evaluation.evaluate_on(exp, checkpoint, eval_set, path)["l2"])

    def run(name: str) -> dict:
        schedule, episodes, steps, every = VARIANTS[name]
        folder = out / "study" / name
        args = training.finetune_args(exp, data, episodes, steps, seed=VALIDATION_B_SEED, save_freq=every)
        if schedule == "cosine":  # the pretrained policy's Adam (lr 1e-3, betas 0.9/0.999, clip 10), decayed
            args = cosine_args(steps, 1e-3, (0.9, 0.999), 10.0) + args
        training.train(exp, folder, args, steps, f"study_{name}")
        curve = {}
        for s in range(every, steps + 1, every):
            ckpt = folder / "checkpoints" / f"{s:06d}" / "pretrained_model"
            curve[str(s)] = l2(ckpt, folder / f"eval_{s}.json")
        return {"schedule": schedule, "episodes": episodes, "curve": curve}

    pretrained = stage(
        "study_pretrained",
        lambda: {"l2": l2(exp.pretrained(), out / "study" / "eval_pretrained.json")},
        lambda r: f"pretrained validation L2 {r['l2']:.5f}",
        "evaluate",
    )["l2"]
    results = {}
    for name in VARIANTS:  # the file is rewritten after each, so a stopped study still tells
        results[name] = stage(
            f"study_{name}", lambda name=name: run(name), lambda r: f"validation L2 by steps {r['curve']}", "finetune"
        )
        study = {
            "what": "validation L2 (8 random domain-B episodes from seed 975000) after fine-tuning the small "
            "pretrained model on the first N of 20 random validation episodes (seeds from 960000), batch 8",
            "pretrained_l2": pretrained,
            "variants": {
                k: {key: v[key] for key in ("schedule", "episodes", "curve", "seconds")} for k, v in results.items()
            },
        }
        study_json.parent.mkdir(parents=True, exist_ok=True)
        study_json.write_text(json.dumps(study, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
