"""``advcurio-evaluate``: held-out prediction metrics of a trained advcurio checkpoint.

Example::

    advcurio-evaluate --policy_path=outputs/train/pretrain_domain_a/checkpoints/last/pretrained_model \\
        --dataset.repo_id=local/advcurio_a_heldout --dataset.root=outputs/datasets/advcurio_a_heldout \\
        --output=outputs/eval/a_heldout.json

Prints per-horizon-step L2 (MSE), PSNR and SSIM of the predictor's open-loop rollout next to the
copy-last-frame baseline, and writes them as JSON.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ._cli import fail, parse


@dataclass
class EvalDatasetConfig:
    repo_id: str = "local/advcurio_b_control"
    root: str | None = None


@dataclass
class EvaluateConfig:
    """Args:
    policy_path: saved advcurio policy (``.../checkpoints/last/pretrained_model``).
    dataset: held-out LeRobotDataset (``repo_id`` and local ``root``).
    output: JSON file for the metrics (default: next to nothing, only printed).
    batch_size: windows per forward pass.
    stride: score every ``stride``-th window (1 = all).
    device: torch device.
    """

    policy_path: str = ""
    dataset: EvalDatasetConfig = field(default_factory=EvalDatasetConfig)
    output: str | None = None
    batch_size: int = 32
    stride: int = 1
    device: str = "cpu"
    progress: bool = True


def run(cfg: EvaluateConfig) -> dict:
    from ..data.collect import is_dataset
    from ..evaluation.prediction import evaluate_prediction, load_policy

    path = Path(cfg.policy_path)
    if not (path / "config.json").is_file():
        raise ValueError(f"--policy_path {path or '(empty)'} is not a saved policy (no config.json)")
    root = Path(cfg.dataset.root) if cfg.dataset.root else Path("outputs/datasets") / cfg.dataset.repo_id
    if not is_dataset(root):
        raise ValueError(f"--dataset.root {root} is not a LeRobot dataset (no meta/info.json)")
    policy, pre, _ = load_policy(path, device=cfg.device)
    metrics = evaluate_prediction(policy, pre, cfg.dataset.repo_id, root, batch_size=cfg.batch_size,
                                  stride=cfg.stride, progress=cfg.progress)
    metrics["policy_path"] = str(path)
    metrics["dataset"] = {"repo_id": cfg.dataset.repo_id, "root": str(root)}
    return metrics


def main(argv: list[str] | None = None) -> None:
    cfg = parse(EvaluateConfig, "advcurio-evaluate", argv)
    try:
        metrics = run(cfg)
    except ValueError as e:
        fail("advcurio-evaluate", str(e))
    ratio = metrics["l2"] / metrics["copy_last_frame_l2"]
    print(
        f"{metrics['windows']} windows, H={metrics['horizon']}: L2 {metrics['l2']:.5f} "
        f"(copy-last-frame {metrics['copy_last_frame_l2']:.5f}, ratio {ratio:.3f}); at step H: "
        f"{metrics['l2_at_h']:.5f} vs {metrics['copy_last_frame_l2_at_h']:.5f} "
        f"(ratio {metrics['l2_at_h'] / metrics['copy_last_frame_l2_at_h']:.3f}); PSNR {metrics['psnr']:.2f} dB, "
        f"SSIM {metrics['ssim']:.3f}"
    )
    if cfg.output:
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.output).write_text(json.dumps(metrics, indent=2))
    print(json.dumps({k: v for k, v in metrics.items() if k not in ("per_step", "window_l2")}))


if __name__ == "__main__":
    main()
