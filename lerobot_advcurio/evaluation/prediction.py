"""Held-out prediction metrics of an advcurio policy's video predictor.

Per horizon step: L2 (mean squared error over pixels, frames in [0, 1]), PSNR and SSIM
(torchmetrics), for the predictor's open-loop rollout and for the copy-last-frame baseline; and
D's ROC-AUC telling the true futures from M's predictions of the same windows. The
summary ``psnr`` is that of the per-step mean squared error (see :func:`psnr_from_mse`); the
per-step lists keep torchmetrics' per-frame means.
Only windows whose context and whole future lie inside one episode are scored.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from tqdm.auto import tqdm

from ..policy.runner import load_policy  # noqa: F401  (re-exported: evaluation's entry point)

if TYPE_CHECKING:
    import numpy as np


def psnr_from_mse(per_step_mse: list[float]) -> float:
    """PSNR (dB, data range 1) of the mean squared error at each horizon step, averaged over the steps.

    Computed from the error averaged over windows rather than averaged per frame: copy-last-frame
    reproduces a static frame exactly, and one infinite per-frame PSNR would make the mean infinite.
    """
    return sum(10.0 * math.log10(1.0 / max(m, 1e-10)) for m in per_step_mse) / len(per_step_mse)


def roc_auc(real_logits: torch.Tensor, fake_logits: torch.Tensor) -> float:
    """ROC-AUC of D telling real clips (positives) from predicted ones: 1 separates, 0.5 is chance."""
    from torchmetrics.functional.classification import binary_auroc

    scores = torch.cat([real_logits, fake_logits]).float()
    labels = torch.cat([torch.ones(len(real_logits)), torch.zeros(len(fake_logits))]).long()
    return float(binary_auroc(scores, labels))


def _metrics(pred: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-step sums over the batch of L2, PSNR, SSIM for (B, H, 3, h, w) tensors."""
    from torchmetrics.functional.image import peak_signal_noise_ratio, structural_similarity_index_measure

    b, h = pred.shape[:2]
    mse = (pred - target).square().mean(dim=(2, 3, 4))  # (B, H)
    flat_p, flat_t = pred.reshape(b * h, *pred.shape[2:]), target.reshape(b * h, *target.shape[2:])
    psnr = peak_signal_noise_ratio(flat_p, flat_t, data_range=1.0, reduction="none", dim=(1, 2, 3)).view(b, h)
    ssim = structural_similarity_index_measure(flat_p, flat_t, data_range=1.0, reduction="none").view(b, h)
    return {"l2": mse.sum(0), "psnr": psnr.sum(0), "ssim": ssim.sum(0)}


def _dataset_windows(cfg, repo_id: str, root: str | Path, stride: int = 1):
    from ..data.frames import dataset_windows

    return dataset_windows(cfg, repo_id, root, stride)


@torch.no_grad()
def example_predictions(models: dict, repo_id: str, root: str | Path, which: int = 0,
                        include_context: bool = False) -> dict[str, np.ndarray]:
    """Ground truth and each model's open-loop prediction of one held-out window.

    ``models``: name -> ``(policy, preprocessor)`` (same context and horizon). Returns name ->
    (H, h, w, 3) float frames in [0, 1], ``"ground truth"`` first; with ``include_context``,
    ``"context"`` (C, h, w, 3) comes before it.
    """
    first = next(iter(models.values()))[0].config
    ds, windows = _dataset_windows(first, repo_id, root)
    item = ds[windows[min(which, len(windows) - 1)]]
    keys = [first.image_key, "observation.state", "action"]
    out: dict = {}
    for name, (policy, pre) in models.items():
        policy.eval()
        x = policy._split(pre({k: item[k][None] for k in keys if k in item}))
        if not out:
            if include_context:
                out["context"] = x["context"][0].permute(0, 2, 3, 1).float().cpu().numpy()
            out["ground truth"] = x["future"][0].permute(0, 2, 3, 1).float().cpu().numpy()
        pred = policy.predictor(x["context"], x["actions"], x["states"])
        out[name] = pred[0].permute(0, 2, 3, 1).float().cpu().numpy()
    return out


@torch.no_grad()
def evaluate_prediction(
    policy,
    preprocessor,
    repo_id: str,
    root: str | Path,
    batch_size: int = 32,
    stride: int = 1,
    progress: bool = True,
) -> dict:
    """Metrics of ``policy.predictor`` on the dataset at ``root`` (see the module docstring)."""
    cfg = policy.config
    ds, windows = _dataset_windows(cfg, repo_id, root, stride)
    h = cfg.horizon
    keys = [cfg.image_key, "observation.state", "action"]
    sums = {f"{name}_{k}": torch.zeros(h) for name in ("model", "copy") for k in ("l2", "psnr", "ssim")}
    window_l2: list[float] = []
    real_logits, fake_logits = [], []
    policy.eval()
    for start in tqdm(range(0, len(windows), batch_size), desc="evaluate", unit="batch", disable=not progress):
        items = [ds[i] for i in windows[start : start + batch_size]]
        batch = preprocessor({k: torch.stack([it[k] for it in items]) for k in keys if k in items[0]})
        x = policy._split(batch)
        pred = policy.predictor(x["context"], x["actions"], x["states"])
        copy_last = x["context"][:, -1:].expand_as(x["future"])
        window_l2 += (pred.float() - x["future"].float()).square().mean(dim=(1, 2, 3, 4)).tolist()
        d = policy.discriminator
        real_logits.append(d(torch.cat([x["context"], x["future"]], dim=1), x["actions"]).float().cpu())
        fake_logits.append(d(torch.cat([x["context"], pred], dim=1), x["actions"]).float().cpu())
        for name, out in (("model", pred), ("copy", copy_last)):
            for k, v in _metrics(out.float(), x["future"].float()).items():
                sums[f"{name}_{k}"] += v
    n = len(windows)
    per_step = {k: (v / n).tolist() for k, v in sums.items()}
    return {
        "windows": n,
        "horizon": h,
        "per_step": per_step,
        "l2": sum(per_step["model_l2"]) / h,
        "copy_last_frame_l2": sum(per_step["copy_l2"]) / h,
        "l2_at_h": per_step["model_l2"][-1],
        "copy_last_frame_l2_at_h": per_step["copy_l2"][-1],
        "psnr": psnr_from_mse(per_step["model_l2"]),
        "ssim": sum(per_step["model_ssim"]) / h,
        "copy_last_frame_psnr": psnr_from_mse(per_step["copy_l2"]),
        "copy_last_frame_ssim": sum(per_step["copy_ssim"]) / h,
        "window_l2": window_l2,  # per window, mean over the horizon (for standard errors)
        # can D still tell the true futures from M's predictions here? (0.5: it cannot)
        "d_auc": roc_auc(torch.cat(real_logits), torch.cat(fake_logits)),
        "d_real_logit": float(torch.cat(real_logits).mean()),
        "d_fake_logit": float(torch.cat(fake_logits).mean()),
    }
