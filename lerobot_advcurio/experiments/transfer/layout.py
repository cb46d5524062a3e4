"""Where the transfer experiment's stages write their results under ``<output_dir>``.

The stages (``transfer.stages``) write these files and the report (``transfer.report``) reads them; both
take the names from here, so the two cannot drift apart::

    calibration.json                          push-task distance and steps, chosen on validation seeds
    datasets/heldout_<set>/                   held-out domain-B sets (LeRobotDatasets)
    eval/pretrained_only/<set>.json           pretrained model on each held-out set
    eval/domain_a_heldout.json                pretrained model vs copy-last-frame on domain-A clips
    oracle/<name>.json                        oracle checks: ``pretrained``, ``seed<s>_online_last``
    seed_<s>/datasets/b_<arm>/                each arm's domain-B data
    seed_<s>/eval/<set>/<arm>_n<n>.json       fine-tuned models on each held-out set
    seed_<s>/control/<arm>_n<n>.json          push-to-goal with the fine-tuned models
    seed_<s>/compute/<arm>.json               collection and planning cost of each arm

An eval file is what ``prediction.evaluate_prediction`` returns, a control file what
``control.evaluate_control`` returns, an oracle file ``oracle.oracle_check``'s summary.
"""

from __future__ import annotations

from pathlib import Path

ARMS = ("random", "curious", "curious_online", "disagreement")
PLANNING_ARMS = ARMS[1:]  # each compared with ARMS[0], the random baseline
PRETRAINED_ONLY = "pretrained"  # the control row of the pretrained model, fine-tuned on nothing (N = 0)
HELDOUT_SETS = ("random", "interaction", "task")


def pretrained_eval(out: Path, heldout: str) -> Path:
    return Path(out) / "eval" / "pretrained_only" / f"{heldout}.json"


def arm_eval(out: Path, seed: int, heldout: str, arm: str, n: int) -> Path:
    return Path(out) / f"seed_{seed}" / "eval" / heldout / f"{arm}_n{n}.json"


def finetune_checkpoint(out: Path, seed: int, arm: str, n: int) -> Path:
    """The last checkpoint of the fine-tune of the pretrained model on ``arm``'s first ``n`` episodes."""
    return Path(out) / f"seed_{seed}" / "train" / f"{arm}_n{n}" / "checkpoints" / "last" / "pretrained_model"


def control_file(out: Path, seed: int, arm: str, n: int) -> Path:
    return Path(out) / f"seed_{seed}" / "control" / f"{arm}_n{n}.json"


def compute_file(out: Path, seed: int, arm: str) -> Path:
    return Path(out) / f"seed_{seed}" / "compute" / f"{arm}.json"


def calibration_file(out: Path) -> Path:
    return Path(out) / "calibration.json"


def oracle_file(out: Path, name: str) -> Path:
    """``name``: ``pretrained`` (before any collection) or ``online_last_name(seed)``."""
    return Path(out) / "oracle" / f"{name}.json"


def online_last_name(seed: int) -> str:
    """The oracle check on ``curious_online``'s last refit of ``seed``."""
    return f"seed{seed}_online_last"


def domain_a_eval(out: Path) -> Path:
    return Path(out) / "eval" / "domain_a_heldout.json"


def arm_dataset(out: Path, seed: int, arm: str) -> Path:
    return Path(out) / f"seed_{seed}" / "datasets" / f"b_{arm}"


def arm_repo_id(seed: int, arm: str) -> str:
    return f"local/advcurio_b_{arm}_s{seed}"


def heldout_dataset(out: Path, heldout: str) -> Path:
    return Path(out) / "datasets" / f"heldout_{heldout}"


def heldout_repo_id(heldout: str) -> str:
    return f"local/advcurio_heldout_{heldout}"


__all__ = [
    "ARMS",
    "HELDOUT_SETS",
    "PLANNING_ARMS",
    "PRETRAINED_ONLY",
    "arm_dataset",
    "arm_eval",
    "arm_repo_id",
    "calibration_file",
    "compute_file",
    "control_file",
    "domain_a_eval",
    "heldout_dataset",
    "heldout_repo_id",
    "online_last_name",
    "oracle_file",
    "pretrained_eval",
]
