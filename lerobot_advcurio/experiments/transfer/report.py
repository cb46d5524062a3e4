"""The transfer experiment's results: ``metrics.json`` (schema 2), the figures and ``report.md``.

Nothing here is typed in by hand: every number comes from the files the stages wrote, at the paths
of :mod:`.layout`. The experiment's report stage (``Experiment.report``) reads its datasets and checkpoints (the
exploration columns, the example predictions) and hands plain data to :func:`write_results`,
which does the rest and is what the tests drive with a synthetic output folder.

Each claim compares a planning arm with ``random`` and gets a verdict by :func:`verdict`: "yes"
where the difference exceeds 2 standard errors, "no" where it exceeds 2 SE the other way,
"inconclusive" otherwise, "n/a" where the metric does not exist (e.g. no object pixels). The
standard error is across seeds (of the per-seed paired differences) when there are two seeds or
more; with one seed it is over the paired per-window differences of the held-out set (per task
for control, per episode for exploration fractions), and each row says which.
"""

from __future__ import annotations

import json
import math
import shlex
from pathlib import Path

import numpy as np

from lerobot_advcurio.experiments.results_io import mean_se, replace_block, write_json
from lerobot_advcurio.experiments.transfer import figures, layout
from lerobot_advcurio.experiments.transfer.exploration import (
    NONZERO_FORCE_N,
    exploration_stats,
    object_displacement,
    wall_stats,
)
from lerobot_advcurio.experiments.transfer.layout import ARMS, BASELINE, HELDOUT_SETS, PLANNING_ARMS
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
    """The verdict rule: "yes" if mean > 2·se, "no" if mean < −2·se, else "inconclusive"
    ("inconclusive" without a standard error or with a zero one, e.g. one seed: nothing then says
    how far the mean could be off; "n/a" without a mean)."""
    if mean is None or not math.isfinite(mean):
        return "n/a"
    if se is None or not math.isfinite(se) or se <= 0:
        return "inconclusive"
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


def prediction_section(out: Path, seeds, sample_counts) -> dict:
    """Per held-out set: the pretrained model, copy-last-frame, each arm per N, and each planning
    arm's improvements over random (``improvement_pct[arm][N][metric]``)."""
    section = {}
    for heldout in HELDOUT_SETS:
        pre = load_json(layout.pretrained_eval(out, heldout))
        evals = {
            (s, arm, n): load_json(layout.arm_eval(out, s, heldout, arm, n))
            for s in seeds
            for arm in ARMS
            for n in sample_counts
        }
        runs = {(arm, n): [evals[(s, arm, n)] for s in seeds] for arm in ARMS for n in sample_counts}
        section[heldout] = {
            "windows": pre["windows"],
            "object_windows": pre.get("object_windows"),
            "contact_windows": pre.get("contact_windows"),
            "pretrained_only": _reference(pre, "model"),
            "copy_last_frame": _reference(pre, "copy"),
            "arms": {arm: {str(n): _model_summary(runs[(arm, n)]) for n in sample_counts} for arm in ARMS},
            "improvement_pct": {
                arm: {
                    str(n): {m: improvement(runs[(BASELINE, n)], runs[(arm, n)], m) for m in PREDICTION_METRICS}
                    for n in sample_counts
                }
                for arm in PLANNING_ARMS
            },
        }
    return section


# ---------------------------------------------------------------------------------------------
# exploration


def _per_episode(columns: dict, key: str) -> list[float] | None:
    """The per-episode values of a per-frame fraction (or the displacement), in episode order."""
    if key == "object_displacement":
        return object_displacement(columns)
    episodes = np.asarray(columns["episode_index"])
    out = []
    for e in np.unique(episodes):
        m = episodes == e
        if key == "grasp_fraction":
            out.append(float(np.asarray(columns["grasped"])[m].mean()))
        elif key == "contact_fraction":
            out.append(float((np.asarray(columns["gripper_force"])[m] > NONZERO_FORCE_N).mean()))
        elif key == "near_wall":
            if columns.get("applied_action") is None:
                return None
            out.append(wall_stats(columns["state"][m], columns["action"][m], columns["applied_action"][m])["near_wall"])
    return out


def exploration_section(columns: dict[str, dict[int, dict]]) -> tuple[dict, dict, dict]:
    """``columns[arm][seed]``: ``exploration.dataset_columns`` of that arm's data. Returns the
    metrics section (per arm, and per planning arm its differences from random), the visit counts
    pooled over seeds and the gripper forces per arm (for the figures)."""
    seeds = sorted(next(iter(columns.values())))
    stats = {arm: {s: exploration_stats(columns[arm][s]) for s in seeds} for arm in ARMS}
    section: dict = {"arms": {}, "vs_random": {}}
    visits, forces = {}, {}
    for arm in ARMS:
        per_seed = [stats[arm][s] for s in seeds]
        pooled = np.sum([np.asarray(st["visits"]) for st in per_seed], axis=0)
        visits[arm] = pooled
        forces[arm] = np.concatenate([np.asarray(columns[arm][s]["gripper_force"]) for s in seeds])
        row = {}
        for key in EXPLORATION_METRICS:
            vals = [_num(st.get(key)) for st in per_seed]
            row[key] = _mean_all(vals)
            row[f"{key}_se"] = _se_of_mean(vals) if row[key] is not None else None
        row.update(
            cells_visited_pooled=int((pooled > 0).sum()),
            cells_total=per_seed[0]["cells_total"],
            frames_per_seed=[st["frames"] for st in per_seed],
        )
        section["arms"][arm] = row
    for arm in PLANNING_ARMS:
        section["vs_random"][arm] = {}
        for key in EXPLORATION_METRICS:
            per_seed = [
                None
                if _num(stats[arm][s].get(key)) is None or _num(stats[BASELINE][s].get(key)) is None
                else stats[arm][s][key] - stats[BASELINE][s][key]
                for s in seeds
            ]
            diffs = None
            if len(seeds) == 1 and key in PER_EPISODE:
                a, b = _per_episode(columns[arm][seeds[0]], key), _per_episode(columns[BASELINE][seeds[0]], key)
                if a is not None and b is not None and len(a) == len(b):
                    diffs = [x - y for x, y in zip(a, b, strict=True)]
            c = _compare(per_seed, diffs, 1.0, "episodes")
            if key in NO_CLAIM:
                c["verdict"] = {"yes": "higher", "no": "lower"}.get(c["verdict"], c["verdict"])
            section["vs_random"][arm][key] = c
    section["object_displacement_recorded"] = all(
        columns[arm][s].get("object_positions") is not None for arm in ARMS for s in seeds
    )
    return section, visits, forces


# ---------------------------------------------------------------------------------------------
# control, oracle, compute, domain A


def _tasks_by_key(run: dict) -> dict:
    return {(t.get("seed"), t.get("object_index")): t for t in run.get("tasks") or []}


def control_section(out: Path, seeds, n: int) -> dict:
    """Push-to-goal with each arm's model fine-tuned on N episodes, and each planning arm's
    success (percentage points) and final-distance improvement (%) over random, paired per seed
    (with one seed: per task, matched by task seed and object)."""
    runs = {arm: [load_json(layout.control_file(out, s, arm, n)) for s in seeds] for arm in ARMS}
    section: dict = {"n": n, "arms": {}, "vs_random": {}, "calibration": None}
    for arm in ARMS:
        rates = [r["success_rate"] for r in runs[arm]]
        rate, se = mean_se(rates)
        over = "seeds"
        if len(seeds) == 1:
            se, over = _se_of_mean([float(t["success"]) for t in runs[arm][0].get("tasks") or []]), "tasks"
        section["arms"][arm] = {
            "success_rate": rate,
            "success_rate_se": se,
            "se_over": over,
            "mean_final_distance": float(np.mean([r["mean_final_distance"] for r in runs[arm]])),
            "mean_initial_distance": float(np.mean([r["mean_initial_distance"] for r in runs[arm]])),
            "tasks_per_seed": [len(r.get("tasks") or []) for r in runs[arm]],
        }
    for arm in PLANNING_ARMS:
        base, mine = runs[BASELINE], runs[arm]
        success = [100.0 * (a["success_rate"] - b["success_rate"]) for a, b in zip(mine, base, strict=True)]
        distance = [
            None
            if b["mean_final_distance"] <= 0
            else 100.0 * (b["mean_final_distance"] - a["mean_final_distance"]) / b["mean_final_distance"]
            for a, b in zip(mine, base, strict=True)
        ]
        s_diffs = d_diffs = None
        d_scale = 1.0
        if len(seeds) == 1:
            tb, ta = _tasks_by_key(base[0]), _tasks_by_key(mine[0])
            common = [k for k in tb if k in ta]
            if common and len(common) == len(tb) == len(ta):
                s_diffs = [100.0 * (float(ta[k]["success"]) - float(tb[k]["success"])) for k in common]
                d_diffs = [tb[k]["final_distance"] - ta[k]["final_distance"] for k in common]
                d_scale = 100.0 / base[0]["mean_final_distance"] if base[0]["mean_final_distance"] > 0 else math.nan
        section["vs_random"][arm] = {
            "success_pp": _compare(success, s_diffs, 1.0, "tasks"),
            "final_distance_pct": _compare(distance, d_diffs, d_scale, "tasks"),
        }
    # the pretrained model on the same tasks, fine-tuned on nothing (runs from before it was measured lack it)
    pre = [_load_optional(layout.control_file(out, s, layout.PRETRAINED_ONLY, 0)) for s in seeds]
    section["pretrained"] = None
    if all(r is not None for r in pre):
        rates = [r["success_rate"] for r in pre]
        rate, se = mean_se(rates)
        success = [100.0 * (a["success_rate"] - b["success_rate"]) for a, b in zip(runs[BASELINE], pre, strict=True)]
        d_mean, d_se = mean_se(success)
        section["pretrained"] = {
            "success_rate": rate,
            "success_rate_se": se
            if len(seeds) > 1
            else _se_of_mean([float(t["success"]) for t in pre[0].get("tasks") or []]),
            "se_over": "seeds" if len(seeds) > 1 else "tasks",
            "mean_final_distance": float(np.mean([r["mean_final_distance"] for r in pre])),
            "mean_initial_distance": float(np.mean([r["mean_initial_distance"] for r in pre])),
            "tasks_per_seed": [len(r.get("tasks") or []) for r in pre],
            "random_minus_pretrained_pp": {"mean": d_mean, "se": d_se, "per_seed": success},
        }
    cal = _load_optional(layout.calibration_file(out))
    if cal is not None:
        section["calibration"] = cal
    return section


def _oracle_summary(o: dict | None) -> dict | None:
    if o is None:
        return None
    keep = (
        "replans",
        "candidates",
        "domain",
        "seed",
        "rho",
        "rho_given_motion",
        "rho_motion_error",
        "rho_motion_unrealism",
        "plan_minus_random_l2",
        "tie_rate",
        "sigmoid_tie_rate",
    )
    return _finite({k: o[k] for k in keep if k in o})


def _finite(obj):
    """``obj`` with every non-finite float (an SE over one replan, a rho with a constant side) as
    None: metrics.json stays valid JSON and every reader takes None for "not measured"."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def oracle_section(out: Path, seeds) -> dict:
    """Spearman ρ(D's unrealism, M's true error) on the pretrained model and on each seed's last
    ``curious_online`` refit; ``online_last`` pools the seeds (mean ± SE across seeds with two or
    more, else that seed's ρ ± its SE over replans)."""
    pretrained = _oracle_summary(_load_optional(layout.oracle_file(out, "pretrained")))
    online = {
        str(s): _oracle_summary(_load_optional(layout.oracle_file(out, layout.online_last_name(s)))) for s in seeds
    }
    rhos = [None if o is None else _num(o["rho"]["mean"]) for o in online.values()]
    pooled = None
    if rhos and all(r is not None for r in rhos):
        if len(rhos) >= 2:
            mean, se = mean_se(rhos)
            pooled = {"mean": mean, "se": se, "se_over": "seeds"}
        else:
            only = next(iter(online.values()))["rho"]
            pooled = {"mean": rhos[0], "se": _num(only.get("se")), "se_over": "replans"}
        pooled["verdict"] = verdict(pooled["mean"], pooled["se"])
    if pretrained is not None:
        r = pretrained["rho"]
        pretrained["verdict"] = verdict(_num(r.get("mean")), _num(r.get("se")))
    return {"pretrained": pretrained, "online_last": online, "online_last_pooled": pooled}


COMPUTE_KEYS = ("collect_s", "planning_s", "replans", "flops_per_replan", "refit_s", "refits")


def compute_section(out: Path, seeds) -> dict:
    """Per arm, means over seeds of its compute file (None where missing), the planning seconds per
    replan, and disagreement's FLOPs and planning time per replan relative to curiosity's."""
    section: dict = {"arms": {}}
    for arm in ARMS:
        files = [_load_optional(layout.compute_file(out, s, arm)) for s in seeds]
        if any(f is None for f in files):
            section["arms"][arm] = None
            continue
        row = {k: _mean_all([f.get(k) for f in files]) for k in COMPUTE_KEYS}
        per_replan = [None if not _num(f.get("replans")) else _num(f.get("planning_s")) / f["replans"] for f in files]
        row["planning_s_per_replan"] = _mean_all(per_replan)
        section["arms"][arm] = row
    c, d = section["arms"].get("curious"), section["arms"].get("disagreement")

    def ratio(key):
        if c is None or d is None or not _num(c.get(key)) or _num(d.get(key)) is None:
            return None
        return d[key] / c[key]

    section["disagreement_over_curious"] = {
        "flops_per_replan": ratio("flops_per_replan"),
        "planning_s_per_replan": ratio("planning_s_per_replan"),
    }
    return section


def domain_a_section(out: Path) -> dict | None:
    ev = _load_optional(layout.domain_a_eval(out))
    if ev is None:
        return None
    ratio = ev["l2"] / ev["copy_last_frame_l2"] if ev["copy_last_frame_l2"] > 0 else None
    return {
        "windows": ev["windows"],
        "l2": ev["l2"],
        "copy_last_frame_l2": ev["copy_last_frame_l2"],
        "model_over_copy_last": ratio,
        "beats_copy_last": None if ratio is None else ratio < 1.0,
    }


def recorded_budget(checkpoint: Path) -> dict | None:
    """What a fine-tune's own ``train_config.json`` says it did (None where the file is missing):
    steps, batch size, seed, optimizer, scheduler, the pretrained model it started from and the
    episodes it trained on."""
    path = Path(checkpoint) / "train_config.json"
    if not path.is_file():
        return None
    c = json.loads(path.read_text())
    pretrained = (c.get("policy") or {}).get("pretrained_path")
    return {
        "steps": c.get("steps"),
        "batch_size": c.get("batch_size"),
        "seed": c.get("seed"),
        "optimizer": c.get("optimizer"),
        "scheduler": c.get("scheduler"),
        "pretrained_from": None if pretrained is None else Path(str(pretrained)).as_posix().split("/")[-4:],
        "episodes": (c.get("dataset") or {}).get("episodes"),
    }


def recorded_budgets(out: Path, seeds, sample_counts) -> dict:
    """``{"seed<s>_n<n>": {arm: recorded_budget}}`` for every fine-tune of the experiment."""
    return {
        f"seed{s}_n{n}": {arm: recorded_budget(layout.finetune_checkpoint(out, s, arm, n)) for arm in ARMS}
        for s in seeds
        for n in sample_counts
    }


def budget_mismatches(recorded: dict, sample_counts=None) -> list[str]:
    """Where the arms' recorded fine-tunes differ (or one is missing, or trained on other than its
    first N episodes); empty when every arm got the same budget."""
    wrong = []
    for key, arms in recorded.items():
        n = int(key.rsplit("_n", 1)[1])
        for arm, b in arms.items():
            if b is None:
                wrong.append(f"{key}: {arm} has no recorded train_config.json")
            elif b["episodes"] is not None and list(b["episodes"]) != list(range(n)):
                wrong.append(f"{key}: {arm} trained on episodes {b['episodes']}, not the first {n}")
        present = {a: b for a, b in arms.items() if b is not None}
        for arm, b in present.items():
            base_arm, base = next(iter(present.items()))
            for field in sorted(set(b) | set(base)):
                if json.dumps(b.get(field), sort_keys=True) != json.dumps(base.get(field), sort_keys=True):
                    wrong.append(f"{key}: {arm} {field}={b.get(field)!r} but {base_arm} {field}={base.get(field)!r}")
    return wrong


def budgets_equal(recorded: dict) -> bool:
    """True when every arm's recorded fine-tunes are the same (see :func:`budget_mismatches`)."""
    return not budget_mismatches(recorded)


# ---------------------------------------------------------------------------------------------
# the report


def reproduce_command(cfg) -> str:
    args = ["advcurio-experiment", f"--preset={cfg.preset}", f"--output_dir={cfg.output_dir}"]
    if cfg.seeds is not None:
        args.append(f"--seeds=[{','.join(map(str, cfg.seeds))}]")
    if cfg.sample_counts is not None:
        args.append(f"--sample_counts=[{','.join(map(str, cfg.sample_counts))}]")
    for name in ("pretrain_steps", "finetune_steps", "domain_a_repo_id", "domain_a_root"):
        if getattr(cfg, name, None) is not None:
            args.append(f"--{name}={getattr(cfg, name)}")
    if getattr(cfg, "device", "cpu") != "cpu":
        args.append(f"--device={cfg.device}")
    return " ".join(shlex.quote(a) for a in args)


def build_metrics(
    out: Path,
    *,
    preset: str,
    settings: dict,
    seeds,
    sample_counts,
    columns: dict,
    budgets: dict,
    timings: dict,
    command: str,
) -> tuple[dict, dict, dict]:
    """metrics.json's content from the files under ``out`` and the arms' dataset ``columns``;
    also the pooled visits and the forces per arm (for the figures)."""
    seeds, ns = list(seeds), list(sample_counts)
    exploration, visits, forces = exploration_section(columns)
    metrics = {
        "schema": SCHEMA,
        "preset": preset,
        "seeds": seeds,
        "sample_counts": ns,
        "arms": list(ARMS),
        "heldout_sets": list(HELDOUT_SETS),
        "se_over": "seeds" if len(seeds) > 1 else "one seed: paired per window / task / episode",
        "prediction": prediction_section(out, seeds, ns),
        "exploration": exploration,
        "control": control_section(out, seeds, max(ns)),
        "oracle": oracle_section(out, seeds),
        "compute": compute_section(out, seeds),
        "domain_a": domain_a_section(out),
        "budgets": budgets,
        # what each fine-tune's own train_config.json recorded, compared across the arms
        "budget_mismatches": budget_mismatches(recorded_budgets(out, seeds, ns)),
        "budgets_equal": budgets_equal(recorded_budgets(out, seeds, ns)),
        "timings_s": timings,
        "settings": settings,
        "command": command,
    }
    return metrics, visits, forces


def write_results(
    out: Path,
    *,
    preset: str,
    settings: dict,
    seeds,
    sample_counts,
    columns: dict,
    budgets: dict,
    timings: dict,
    command: str,
    examples: dict | None = None,
) -> dict:
    """Write metrics.json, figures/ and report.md under ``out`` from plain data (see
    :func:`build_metrics`); ``examples[set]`` = ``prediction.example_predictions(...,
    include_context=True)`` rows for the predictions figures (none drawn without)."""
    out = Path(out)
    m, visits, forces = build_metrics(
        out,
        preset=preset,
        settings=settings,
        seeds=seeds,
        sample_counts=sample_counts,
        columns=columns,
        budgets=budgets,
        timings=timings,
        command=command,
    )
    fig_dir = out / "figures"
    ns = m["sample_counts"]
    curves = {
        h: {
            arm: {k: [m["prediction"][h]["improvement_pct"][arm][str(n)]["l2"][k] for n in ns] for k in ("mean", "se")}
            for arm in PLANNING_ARMS
        }
        for h in HELDOUT_SETS
    }
    m["figures"] = {
        "l2_improvement": "figures/l2_improvement.png",
        "coverage": "figures/coverage_heatmaps.png",
        "gripper_force": "figures/gripper_force_hist.png",
        "predictions": {},
    }
    figures.l2_improvement_by_set(ns, curves, fig_dir / "l2_improvement.png")
    figures.coverage_heatmaps(visits, fig_dir / "coverage_heatmaps.png")
    figures.gripper_force_hist(forces, fig_dir / "gripper_force_hist.png")
    for heldout, rows in (examples or {}).items():
        name = f"figures/predictions_{heldout}.png"
        figures.prediction_panel(rows, out / name, title=f"held-out set `{heldout}`")
        m["figures"]["predictions"][heldout] = name
    write_json(out / "metrics.json", m)
    (out / "report.md").write_text(render_markdown(m))
    return {"report": str(out / "report.md"), "metrics": str(out / "metrics.json")}


# ---------------------------------------------------------------------------------------------
# report.md


def _fmt(x, fmt: str = "{:.5f}") -> str:
    return "n/a" if _num(x) is None else fmt.format(x)


def _pm(c: dict | None, fmt: str = "{:+.1f}", unit: str = "") -> str:
    """'mean ± se unit' of a comparison, 'n/a' without a mean, 'mean (no SE)' without an SE."""
    if c is None or _num(c.get("mean")) is None:
        return "n/a"
    if _num(c.get("se")) is None:
        return f"{fmt.format(c['mean'])}{unit} (no SE)"
    return f"{fmt.format(c['mean'])} ± {fmt.replace('+', '').format(c['se'])}{unit}"


def _claim(c: dict | None, fmt: str = "{:+.1f}", unit: str = "") -> str:
    """A comparison with its verdict in bold where it is a yes or a no."""
    v = "n/a" if c is None else c["verdict"]
    return f"{_pm(c, fmt, unit)} | {f'**{v}**' if v in ('yes', 'no') else v}"


def _se_over(c: dict | None) -> str:
    return "" if c is None or not c.get("se_over") else c["se_over"]


def _cut_line(seeds, ns, settings: dict | None = None) -> str:
    """What this run has of the scale the experiment aims at, and what it cut."""
    g = (settings or {}).get
    cut = []
    if len(seeds) < AIM_SEEDS:
        cut.append(f"{len(seeds)} seed{'' if len(seeds) == 1 else 's'} instead of {AIM_SEEDS}")
    missing = [n for n in AIM_SAMPLE_COUNTS if n not in ns]
    if missing:
        cut.append(f"no N = {', '.join(map(str, missing))}")
    if g("control_tasks") is not None and g("control_tasks") < AIM_CONTROL_TASKS:
        cut.append(f"{g('control_tasks')} push tasks per seed and arm instead of {AIM_CONTROL_TASKS}")
    if g("ensemble_size") is not None and g("ensemble_size") < AIM_ENSEMBLE_SIZE:
        cut.append(f"a K = {g('ensemble_size')} ensemble instead of {AIM_ENSEMBLE_SIZE}")
    if g("ensemble_steps") and g("pretrain_steps") and g("ensemble_steps") < g("pretrain_steps"):
        cut.append(f"the ensemble pretrained {g('ensemble_steps')} steps, M {g('pretrain_steps')}")
    aim = (
        f"Aimed scale: {AIM_SEEDS} seeds, N ∈ {{{', '.join(map(str, AIM_SAMPLE_COUNTS))}}}, "
        f"≥ {AIM_CONTROL_TASKS} push tasks, a K = {AIM_ENSEMBLE_SIZE} ensemble pretrained like M"
    )
    return f"{aim}; this run: " + ("; ".join(cut) + "." if cut else "all of it.")


def render_markdown(m: dict) -> str:
    s = m["settings"]
    seeds, ns = m["seeds"], m["sample_counts"]
    n_max = max(ns)
    g = s.get
    lines = [
        f"# Adversarial curiosity, domain transfer A → B (preset `{m['preset']}`)",
        "",
        f"Reproduce: `{m['command']}`",
        "",
        "## Rules fixed before the run",
        "",
        *[f"{i}. {rule.format(sets=', '.join(m['heldout_sets']))}" for i, rule in enumerate(RULES, 1)],
        "",
        "Standard errors: "
        + (
            f"across the {len(seeds)} seeds, of the per-seed paired differences."
            if len(seeds) > 1
            else "one seed only, so over the paired per-window differences of each held-out set "
            "(per task for control, per episode for the exploration fractions); each table "
            "names it."
        ),
        f"Budgets identical for all arms ({', '.join(m['arms'])}), as each fine-tune's train_config.json "
        f"recorded them: **{'yes' if m['budgets_equal'] else 'NO'}**."
        + "".join(f"\n- {line}" for line in m.get("budget_mismatches", [])[:10]),
        "",
        "## Setup",
        "",
        f"Seeds {seeds}; per seed and arm {g('n_max')} domain-B episodes of {g('episode_length')} steps, the same "
        f"episode seeds for every arm; fine-tuning {g('finetune_steps')} steps of batch {g('finetune_batch_size')} "
        f"on the first N ∈ {ns} episodes. Model preset `{g('model_preset')}`, pretrained {g('pretrain_steps')} steps "
        f"(batch {g('pretrain_batch_size')}) on {g('domain_a_episodes')} domain-A episodes. CEM {g('cem_samples')} "
        f"samples × {g('cem_iterations')} iterations, {g('cem_elites')} elites, replanning every "
        f"{g('replan_interval')} steps. Held-out windows start every {g('eval_stride') or 1} frame(s). "
        f"Total wall time {m['timings_s'].get('total_before_report', math.nan) / 60:.1f} min.",
        "",
        _cut_line(seeds, ns, s),
        "",
    ]
    da = m["domain_a"]
    lines += ["## Pretraining on domain A", ""]
    if da is None:
        lines += ["No domain-A held-out evaluation was written: n/a.", ""]
    else:
        lines += [
            f"On {da['windows']} held-out domain-A windows the pretrained model's L2 is {da['l2']:.5f} against "
            f"copy-last-frame's {da['copy_last_frame_l2']:.5f}: ratio model / copy-last "
            f"**{_fmt(da['model_over_copy_last'], '{:.3f}')}** "
            f"({'beats' if da['beats_copy_last'] else 'does not beat'} copy-last-frame).",
            "",
        ]

    lines += [
        "## Prediction error on the held-out domain-B sets",
        "",
        "L2 = mean squared error per pixel over the predicted horizon (frames in [0, 1]). Improvement = "
        "(L2 random − L2 arm) / L2 random, in %, paired per seed; positive favours the arm. Object-pixel L2 "
        "is taken over the pixels that show an object in the true frame; contact-window L2 over the windows "
        "where a finger touches an object. n/a: the set has no such pixels or windows (or no annotations).",
        "",
    ]
    for heldout in m["heldout_sets"]:
        h = m["prediction"][heldout]
        lines += [
            f"### Held-out set `{heldout}` ({h['windows']} windows"
            + (f", {h['contact_windows']} contact windows" if h.get("contact_windows") is not None else "")
            + ")",
            "",
        ]
        for metric in PREDICTION_METRICS:
            lines += [
                f"Claim: fine-tuning on the arm's data lowers the {METRIC_LABELS[metric]} (vs random).",
                "",
                "| arm | N | " + f"{METRIC_LABELS[metric]} arm | random | improvement (%) | verdict | SE over |",
                "|---|---|---|---|---|---|---|",
            ]
            for arm in PLANNING_ARMS:
                for n in ns:
                    a, r = h["arms"][arm][str(n)], h["arms"][BASELINE][str(n)]
                    c = h["improvement_pct"][arm][str(n)][metric]
                    lines.append(
                        f"| {arm} | {n} | {_fmt(a[metric])} | {_fmt(r[metric])} | {_claim(c)} | {_se_over(c)} |"
                    )
            pre, copy = h["pretrained_only"], h["copy_last_frame"]
            lines += ["", f"Reference: pretrained only {_fmt(pre[metric])}, copy-last-frame {_fmt(copy[metric])}.", ""]
        lines += ["| model | L2 | PSNR | SSIM |", "|---|---|---|---|"]
        for arm in ARMS:
            a = h["arms"][arm][str(n_max)]
            lines.append(
                f"| {arm}, N={n_max} | {_fmt(a['l2'])} | {_fmt(a['psnr'], '{:.2f}')} | {_fmt(a['ssim'], '{:.3f}')} |"
            )
        for name, label in (("pretrained_only", "pretrained only"), ("copy_last_frame", "copy last frame")):
            r = h[name]
            lines.append(f"| {label} | {_fmt(r['l2'])} | {_fmt(r['psnr'], '{:.2f}')} | {_fmt(r['ssim'], '{:.3f}')} |")
        lines.append("")
        if heldout in m["figures"]["predictions"]:
            lines += [f"![predictions on `{heldout}`]({m['figures']['predictions'][heldout]})", ""]
    lines += [f"![L2 improvement vs N]({m['figures']['l2_improvement']})", ""]

    e = m["exploration"]
    lines += [
        "## Exploration (each arm's domain-B data)",
        "",
        "Mean per seed (± SE across seeds where there are two or more).",
        "",
        "| metric | " + " | ".join(ARMS) + " |",
        "|---|" + "---|" * len(ARMS),
    ]
    for key, (label, scale, fmt) in EXPLORATION_METRICS.items():
        cells = []
        for arm in ARMS:
            v, se = e["arms"][arm][key], e["arms"][arm][f"{key}_se"]
            cells.append(
                "n/a" if v is None else fmt.format(scale * v) + ("" if se is None else f" ± {fmt.format(scale * se)}")
            )
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append(
        f"| cells visited, all seeds pooled (of {e['arms'][BASELINE]['cells_total']}) | "
        + " | ".join(str(e["arms"][arm]["cells_visited_pooled"]) for arm in ARMS)
        + " |"
    )
    if not e["object_displacement_recorded"]:
        lines += ["", "Object displacement: n/a, the arms' datasets do not record object positions."]
    lines += [
        "",
        "Claim: the arm's data explore more than random's (difference arm − random; the wall rows are "
        "no claim, only higher / lower by the same rule).",
        "",
        "| metric | " + " | ".join(f"{arm} − random | verdict" for arm in PLANNING_ARMS) + " |",
        "|---|" + "---|---|" * len(PLANNING_ARMS),
    ]
    for key, (label, scale, fmt) in EXPLORATION_METRICS.items():
        cells = []
        for arm in PLANNING_ARMS:
            c = e["vs_random"][arm][key]
            scaled = (
                None
                if c["mean"] is None
                else {**c, "mean": scale * c["mean"], "se": None if c["se"] is None else scale * c["se"]}
            )
            cells.append(_claim(scaled if scaled else c, fmt.replace("{:", "{:+")))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"![coverage]({m['figures']['coverage']})",
        "",
        f"![gripper forces]({m['figures']['gripper_force']})",
        "",
    ]

    ctrl = m["control"]
    lines += ["## Control: push an object to a goal image (CEM, `goal_distance` objective)", ""]
    cal = ctrl["calibration"]
    if cal is None:
        lines += ["Calibration: n/a (no calibration file).", ""]
    else:
        lines += [
            f"Calibrated on {cal.get('validation_tasks')} validation tasks (never the held-out seeds): push distance "
            f"{_fmt(cal.get('distance_m'), '{:.3f}')} m in {cal.get('steps')} steps, where the pretrained-only "
            f"model succeeds in {_fmt(100 * cal['validation_success_rate'] if _num(cal.get('validation_success_rate')) is not None else None, '{:.0f}')}% "
            "(target 20–60 %).",
            "",
        ]
    lines += [
        f"Models fine-tuned on N={ctrl['n']}. Each task starts the gripper low, right behind the object; the goal "
        "image is the scene a straight push ends in (object at the goal, gripper moved with it). "
        "Success = object centre within 3 cm of the goal.",
        "",
        "| arm | success rate (%) | mean final distance (m) | mean initial distance (m) | tasks per seed |",
        "|---|---|---|---|---|",
    ]
    rows = [("pretrained only (no fine-tune)", ctrl.get("pretrained"))] + [(arm, ctrl["arms"][arm]) for arm in ARMS]
    for name, a in rows:
        if a is None:
            lines.append(f"| {name} | n/a (not measured in this run) | | | |")
            continue
        lines.append(
            f"| {name} | {_pm({'mean': 100 * a['success_rate'], 'se': None if a['success_rate_se'] is None else 100 * a['success_rate_se']}, '{:.0f}')} | "
            f"{a['mean_final_distance']:.3f} | {a['mean_initial_distance']:.3f} | {a['tasks_per_seed']} |"
        )
    if ctrl.get("pretrained") is not None:
        d = ctrl["pretrained"]["random_minus_pretrained_pp"]
        lines += [
            "",
            f"Fine-tuning on random data changed success by {_pm(d, '{:+.0f}')} pp against the pretrained model alone "
            "(an arm that beats random may only be hurt less by its fine-tune).",
        ]
    lines += [
        "",
        "Claim: the arm's model controls better than random's.",
        "",
        "| arm | success − random (pp) | verdict | final-distance improvement (%) | verdict | SE over |",
        "|---|---|---|---|---|---|",
    ]
    for arm in PLANNING_ARMS:
        c = ctrl["vs_random"][arm]
        lines.append(
            f"| {arm} | {_claim(c['success_pp'])} | {_claim(c['final_distance_pct'])} | {_se_over(c['success_pp'])} |"
        )
    lines.append("")

    o = m["oracle"]
    lines += [
        "## Oracle check: does D's unrealism rank M's true error?",
        "",
        "Spearman ρ(D's unrealism, M's true L2) over executed candidates per replan; ρ > 0 means the "
        "curiosity assumption holds. Verdict: ρ against 0 by the rule above.",
        "",
        "| model | ρ | verdict | ρ given the commanded motion | verdict | replans | plan − random candidate L2 |",
        "|---|---|---|---|---|---|---|",
    ]
    rows = [("pretrained (before collection)", o["pretrained"])]
    rows += [(f"curious_online, seed {s}, last refit", v) for s, v in o["online_last"].items()]
    for label, v in rows:
        if v is None:
            lines.append(f"| {label} | n/a | n/a | n/a | n/a | | |")
            continue
        rho = {"mean": _num(v["rho"].get("mean")), "se": _num(v["rho"].get("se"))}
        rho["verdict"] = verdict(rho["mean"], rho["se"])
        partial = v.get("rho_given_motion")  # runs from before it was measured lack it
        partial = None if partial is None else {"mean": _num(partial.get("mean")), "se": _num(partial.get("se"))}
        if partial is not None:
            partial["verdict"] = verdict(partial["mean"], partial["se"])
        gap = v.get("plan_minus_random_l2") or {}
        lines.append(
            f"| {label} | {_claim(rho, '{:+.3f}')} | {'n/a | n/a' if partial is None else _claim(partial, '{:+.3f}')} | "
            f"{v['rho'].get('n', v.get('replans'))} | "
            f"{_pm({'mean': _num(gap.get('mean')), 'se': _num(gap.get('se'))}, '{:+.5f}')} |"
        )
    if o["online_last_pooled"] is not None:
        lines.append(
            f"| curious_online, last refit, seeds pooled (SE over {o['online_last_pooled']['se_over']}) | "
            f"{_claim(o['online_last_pooled'], '{:+.3f}')} | | | | |"
        )
    lines.append("")

    comp = m["compute"]
    lines += [
        "## Compute",
        "",
        "| arm | collection (s) | planning (s) | replans | planning per replan (s) | FLOPs per replan | "
        "online refits | refit time (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for arm in ARMS:
        a = comp["arms"][arm]
        if a is None:
            lines.append(f"| {arm} | n/a | n/a | n/a | n/a | n/a | n/a | n/a |")
            continue
        lines.append(
            f"| {arm} | {_fmt(a['collect_s'], '{:.0f}')} | {_fmt(a['planning_s'], '{:.0f}')} | "
            f"{_fmt(a['replans'], '{:.0f}')} | {_fmt(a['planning_s_per_replan'], '{:.3f}')} | "
            f"{_fmt(a['flops_per_replan'], '{:.3g}')} | {_fmt(a['refits'], '{:.0f}')} | "
            f"{_fmt(a['refit_s'], '{:.0f}')} |"
        )
    r = comp["disagreement_over_curious"]
    lines += [
        "",
        f"Disagreement (K-model ensemble) over curiosity, per replan: FLOPs × "
        f"{_fmt(r['flops_per_replan'], '{:.2f}')}, wall time × {_fmt(r['planning_s_per_replan'], '{:.2f}')}.",
        "",
        "## Timings (s)",
        "",
        "| stage | seconds |",
        "|---|---|",
        *[f"| {k} | {v:.0f} |" for k, v in m["timings_s"].items()],
        "",
    ]
    return "\n".join(lines)


# The paper's qualitative claims, in our words (its Figs. 6-8 and the control experiment).
PAPER_CLAIMS = {
    "coverage": "curious data cover more of the workspace than random data (Fig. 6)",
    "grasping": "curious data touch and grasp objects more often: more non-zero gripper forces (Fig. 7)",
    "l2": "fine-tuning on curious data gives lower prediction error than on the same amount of random data (Fig. 8)",
    "control": "the model fine-tuned on curious data controls better (higher success)",
}


def _verdict(better: bool, tie: bool = False) -> str:
    return "tie" if tie else ("yes" if better else "**no**")


def readme_results(m: dict) -> str:
    """The README's results block for one experiment's metrics.json (nothing typed by hand):
    schema 2 (the four-arm experiment) or the first, two-arm format (no ``schema`` key)."""
    return readme_results_v2(m) if m.get("schema") == SCHEMA else readme_results_v1(m)


def readme_results_v1(m: dict) -> str:
    """The block of a first-format metrics.json (curious vs random on one control set)."""
    pred, imp, expl, ctrl = m["prediction"], m["improvement_pct"], m["exploration"], m["control"]
    c_e, r_e = expl["curious"], expl["random"]
    lines = [
        f"From `{m['command']}` (seeds {m['seeds']}; ± standard error "
        f"{'across seeds' if len(m['seeds']) > 1 else 'over control windows'}; total "
        f"{m['timings_s'].get('total_before_report', float('nan')) / 60:.0f} min).",
        "",
        "| paper's claim | this run (sim, curious vs random) | reproduced |",
        "|---|---|---|",
        f"| {PAPER_CLAIMS['coverage']} | {c_e['cells_visited']:.1f} vs {r_e['cells_visited']:.1f} of "
        f"{c_e['cells_total']} cells per seed | {_verdict(c_e['cells_visited'] > r_e['cells_visited'], c_e['cells_visited'] == r_e['cells_visited'])} |",
        f"| {PAPER_CLAIMS['grasping']} | grasp in {100 * c_e['grasp_fraction']:.1f}% vs {100 * r_e['grasp_fraction']:.1f}% "
        f"of frames; contact in {100 * c_e['contact_fraction']:.1f}% vs {100 * r_e['contact_fraction']:.1f}% | "
        f"{_verdict(c_e['contact_fraction'] > r_e['contact_fraction'], c_e['contact_fraction'] == r_e['contact_fraction'])} |",
    ]
    for n in m["sample_counts"]:
        i = imp[str(n)]
        lines.append(
            f"| {PAPER_CLAIMS['l2'] if n == m['sample_counts'][0] else '(same, N = ' + str(n) + ')'} | N = {n}: L2 "
            f"{pred['curious'][str(n)]['l2']:.5f} vs {pred['random'][str(n)]['l2']:.5f}, improvement "
            f"{i['mean']:+.1f} ± {i['se']:.1f}% | {_verdict(i['mean'] - i['se'] > 0) if i['mean'] > 0 else '**no**'} |"
        )
    c_c, r_c = ctrl["curious"], ctrl["random"]
    lines += [
        f"| {PAPER_CLAIMS['control']} | push-to-goal success {100 * c_c['success_rate']:.0f}% vs {100 * r_c['success_rate']:.0f}% "
        f"(final distance {c_c['mean_final_distance']:.3f} vs {r_c['mean_final_distance']:.3f} m) | "
        f"{_verdict(c_c['success_rate'] > r_c['success_rate'], c_c['success_rate'] == r_c['success_rate'])} |",
        "",
        f"Reference points on the control set: pretrained on domain A only, L2 {pred['pretrained_only']['l2']:.5f}; "
        f"copy-last-frame {pred['copy_last_frame']['l2']:.5f}. (`yes` for L2 needs the improvement to exceed one "
        "standard error.)",
    ]
    return "\n".join(lines)


def readme_results_v2(m: dict) -> str:
    """The block of a schema-2 metrics.json: per held-out set each planning arm's L2 improvement
    over random at the largest N, then control and exploration headline rows, each with its verdict."""
    n = max(m["sample_counts"])
    se = "across seeds" if len(m["seeds"]) > 1 else "one seed: over paired windows / tasks / episodes"
    lines = [
        f"From `{m['command']}` (seeds {m['seeds']}; N = {n} episodes per arm; ± standard error {se}; verdict "
        f'"yes" / "no" only beyond 2 SE; total {m["timings_s"].get("total_before_report", float("nan")) / 60:.0f} min).',
        "",
        "| claim (arm vs random) | " + " | ".join(PLANNING_ARMS) + " |",
        "|---|" + "---|" * len(PLANNING_ARMS),
    ]

    def row(label: str, comparisons: list[dict | None], fmt: str = "{:+.1f}", unit: str = "") -> str:
        cells = []
        for c in comparisons:
            v = "n/a" if c is None else c["verdict"]
            cells.append("n/a" if v == "n/a" else f"{_pm(c, fmt, unit)} ({f'**{v}**' if v in ('yes', 'no') else v})")
        return f"| {label} | " + " | ".join(cells) + " |"

    for heldout in m["heldout_sets"]:
        imp = m["prediction"][heldout]["improvement_pct"]
        for metric in PREDICTION_METRICS:
            lines.append(
                row(
                    f"{METRIC_LABELS[metric]} lower on held-out `{heldout}`",
                    [imp[arm][str(n)][metric] for arm in PLANNING_ARMS],
                    unit="%",
                )
            )
    ctrl = m["control"]["vs_random"]
    lines.append(row("push-to-goal success higher (pp)", [ctrl[arm]["success_pp"] for arm in PLANNING_ARMS]))
    lines.append(
        row("push-to-goal final distance lower", [ctrl[arm]["final_distance_pct"] for arm in PLANNING_ARMS], unit="%")
    )
    e = m["exploration"]["vs_random"]
    for key in ("visit_entropy", "contact_fraction", "object_displacement"):
        label, scale, fmt = EXPLORATION_METRICS[key]
        scaled = [
            None
            if e[arm][key]["mean"] is None
            else {
                **e[arm][key],
                "mean": scale * e[arm][key]["mean"],
                "se": None if e[arm][key]["se"] is None else scale * e[arm][key]["se"],
            }
            for arm in PLANNING_ARMS
        ]
        lines.append(row(f"{label} higher", scaled, fmt.replace("{:", "{:+")))
    da = m.get("domain_a")
    lines += [
        "",
        "Pretrained model / copy-last-frame L2 on held-out domain-A clips: "
        + ("n/a" if da is None else _fmt(da["model_over_copy_last"], "{:.3f}"))
        + ".",
    ]
    return "\n".join(lines)


README_START = "<!-- results:start (written by `python tools/write_results.py transfer`) -->"
README_END = "<!-- results:end -->"


def update_readme(readme: Path, metrics_path: Path) -> None:
    """Replace the README's results block with the rendering of ``metrics_path``."""
    replace_block(readme, README_START, README_END, readme_results(load_json(metrics_path)))
