"""Where the experiment's stages write what the report reads: arms, held-out sets and file paths.

One place for the names, so that the experiment (which writes) and the report (which reads) cannot
drift apart. Every path is under the experiment's ``output_dir`` (``out``).
"""

from __future__ import annotations

from pathlib import Path

ARMS = ("random", "curious", "curious_online", "disagreement")
PLANNING_ARMS = ARMS[1:]  # each compared with random
HELDOUT_SETS = ("random", "interaction", "task")


def pretrained_eval(out: Path, heldout: str) -> Path:
    return Path(out) / "eval" / "pretrained_only" / f"{heldout}.json"


def arm_eval(out: Path, seed: int, heldout: str, arm: str, n: int) -> Path:
    return Path(out) / f"seed_{seed}" / "eval" / heldout / f"{arm}_n{n}.json"


def control_file(out: Path, seed: int, arm: str, n: int) -> Path:
    return Path(out) / f"seed_{seed}" / "control" / f"{arm}_n{n}.json"


def compute_file(out: Path, seed: int, arm: str) -> Path:
    return Path(out) / f"seed_{seed}" / "compute" / f"{arm}.json"


def calibration_file(out: Path) -> Path:
    return Path(out) / "calibration.json"


def oracle_file(out: Path, name: str) -> Path:
    return Path(out) / "oracle" / f"{name}.json"


def domain_a_eval(out: Path) -> Path:
    return Path(out) / "eval" / "domain_a_heldout.json"


def arm_dataset(out: Path, seed: int, arm: str) -> tuple[str, Path]:
    """(repo id, root) of an arm's domain-B collection for one seed."""
    return f"local/advcurio_b_{arm}_s{seed}", Path(out) / f"seed_{seed}" / "datasets" / f"b_{arm}"


def heldout_dataset(out: Path, heldout: str) -> tuple[str, Path]:
    """(repo id, root) of a held-out domain-B set (shared by the seeds)."""
    return f"local/advcurio_heldout_{heldout}", Path(out) / "datasets" / f"heldout_{heldout}"


__all__ = ["ARMS", "HELDOUT_SETS", "PLANNING_ARMS", "arm_dataset", "arm_eval", "calibration_file", "compute_file",
           "control_file", "domain_a_eval", "heldout_dataset", "oracle_file", "pretrained_eval"]
