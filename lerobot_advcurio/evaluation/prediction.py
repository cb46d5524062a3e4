"""Held-out prediction metrics of an advcurio policy's video predictor.

Per horizon step: L2 (mean squared error over pixels, frames in [0, 1]), PSNR and SSIM
(torchmetrics), for the predictor's open-loop rollout and for the copy-last-frame baseline.
Only windows whose context and whole future lie inside one episode are scored.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tqdm.auto import tqdm


def _metrics(pred: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-step sums over the batch of L2, PSNR, SSIM for (B, H, 3, h, w) tensors."""
    from torchmetrics.functional.image import peak_signal_noise_ratio, structural_similarity_index_measure

    b, h = pred.shape[:2]
    mse = (pred - target).square().mean(dim=(2, 3, 4))  # (B, H)
    flat_p, flat_t = pred.reshape(b * h, *pred.shape[2:]), target.reshape(b * h, *target.shape[2:])
    psnr = peak_signal_noise_ratio(flat_p, flat_t, data_range=1.0, reduction="none", dim=(1, 2, 3)).view(b, h)
    ssim = structural_similarity_index_measure(flat_p, flat_t, data_range=1.0, reduction="none").view(b, h)
    return {"l2": mse.sum(0), "psnr": psnr.sum(0), "ssim": ssim.sum(0)}


def load_policy(path: str | Path, device: str = "cpu"):
    """``(policy, preprocessor, postprocessor)`` of a saved advcurio checkpoint (``pretrained_model``)."""
    from lerobot.policies.factory import make_pre_post_processors

    from ..policy.modeling_advcurio import AdvCurioPolicy

    policy = AdvCurioPolicy.from_pretrained(path)
    policy.to(device)
    pre, post = make_pre_post_processors(
        policy.config, pretrained_path=str(path), preprocessor_overrides={"device_processor": {"device": device}}
    )
    return policy, pre, post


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
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from ..data.lerobot_io import video_backend

    cfg = policy.config
    meta = LeRobotDataset(repo_id, root=root, video_backend=video_backend()).meta
    ds = LeRobotDataset(repo_id, root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta),
                        video_backend=video_backend())
    c, h = cfg.context_frames, cfg.horizon
    frame_idx = ds.hf_dataset.with_format("numpy")["frame_index"]
    episode_idx = ds.hf_dataset.with_format("numpy")["episode_index"]
    lengths = {int(e): int(n) for e, n in zip(*torch.unique(torch.as_tensor(episode_idx), return_counts=True), strict=True)}
    windows = [i for i in range(0, len(ds), stride)
               if frame_idx[i] >= c - 1 and frame_idx[i] + h < lengths[int(episode_idx[i])]]
    if not windows:
        raise ValueError(f"no complete {c}+{h}-frame window in {root}: episodes are too short")
    keys = [cfg.image_key, "observation.state", "action"]
    sums = {f"{name}_{k}": torch.zeros(h) for name in ("model", "copy") for k in ("l2", "psnr", "ssim")}
    policy.eval()
    for start in tqdm(range(0, len(windows), batch_size), desc="evaluate", unit="batch", disable=not progress):
        items = [ds[i] for i in windows[start : start + batch_size]]
        batch = preprocessor({k: torch.stack([it[k] for it in items]) for k in keys if k in items[0]})
        x = policy._split(batch)
        pred = policy.predictor(x["context"], x["actions"], x["states"])
        copy_last = x["context"][:, -1:].expand_as(x["future"])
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
        "psnr": sum(per_step["model_psnr"]) / h,
        "ssim": sum(per_step["model_ssim"]) / h,
        "copy_last_frame_psnr": sum(per_step["copy_psnr"]) / h,
        "copy_last_frame_ssim": sum(per_step["copy_ssim"]) / h,
    }
