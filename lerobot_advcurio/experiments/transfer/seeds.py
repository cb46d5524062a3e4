"""Every episode seed the transfer experiment uses, in one place: where each range starts, the seed
of an experiment seed's episodes, and the check that no two domain-B ranges meet.

Episode ``i`` of a collection that starts at seed ``s0`` is seeded ``s0 + i`` (scene, objects and
policy draws). Domain B holds the data a model is fine-tuned on (each experiment seed's arms and the
budget's validation runs) and the data it is judged on (held-out sets, push tasks, the oracle's
contexts): a fine-tune seeing an evaluation scene would leak it, so every domain-B range must be
disjoint from every other. Plain integers, no torch: ``--help`` and the CLIs read them cheaply.
"""

from __future__ import annotations

B_SEED_BASE = 100_000  # domain-B arm collection seeds: B_SEED_BASE + 1000 * seed + episode
SEED_STRIDE = 1000  # episode seeds per experiment seed (an arm holds fewer episodes than this)
# held-out domain-B sets: disjoint from every arm's seeds and from each other (< 10_000 episodes each)
HELDOUT_SEEDS = {"random": 900_000, "interaction": 910_000, "task": 920_000}
CONTROL_SEED = HELDOUT_SEEDS["random"]
CONTROL_TASK_SEED = 700_000  # push-to-goal task scenes: CONTROL_TASK_SEED + 1000 * seed + task
VALIDATION_TASK_SEED = 950_000  # the scenes that calibrate the push task (never evaluated on)
DOMAIN_A_HELDOUT_SEED = 500_000  # held-out domain-A episodes (domain A collects from seed 0)
ORACLE_SEED = 800_000  # the oracle check's contexts (domain B)
# the decisive design's validation: fine-tune data from VALIDATION_B_SEED + 1000 v + i, evaluated on
# episodes from VALIDATION_EVAL_SEED
VALIDATION_B_SEED = 960_000
VALIDATION_EVAL_SEED = 975_000
ORACLE_CONTEXTS = 32  # the most contexts an oracle check draws (its replans)


def arm_seed(seed: int) -> int:
    """The first domain-B episode seed of experiment seed ``seed``'s arms."""
    return B_SEED_BASE + SEED_STRIDE * seed


def control_task_seed(seed: int) -> int:
    """The first push-task scene of experiment seed ``seed``."""
    return CONTROL_TASK_SEED + SEED_STRIDE * seed


def validation_seed(v: int) -> int:
    """The first episode seed of the decisive design's validation run ``v``."""
    return VALIDATION_B_SEED + SEED_STRIDE * v


def seed_ranges(p) -> dict[str, tuple[int, int]]:
    """First and last seed of every domain-B range of preset ``p`` (an ``ExperimentPreset``) at its
    seeds. The validation runs get the whole block below the validation set; the oracle its most
    contexts."""
    ranges = {
        f"heldout_{name}": (seed, seed + (p.control_episodes if name == "random" else p.heldout_episodes) - 1)
        for name, seed in HELDOUT_SEEDS.items()
    }
    for s in p.seeds:
        ranges[f"arms_seed{s}"] = (arm_seed(s), arm_seed(s) + p.n_max - 1)
        ranges[f"control_tasks_seed{s}"] = (control_task_seed(s), control_task_seed(s) + p.control_tasks - 1)
    ranges["validation_tasks"] = (VALIDATION_TASK_SEED, VALIDATION_TASK_SEED + p.validation_tasks - 1)
    ranges["validation_runs"] = (VALIDATION_B_SEED, VALIDATION_EVAL_SEED - 1)
    ranges["validation_set"] = (VALIDATION_EVAL_SEED, VALIDATION_EVAL_SEED + SEED_STRIDE - 1)
    ranges["oracle"] = (ORACLE_SEED, ORACLE_SEED + max(p.oracle_replans, ORACLE_CONTEXTS) - 1)
    return ranges


def overlaps(p) -> list[str]:
    """Every pair of :func:`seed_ranges` that meet, as ``"a [lo, hi] and b [lo, hi]"``."""
    ranges = sorted(seed_ranges(p).items(), key=lambda kv: kv[1])
    found = []
    for i, (a, (lo_a, hi_a)) in enumerate(ranges):
        for b, (lo_b, hi_b) in ranges[i + 1 :]:
            if lo_b > hi_a:
                break
            found.append(f"{a} [{lo_a}, {hi_a}] and {b} [{lo_b}, {hi_b}]")
    return found
