"""Held-out prediction metrics of an advcurio policy's video predictor.

Per horizon step: L2 (mean squared error over pixels, frames in [0, 1]), PSNR and SSIM
(torchmetrics), for the predictor's open-loop rollout and for the copy-last-frame baseline; and
D's ROC-AUC telling the true futures from M's predictions of the same windows. The
summary ``psnr`` is that of the per-step mean squared error (see :func:`psnr_from_mse`); the
per-step lists keep torchmetrics' per-frame means.
Only windows whose context and whole future lie inside one episode are scored.

A dataset collected with ``--heldout_annotations=true`` (``data.annotations``: object masks and
finger contact per frame) also gets, for the model and for copy-last-frame:

* **object L2**: per window and step, the mean squared error over the pixels that show an object in
  the *true* future frame (and over the colour channels); per step the mean over the windows whose
  true frame at that step shows an object at all (``object_windows`` counts them per step,
  ``object_windows_skipped`` the others; a step with none is None); overall the mean of the
  per-step values that exist;
* **contact L2**: full-frame L2 over the *contact windows*, those with a finger touching an object
  in at least one of their H true future frames (``contact_windows`` counts them; None without any).

A dataset without annotations gets exactly the keys it always had.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lerobot_advcurio.data import annotations as annotations_io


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


def _annotated_sums(pred: torch.Tensor, target: torch.Tensor, masks: torch.Tensor, contact: torch.Tensor) -> dict:
    """Batch sums for the annotated metrics of (B, H, 3, h, w) frames in [0, 1]: ``masks`` bool
    (B, H, h, w) object pixels of the true future frames, ``contact`` bool (B,) contact windows.

    Returns ``object`` (H,) sums of per-window object MSE over the windows with object pixels,
    ``object_n`` (H,) those windows' counts, ``window_object`` (B,) each window's object MSE
    averaged over its steps with object pixels (NaN for none), ``contact`` (H,) full-frame MSE sums
    over the contact windows."""
    se = (pred - target).square().mean(dim=2)  # (B, H, h, w)
    m = masks.to(se.dtype)
    pixels = m.sum(dim=(2, 3))  # (B, H)
    has = pixels > 0
    obj = (se * m).sum(dim=(2, 3)) / pixels.clamp_min(1.0)  # (B, H); 0 where no object pixel
    steps = has.sum(dim=1)
    window_obj = torch.where(steps > 0, (obj * has).sum(dim=1) / steps.clamp_min(1), torch.nan)
    full = (pred - target).square().mean(dim=(2, 3, 4))  # (B, H)
    return {
        "object": (obj * has).sum(0),
        "object_n": has.sum(0),
        "window_object": window_obj,
        "contact": (full * contact[:, None].to(full.dtype)).sum(0),
    }


def _none_if_nan(values: list[float]) -> list[float | None]:
    return [None if math.isnan(v) else v for v in values]


def _mean_or_none(values: list[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return sum(present) / len(present) if present else None


def _dataset_windows(cfg, repo_id: str, root: str | Path, stride: int = 1):
    from lerobot_advcurio.data.frames import dataset_windows

    return dataset_windows(cfg, repo_id, root, stride)


@torch.no_grad()
def example_predictions(
    models: dict, repo_id: str, root: str | Path, which: int = 0, include_context: bool = False
) -> dict[str, np.ndarray]:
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
    ann = annotations_io.load(root)
    if ann is not None:
        absolute = np.asarray(ds.hf_dataset.with_format("numpy")["index"])  # row -> global frame index
        ann_sums = {f"{name}_{k}": torch.zeros(h) for name in ("model", "copy") for k in ("object", "contact")}
        object_n = torch.zeros(h, dtype=torch.long)
        contact_n = 0
        window_object: list[float] = []
        window_contact: list[bool] = []
    policy.eval()
    for start in tqdm(range(0, len(windows), batch_size), desc="evaluate", unit="batch", disable=not progress):
        batch_windows = windows[start : start + batch_size]
        items = [ds[i] for i in batch_windows]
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
        if ann is not None:
            # the true future frames of window row i are rows i+1 .. i+H (one episode, consecutive)
            future = [int(absolute[i + 1 + s]) for i in batch_windows for s in range(h)]
            masks = torch.from_numpy(_checked_masks(ann, future, x["future"].shape[-2:], root))
            masks = masks.view(len(batch_windows), h, *masks.shape[1:])
            contact = torch.from_numpy(ann.contacts(future).reshape(len(batch_windows), h).any(axis=1))
            for name, out in (("model", pred), ("copy", copy_last)):
                part = _annotated_sums(out.float().cpu(), x["future"].float().cpu(), masks, contact)
                ann_sums[f"{name}_object"] += part["object"]
                ann_sums[f"{name}_contact"] += part["contact"]
                if name == "model":
                    object_n += part["object_n"]
                    window_object += part["window_object"].tolist()
            contact_n += int(contact.sum())
            window_contact += contact.tolist()
    n = len(windows)
    per_step = {k: (v / n).tolist() for k, v in sums.items()}
    extra = {}
    if ann is not None:
        for name in ("model", "copy"):
            per_step[f"{name}_object_l2"] = _none_if_nan((ann_sums[f"{name}_object"] / object_n).tolist())
            per_step[f"{name}_contact_l2"] = (
                [None] * h if contact_n == 0 else (ann_sums[f"{name}_contact"] / contact_n).tolist()
            )
        extra = {
            "object_l2": _mean_or_none(per_step["model_object_l2"]),
            "copy_last_frame_object_l2": _mean_or_none(per_step["copy_object_l2"]),
            "object_windows": object_n.tolist(),  # per step: windows whose true frame shows an object
            "object_windows_skipped": (n - object_n).tolist(),
            "contact_l2": _mean_or_none(per_step["model_contact_l2"]),
            "copy_last_frame_contact_l2": _mean_or_none(per_step["copy_contact_l2"]),
            "contact_windows": contact_n,
            # per window, aligned with window_l2: object MSE over its steps with object pixels (None:
            # none), and whether it is a contact window (for paired differences between arms)
            "window_object_l2": _none_if_nan(window_object),
            "window_contact": window_contact,
        }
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
        **extra,
    }


def _checked_masks(ann, frames: list[int], image_hw, root) -> np.ndarray:
    """The object masks of global frame indices ``frames``; a one-line ValueError where the
    annotations do not fit the dataset (other frames or another image size)."""
    if tuple(ann.mask_shape) != tuple(int(v) for v in image_hw):
        raise ValueError(
            f"{Path(root) / annotations_io.ANNOTATIONS_FILE} has masks of {ann.mask_shape} but the "
            f"frames are {tuple(int(v) for v in image_hw)}; collect the dataset again"
        )
    try:
        return ann.masks(frames)
    except KeyError as e:
        raise ValueError(
            f"{Path(root) / annotations_io.ANNOTATIONS_FILE} does not cover the dataset: {e.args[0]}; "
            "collect the dataset again"
        ) from None
