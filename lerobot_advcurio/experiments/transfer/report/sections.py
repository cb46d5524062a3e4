"""metrics.json's sections, each read from the files the stages wrote (paths of ``transfer.layout``):
prediction, exploration, control, oracle, compute, domain A, and the fine-tune budgets each arm's
training config recorded."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from lerobot_advcurio.experiments.results_io import mean_se
from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.exploration import (
    NONZERO_FORCE_N,
    exploration_stats,
    object_displacement,
    wall_stats,
)
from lerobot_advcurio.experiments.transfer.layout import ARMS, HELDOUT_SETS
from lerobot_advcurio.experiments.transfer.report.stats import (
    EXPLORATION_METRICS,
    NO_CLAIM,
    PER_EPISODE,
    PREDICTION_METRICS,
    _compare,
    _load_optional,
    _mean_all,
    _model_summary,
    _num,
    _reference,
    _se_of_mean,
    improvement,
    load_json,
    verdict,
)


def prediction_section(out: Path, seeds, sample_counts, arms=ARMS) -> dict:
    """Per held-out set: the pretrained model, copy-last-frame, each arm per N, and each planning
    arm's improvements over random (``improvement_pct[arm][N][metric]``)."""
    arms = list(arms)
    baseline, planning = arms[0], arms[1:]
    section = {}
    for heldout in HELDOUT_SETS:
        pre = load_json(layout.pretrained_eval(out, heldout))
        evals = {
            (s, arm, n): load_json(layout.arm_eval(out, s, heldout, arm, n))
            for s in seeds
            for arm in arms
            for n in sample_counts
        }
        runs = {(arm, n): [evals[(s, arm, n)] for s in seeds] for arm in arms for n in sample_counts}
        section[heldout] = {
            "windows": pre["windows"],
            "object_windows": pre.get("object_windows"),
            "contact_windows": pre.get("contact_windows"),
            "pretrained_only": _reference(pre, "model"),
            "copy_last_frame": _reference(pre, "copy"),
            "arms": {arm: {str(n): _model_summary(runs[(arm, n)]) for n in sample_counts} for arm in arms},
            "improvement_pct": {
                arm: {
                    str(n): {m: improvement(runs[(baseline, n)], runs[(arm, n)], m) for m in PREDICTION_METRICS}
                    for n in sample_counts
                }
                for arm in planning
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
    arms = list(columns)  # the baseline first
    baseline, planning = arms[0], arms[1:]
    seeds = sorted(next(iter(columns.values())))
    stats = {arm: {s: exploration_stats(columns[arm][s]) for s in seeds} for arm in arms}
    section: dict = {"arms": {}, "vs_random": {}}
    visits, forces = {}, {}
    for arm in arms:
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
    for arm in planning:
        section["vs_random"][arm] = {}
        for key in EXPLORATION_METRICS:
            per_seed = [
                None
                if _num(stats[arm][s].get(key)) is None or _num(stats[baseline][s].get(key)) is None
                else stats[arm][s][key] - stats[baseline][s][key]
                for s in seeds
            ]
            diffs = None
            if len(seeds) == 1 and key in PER_EPISODE:
                a, b = _per_episode(columns[arm][seeds[0]], key), _per_episode(columns[baseline][seeds[0]], key)
                if a is not None and b is not None and len(a) == len(b):
                    diffs = [x - y for x, y in zip(a, b, strict=True)]
            c = _compare(per_seed, diffs, 1.0, "episodes")
            if key in NO_CLAIM:
                c["verdict"] = {"yes": "higher", "no": "lower"}.get(c["verdict"], c["verdict"])
            section["vs_random"][arm][key] = c
    section["object_displacement_recorded"] = all(
        columns[arm][s].get("object_positions") is not None for arm in arms for s in seeds
    )
    return section, visits, forces


# ---------------------------------------------------------------------------------------------
# control, oracle, compute, domain A


def _tasks_by_key(run: dict) -> dict:
    return {(t.get("seed"), t.get("object_index")): t for t in run.get("tasks") or []}


def control_section(out: Path, seeds, n: int, arms=ARMS) -> dict:
    """Push-to-goal with each arm's model fine-tuned on N episodes, and each planning arm's
    success (percentage points) and final-distance improvement (%) over random, paired per seed
    (with one seed: per task, matched by task seed and object)."""
    arms = list(arms)
    baseline, planning = arms[0], arms[1:]
    runs = {arm: [load_json(layout.control_file(out, s, arm, n)) for s in seeds] for arm in arms}
    section: dict = {"n": n, "arms": {}, "vs_random": {}, "calibration": None}
    for arm in arms:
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
    for arm in planning:
        base, mine = runs[baseline], runs[arm]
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
        success = [100.0 * (a["success_rate"] - b["success_rate"]) for a, b in zip(runs[baseline], pre, strict=True)]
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


def compute_section(out: Path, seeds, arms=ARMS) -> dict:
    """Per arm, means over seeds of its compute file (None where missing), the planning seconds per
    replan, and disagreement's FLOPs and planning time per replan relative to curiosity's."""
    arms = list(arms)
    section: dict = {"arms": {}}
    for arm in arms:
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


def recorded_budgets(out: Path, seeds, sample_counts, arms=ARMS) -> dict:
    """``{"seed<s>_n<n>": {arm: recorded_budget}}`` for every fine-tune of the experiment."""
    arms = list(arms)
    return {
        f"seed{s}_n{n}": {arm: recorded_budget(layout.finetune_checkpoint(out, s, arm, n)) for arm in arms}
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
