"""The transfer report's numbers: the verdict rule, the paired comparisons of an arm with the
baseline (per seed, or per window / task / episode with one seed) and the model summaries."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from lerobot_advcurio.experiments.decision import two_se_sign
from lerobot_advcurio.experiments.results_io import mean_se
from lerobot_advcurio.experiments.transfer.prediction import psnr_from_mse

SCHEMA = 2

# The rules fixed before any run (the report's header prints them).
RULES = (
    "The held-out domain-B sets ({sets}) were generated once, from episode seeds disjoint from every "
    "arm's, and written before any arm collected; they were never used to choose a setting.",
    "Settings (the push task's distance and step count, D's regularisation) were chosen only on a "
    "separate domain-B validation seed range or on domain A.",
    'Verdict rule: "yes" only where the difference exceeds 2 standard errors, "no" where it exceeds '
    '2 SE the other way, otherwise "inconclusive"; "n/a" where the metric does not exist.',
    "Every arm gets the same domain-B episode seeds, episode count and fine-tuning budget.",
)

# prediction metric -> (summary key, per-window key, per-window mask key)
PREDICTION_METRICS = {
    "l2": ("l2", "window_l2", None),
    "object_l2": ("object_l2", "window_object_l2", None),
    "contact_l2": ("contact_l2", "window_l2", "window_contact"),
}
METRIC_LABELS = {"l2": "full-frame L2", "object_l2": "object-pixel L2", "contact_l2": "contact-window L2"}

# exploration metric -> label, scale for display, format; the per-episode ones get a one-seed SE
EXPLORATION_METRICS = {
    "visit_entropy": ("normalised visit entropy (20 × 20 grid)", 1.0, "{:.3f}"),
    "near_wall": ("frames within 2 cm of a side wall (%)", 100.0, "{:.1f}"),
    "lost_motion": ("commanded motion lost to the walls (%)", 100.0, "{:.1f}"),
    "grasp_fraction": ("frames with a grasp (%)", 100.0, "{:.1f}"),
    "contact_fraction": ("frames with gripper contact (%)", 100.0, "{:.1f}"),
    "cells_visited": ("workspace cells visited (of 100)", 1.0, "{:.1f}"),
    "object_displacement": ("object displacement per episode (m)", 1.0, "{:.3f}"),
    "mean_nonzero_force": ("mean non-zero gripper force (N)", 1.0, "{:.2f}"),
}
PER_EPISODE = ("near_wall", "grasp_fraction", "contact_fraction", "object_displacement")
# measured, but no claim of the paper: their comparison says "higher" / "lower" / "inconclusive"
# (by the same 2-SE rule) instead of a verdict, since more is not better (pushing into the walls)
NO_CLAIM = ("near_wall", "lost_motion")
# the scale issue 19 aims at; the report says what this run cut from it
AIM_SEEDS = 5
AIM_SAMPLE_COUNTS = (5, 10, 20, 40)
AIM_CONTROL_TASKS = 20
AIM_ENSEMBLE_SIZE = 4


# ---------------------------------------------------------------------------------------------
# small helpers


def verdict(mean: float | None, se: float | None) -> str:
    """The tables' rule (``decision.two_se_sign``): "yes" if mean > 2·se, "no" if mean < −2·se, else
    "inconclusive" (also without a standard error or with a zero one); "n/a" without a mean."""
    return {"positive": "yes", "negative": "no"}.get(two_se_sign(mean, se), two_se_sign(mean, se))
    if mean > 2 * se:
        return "yes"
    if mean < -2 * se:
        return "no"
    return "inconclusive"


def _num(x) -> float | None:
    """A finite float, or None (missing, None, NaN)."""
    if x is None or isinstance(x, bool):
        return None
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def load_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def _load_optional(path: Path) -> dict | None:
    return load_json(path) if Path(path).is_file() else None


def _se_of_mean(values) -> float | None:
    v = np.asarray(values, dtype=float)
    return float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else None


def _mean_all(values) -> float | None:
    """Mean of the values, None if any is missing."""
    vals = [_num(v) for v in values]
    return None if not vals or any(v is None for v in vals) else float(np.mean(vals))


def _mean_curves(curves) -> list | None:
    """Element-wise mean of per-step lists (None where any is None); None if any list is missing."""
    if not curves or any(c is None for c in curves) or len({len(c) for c in curves}) != 1:
        return None
    return [_mean_all(col) for col in zip(*curves, strict=True)]


def _compare(per_seed: list, one_seed_diffs: list | None, one_seed_scale: float = 1.0, one_seed_unit: str = "") -> dict:
    """Mean ± SE and verdict of a per-seed paired difference. With one seed, the SE is that of the
    mean of ``one_seed_diffs`` (paired per window / task / episode) times ``one_seed_scale``."""
    if not per_seed or any(v is None for v in per_seed):
        return {"mean": None, "se": None, "se_over": None, "per_seed": per_seed, "verdict": "n/a"}
    if len(per_seed) >= 2:
        mean, se = mean_se(per_seed)
        over = "seeds"
    else:
        mean = float(per_seed[0])
        se = None
        if one_seed_diffs is not None and len(one_seed_diffs) >= 2:
            se = one_seed_scale * _se_of_mean(one_seed_diffs)
        over = one_seed_unit if se is not None else None
    return {"mean": mean, "se": se, "se_over": over, "per_seed": per_seed, "verdict": verdict(mean, se)}


# ---------------------------------------------------------------------------------------------
# prediction on the held-out sets


def _paired_window_diffs(base: dict, arm: dict, metric: str) -> list[float] | None:
    _, wkey, mkey = PREDICTION_METRICS[metric]
    wb, wa = base.get(wkey), arm.get(wkey)
    if wb is None or wa is None or len(wb) != len(wa):
        return None
    mask = base.get(mkey) if mkey else [True] * len(wb)
    if mask is None or len(mask) != len(wb):
        return None
    return [x - y for x, y, m in zip(wb, wa, mask, strict=True) if m and _num(x) is not None and _num(y) is not None]


def improvement(base_runs: list[dict], arm_runs: list[dict], metric: str = "l2") -> dict:
    """% improvement of an arm over the baseline on ``metric``, paired per seed:
    ``100 · (L_base − L_arm) / L_base`` for each seed, then mean ± SE (see the module docstring)."""
    key = PREDICTION_METRICS[metric][0]
    per_seed = []
    for b, a in zip(base_runs, arm_runs, strict=True):
        lb, la = _num(b.get(key)), _num(a.get(key))
        per_seed.append(None if lb is None or la is None or lb <= 0 else 100.0 * (lb - la) / lb)
    diffs, scale = None, 1.0
    if len(base_runs) == 1 and per_seed and per_seed[0] is not None:
        diffs = _paired_window_diffs(base_runs[0], arm_runs[0], metric)
        scale = 100.0 / _num(base_runs[0][key])
    return _compare(per_seed, diffs, scale, "windows")


def _model_summary(runs: list[dict]) -> dict:
    """An arm's mean metrics over the seeds' eval files of one held-out set and N."""
    l2s = [r["l2"] for r in runs]
    l2, se = mean_se(l2s)
    over = "seeds"
    if len(runs) == 1:
        se, over = _se_of_mean(runs[0].get("window_l2") or []), "windows"
    per_step = {
        k: _mean_curves([r.get("per_step", {}).get(k) for r in runs])
        for k in ("model_l2", "model_object_l2", "model_contact_l2")
    }
    return {
        "l2": l2,
        "l2_se": se,
        "l2_se_over": over,
        "object_l2": _mean_all([r.get("object_l2") for r in runs]),
        "contact_l2": _mean_all([r.get("contact_l2") for r in runs]),
        "l2_at_h": _mean_all([r.get("l2_at_h") for r in runs]),
        "psnr": _mean_all([psnr_from_mse(r["per_step"]["model_l2"]) for r in runs]),
        "ssim": _mean_all([r.get("ssim") for r in runs]),
        "d_auc": _mean_all([r.get("d_auc") for r in runs]),
        "per_seed_l2": l2s,
        "per_step": {k: v for k, v in per_step.items() if v is not None},
    }


def _reference(ev: dict, who: str) -> dict:
    """The pretrained model's (``who="model"``) or copy-last-frame's (``"copy"``) numbers."""
    prefix = "" if who == "model" else "copy_last_frame_"
    steps = ev.get("per_step", {})
    return {
        "l2": ev[f"{prefix}l2"],
        "object_l2": _num(ev.get(f"{prefix}object_l2")),
        "contact_l2": _num(ev.get(f"{prefix}contact_l2")),
        "l2_at_h": _num(ev.get(f"{prefix}l2_at_h")),
        "psnr": psnr_from_mse(steps[f"{who}_l2"]),
        "ssim": _num(ev.get(f"{prefix}ssim")),
        "per_step": {k: steps[f"{who}_{k}"] for k in ("l2", "object_l2", "contact_l2") if f"{who}_{k}" in steps},
    }
