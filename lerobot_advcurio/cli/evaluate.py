"""``advcurio-evaluate``: held-out prediction metrics of a trained advcurio checkpoint.

Example::

    advcurio-evaluate --policy_path=outputs/train/pretrain_domain_a/checkpoints/last/pretrained_model \\
        --dataset.repo_id=local/advcurio_a_heldout --dataset.root=outputs/datasets/advcurio_a_heldout \\
        --output=outputs/eval/a_heldout.json

Prints per-horizon-step L2 (MSE), PSNR and SSIM of the predictor's open-loop rollout next to the
copy-last-frame baseline and D's ROC-AUC real vs predicted, and writes them as JSON.

``--mode=oracle`` measures instead, in the sim, whether D's realism tracks M's true error on the
candidates the curiosity planner ranks (Spearman rho per replan, see ``experiments/transfer/oracle.py``)::

    advcurio-evaluate --mode=oracle --policy_path=.../pretrained_model --replans=32 --output=oracle.json
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_advcurio.cli._cli import ENVIRONMENT, fail, os_error, parse
from lerobot_advcurio.experiments.transfer.seeds import ORACLE_SEED

MODES = ("prediction", "oracle")


@dataclass
class EvalDatasetConfig:
    repo_id: str = "local/advcurio_b_control"
    root: str | None = None


@dataclass
class EvaluateConfig:
    """What `advcurio-evaluate` scores: a checkpoint on a held-out dataset, or D against M's true error.

    Args:
    policy_path: saved advcurio policy (``.../checkpoints/last/pretrained_model``); required.
    dataset: held-out LeRobotDataset (``repo_id`` and local ``root``).
    output: JSON file for the metrics (default: next to nothing, only printed); written whole or not at all.
    batch_size: windows per forward pass (>= 1).
    stride: score every ``stride``-th window (1 = all; >= 1).
    device: torch device.
    progress: show a tqdm progress bar over the windows.
    mode: ``prediction`` (held-out dataset metrics) or ``oracle`` (D's realism vs M's true error in
        the sim; needs no dataset).
    domain / replans / candidates / seed / episode_length: the oracle check's sim domain, number of
        replans, candidates executed per replan (spread over D's ranking), first episode seed (>= 0) and
        the episode length its random prefixes are drawn within.
    cem_samples / cem_iterations: override the checkpoint's CEM budget (oracle mode).
    """

    mode: str = "prediction"
    policy_path: str = ""
    dataset: EvalDatasetConfig = field(default_factory=EvalDatasetConfig)
    output: str | None = None
    batch_size: int = 32
    stride: int = 1
    device: str = "cpu"
    progress: bool = True
    domain: str = "B"
    replans: int = 32
    candidates: int = 16
    seed: int = ORACLE_SEED
    episode_length: int = 30
    cem_samples: int | None = None
    cem_iterations: int | None = None


def run_oracle(cfg: EvaluateConfig, path: Path) -> dict:
    from lerobot_advcurio.experiments.transfer.oracle import oracle_check
    from lerobot_advcurio.policy.runner import load_policy
    from lerobot_advcurio.sim.domains import get_domain

    get_domain(cfg.domain)  # a one-line error for an unknown domain, before the model loads
    policy, pre, post = load_policy(path, device=cfg.device)
    if cfg.cem_samples is not None:
        policy.config.cem_samples = cfg.cem_samples
        policy.config.cem_elites = min(policy.config.cem_elites, cfg.cem_samples)
    if cfg.cem_iterations is not None:
        policy.config.cem_iterations = cfg.cem_iterations
    policy.config.cem_config()
    result = oracle_check(
        policy,
        pre,
        post,
        domain=cfg.domain,
        replans=cfg.replans,
        candidates=cfg.candidates,
        seed=cfg.seed,
        episode_length=cfg.episode_length,
        progress=cfg.progress,
    )
    result["policy_path"] = str(path)
    return result


def run(cfg: EvaluateConfig) -> dict:
    from lerobot_advcurio.data.collect import is_dataset
    from lerobot_advcurio.data.lerobot_io import default_root
    from lerobot_advcurio.experiments.transfer.prediction import evaluate_prediction
    from lerobot_advcurio.policy.runner import load_policy

    if cfg.mode not in MODES:
        raise ValueError(f"unknown --mode {cfg.mode!r}: valid modes are {', '.join(MODES)}")
    if not cfg.policy_path:
        raise ValueError(
            "--policy_path is required: the saved policy folder, "
            "e.g. outputs/train/<run>/checkpoints/last/pretrained_model"
        )
    for name in ("batch_size", "stride"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"--{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {cfg.seed}")
    path = Path(cfg.policy_path)
    if not (path / "config.json").is_file():
        raise ValueError(f"--policy_path {path or '(empty)'} is not a saved policy (no config.json)")
    if cfg.mode == "oracle":
        return run_oracle(cfg, path)
    root = Path(cfg.dataset.root) if cfg.dataset.root else default_root(cfg.dataset.repo_id)
    if not is_dataset(root):
        raise ValueError(f"--dataset.root {root} is not a LeRobot dataset (no meta/info.json)")
    policy, pre, _ = load_policy(path, device=cfg.device)
    metrics = evaluate_prediction(
        policy, pre, cfg.dataset.repo_id, root, batch_size=cfg.batch_size, stride=cfg.stride, progress=cfg.progress
    )
    metrics["policy_path"] = str(path)
    metrics["dataset"] = {"repo_id": cfg.dataset.repo_id, "root": str(root)}
    return metrics


def write_output(path: str | Path, metrics: dict) -> None:
    """Write ``metrics`` as JSON to ``path`` whole or not at all: a failed write (disk full, read-only
    folder) leaves neither a partial file nor the folders it made."""
    path = Path(path)
    made = next((p for p in reversed(path.parents) if not p.exists()), None)  # the top folder to create
    tmp = path.with_name(path.name + ".tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(metrics, indent=2))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if made is not None:
            shutil.rmtree(made, ignore_errors=True)
        raise


def _save(cfg: EvaluateConfig, metrics: dict) -> None:
    try:
        write_output(cfg.output, metrics)
    except OSError as e:
        fail(
            "advcurio-evaluate",
            os_error(e, cfg.output, rerun="rerun", not_writable="choose a writable --output"),
            ENVIRONMENT,
        )


def main(argv: list[str] | None = None) -> None:
    cfg = parse(EvaluateConfig, "advcurio-evaluate", argv)
    try:
        metrics = run(cfg)
    except ValueError as e:
        fail("advcurio-evaluate", str(e))
    except OSError as e:  # reading the dataset or writing a cache: disk full, no permission, ...
        fail(
            "advcurio-evaluate",
            os_error(
                e,
                cfg.dataset.root or cfg.policy_path,
                rerun="rerun",
                not_writable="check the permissions of --dataset.root and --policy_path",
            ),
            ENVIRONMENT,
        )
    if cfg.mode == "oracle":
        rho, gap = metrics["rho"], metrics["plan_minus_random_l2"]
        print(
            f"{metrics['replans']} replans x {metrics['candidates']} executed candidates: Spearman rho(D unrealism, "
            f"M true L2) {rho['mean']:.3f} (95% CI {rho['ci95'][0]:.3f} .. {rho['ci95'][1]:.3f}); chosen plan L2 "
            f"{metrics['plan_l2']['mean']:.5f} vs a random candidate's {metrics['random_candidate_l2']['mean']:.5f} "
            f"(difference {gap['mean']:+.5f} +- {gap['se']:.5f} SE); tie rate {metrics['tie_rate']['mean']:.3f}"
        )
        if cfg.output:
            _save(cfg, metrics)
        print(json.dumps({k: v for k, v in metrics.items() if k != "records"}))
        return
    ratio = metrics["l2"] / metrics["copy_last_frame_l2"]
    print(
        f"{metrics['windows']} windows, H={metrics['horizon']}: L2 {metrics['l2']:.5f} "
        f"(copy-last-frame {metrics['copy_last_frame_l2']:.5f}, ratio {ratio:.3f}); at step H: "
        f"{metrics['l2_at_h']:.5f} vs {metrics['copy_last_frame_l2_at_h']:.5f} "
        f"(ratio {metrics['l2_at_h'] / metrics['copy_last_frame_l2_at_h']:.3f}); PSNR {metrics['psnr']:.2f} dB, "
        f"SSIM {metrics['ssim']:.3f}; D AUC real vs predicted {metrics['d_auc']:.3f}"
    )
    if "object_l2" in metrics:  # the dataset has held-out annotations

        def f(v):
            return "n/a" if v is None else f"{v:.5f}"

        print(
            f"object pixels: L2 {f(metrics['object_l2'])} (copy-last-frame {f(metrics['copy_last_frame_object_l2'])}; "
            f"windows without an object pixel skipped per step: {metrics['object_windows_skipped']}); "
            f"{metrics['contact_windows']} contact windows: L2 {f(metrics['contact_l2'])} "
            f"(copy-last-frame {f(metrics['copy_last_frame_contact_l2'])})"
        )
    if cfg.output:
        _save(cfg, metrics)
    per_window = ("per_step", "window_l2", "window_object_l2", "window_contact")
    print(json.dumps({k: v for k, v in metrics.items() if k not in per_window}))


if __name__ == "__main__":
    main()
