"""The curiosity checks' summary and its block in docs/results.md (``docs/results/curiosity_small/run.sh`` makes the inputs).

``python tools/write_results.py curiosity-summary OUT METRICS_JSON`` reads a run's folder and
writes its metrics.json; ``python tools/write_results.py curiosity-checks docs/results.md
METRICS_JSON`` rewrites the block there from it (a test checks the two agree).
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
from pathlib import Path

from lerobot_advcurio.experiments.results_io import replace_block

README_START = "<!-- curiosity-checks:start (written by `python tools/write_results.py curiosity-checks`) -->"
README_END = "<!-- curiosity-checks:end -->"
VARIANTS = ("none", "smooth", "noise", "both")
RHO_GOAL = 0.3


def _cpu() -> str:
    out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    return next(
        (line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")),
        platform.processor(),
    )


def _oracle(path: Path) -> dict:
    o = json.loads(path.read_text())
    summary = {k: v for k, v in o.items() if k != "records"}
    summary["per_replan"] = [
        {k: r[k] for k in ("seed", "rho", "plan_l2", "random_l2", "tie_rate", "sigmoid_tie_rate")} for r in o["records"]
    ]
    return summary


def _paired(a: list[dict], b: list[dict]) -> dict:
    """Mean and SE of b's rho minus a's over the replans both have (same seeds)."""
    by_seed = {r["seed"]: r["rho"] for r in a}
    d = [
        r["rho"] - by_seed[r["seed"]]
        for r in b
        if r["seed"] in by_seed and math.isfinite(r["rho"]) and math.isfinite(by_seed[r["seed"]])
    ]
    if len(d) < 2:
        return {"mean": float("nan"), "se": float("nan"), "n": len(d)}
    mean = sum(d) / len(d)
    se = math.sqrt(sum((x - mean) ** 2 for x in d) / (len(d) - 1) / len(d))
    return {"mean": mean, "se": se, "n": len(d)}


def describe_setting(out: Path) -> str:
    """The run's setting, read from what it recorded: the pretraining's ``train_config.json`` (steps,
    batch, the planner budget it saved) and its dataset's episode count."""
    path = Path(out) / "pretrain" / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    if not path.is_file():
        return "setting not recorded (no pretraining train_config.json)"
    c = json.loads(path.read_text())
    policy, dataset = c.get("policy") or {}, c.get("dataset") or {}
    episodes = "?"
    info = Path(str(dataset.get("root", ""))) / "meta" / "info.json"
    if not info.is_absolute():
        info = Path.cwd() / info
    if info.is_file():
        episodes = json.loads(info.read_text()).get("total_episodes", "?")
    return (
        f"{episodes} random domain-A episodes, {c.get('steps')} pretraining steps of batch {c.get('batch_size')}; "
        f"CEM {policy.get('cem_samples')} samples x {policy.get('cem_iterations')} iterations"
    )


def summarise(out: Path) -> dict:
    from lerobot_advcurio.experiments.transfer.exploration import dataset_columns, wall_stats

    walls = {}
    for arm, name in (("curious", "b_curious"), ("random", "b_random"), ("curious_online", "b_curious_online")):
        if (out / name / "meta" / "info.json").is_file():
            cols = dataset_columns(f"local/{name}", out / name)
            walls[arm] = wall_stats(cols["state"], cols["action"], cols["applied_action"])
    ev = json.loads((out / "eval_b_control.json").read_text())
    keys = ("d_auc", "d_real_logit", "d_fake_logit", "windows", "l2", "copy_last_frame_l2")
    m = {
        "setting": describe_setting(out),
        "machine": {"cpu": _cpu(), "cores": os.cpu_count()},
        "d_health_b_control": {k: ev[k] for k in keys},
        "oracle": _oracle(out / "oracle.json"),
        "walls": walls,
    }
    choice = out / "dreg_choice.json"
    if choice.is_file():
        m["d_regularisation"] = json.loads(choice.read_text())
        for row in m["d_regularisation"]["variants"].values():
            row.pop("per_replan", None)
    if (out / "oracle_b_refit.json").is_file():
        start, refit = _oracle(out / "oracle_b_start.json"), _oracle(out / "oracle_b_refit.json")
        after = json.loads((out / "eval_b_control_refit.json").read_text())
        before = json.loads((out / "eval_b_control_start.json").read_text())
        m["online_refit"] = {
            "schedule": "8 curious domain-B episodes, M and D refitted every 2 episodes for 50 steps of batch 8",
            "start_model": m.get("d_regularisation", {}).get("choice", "none"),
            "oracle_start": start,
            "oracle_refit": refit,
            "rho_refit_minus_start": _paired(start["per_replan"], refit["per_replan"]),
            "d_health_b_control_start": {k: before[k] for k in keys},
            "d_health_b_control_refit": {k: after[k] for k in keys},
        }
    return m


def _ci(r: dict, digits: int = 3) -> str:
    return f"{r['mean']:.{digits}f} (95% CI {r['ci95'][0]:.{digits}f} .. {r['ci95'][1]:.{digits}f}, {r['n']} replans)"


def _goal(r: dict) -> str:
    return "met" if r["mean"] >= RHO_GOAL and r["ci95"][0] > 0 else "not met"


def _sign(d: dict) -> str:
    if not math.isfinite(d["se"]):
        return "inconclusive"
    return "higher" if d["mean"] > 2 * d["se"] else "lower" if d["mean"] < -2 * d["se"] else "inconclusive"


def readme_block(m: dict) -> str:
    d, o, w = m["d_health_b_control"], m["oracle"], m["walls"]
    gap = o["plan_minus_random_l2"]
    lines = [
        f"Pretrained `small` model ({m['setting']}); domain-B held-out data; machine: {m['machine']['cpu']}, "
        f"{m['machine']['cores']} cores. Rule: a difference counts only beyond 2 standard errors.",
        "",
        "| measured | value |",
        "|---|---|",
        f"| D's ROC-AUC, real vs predicted clips ({d['windows']} windows of the control set) | {d['d_auc']:.3f} "
        f"(mean logit real {d['d_real_logit']:.2f}, predicted {d['d_fake_logit']:.2f}) |",
        f"| tied scores among a replan's candidates: D's fp32 logit / its sigmoid realism | "
        f"{100 * o['tie_rate']['mean']:.1f}% / {100 * o['sigmoid_tie_rate']['mean']:.1f}% |",
        f"| commanded x, y, z motion lost to the walls: curious / random ({w['curious']['frames']} frames each) | "
        f"{100 * w['curious']['lost_motion']:.1f}% / {100 * w['random']['lost_motion']:.1f}% |",
        f"| frames within 2 cm of a side wall: curious / random | {100 * w['curious']['near_wall']:.1f}% / "
        f"{100 * w['random']['near_wall']:.1f}% |",
        f"| oracle: Spearman ρ(D's unrealism, M's true L2), {o['candidates']} executed candidates per replan | "
        f"{_ci(o['rho'])}; goal ρ ≥ {RHO_GOAL} with CI above 0: {_goal(o['rho'])} |",
        f"| oracle: true L2 of the chosen plan − a random candidate's | {gap['mean']:+.5f} ± {gap['se']:.5f} SE "
        f"({_sign(gap)}) |",
    ]
    if "online_refit" in m:
        r = m["online_refit"]
        diff = r["rho_refit_minus_start"]
        wr = w.get("curious_online")
        lines += [
            f"| online refit ({r['schedule']}), from the `{r['start_model']}` model: oracle ρ before → after | "
            f"{_ci(r['oracle_start']['rho'])} → {_ci(r['oracle_refit']['rho'])}; paired difference "
            f"{diff['mean']:+.3f} ± {diff['se']:.3f} SE ({_sign(diff)}) |",
            f"| D's ROC-AUC on the control set, before → after the refit | "
            f"{r['d_health_b_control_start']['d_auc']:.3f} → {r['d_health_b_control_refit']['d_auc']:.3f} |",
            f"| M's L2 on the control set, before → after the refit (copy-last-frame) | "
            f"{r['d_health_b_control_start']['l2']:.5f} → {r['d_health_b_control_refit']['l2']:.5f} "
            f"({d['copy_last_frame_l2']:.5f}) |",
        ]
        if wr:
            lines.append(
                f"| curious episodes with online refit: motion lost to the walls / frames near a wall | "
                f"{100 * wr['lost_motion']:.1f}% / {100 * wr['near_wall']:.1f}% |"
            )
    if "d_regularisation" in m:
        reg = m["d_regularisation"]
        lines += [
            "",
            "D's regularisation, chosen on domain A only (held-out domain-A episodes and oracle contexts; "
            "200 more pretraining steps per variant):",
            "",
            "| variant | oracle ρ (domain A) | D's ROC-AUC (domain A) |",
            "|---|---|---|",
        ]
        labels = {"none": "none", "smooth": "label smoothing 0.1", "noise": "instance noise 0.05", "both": "both"}
        for name in VARIANTS:
            row = reg["variants"][name]
            lines.append(f"| {labels[name]} | {_ci(row['rho'])} | {row['d_auc']:.3f} |")
        lines += ["", f"Chosen: `{reg['choice']}` ({reg['reason']})."]
    return "\n".join(lines)


def update_readme(readme: Path, metrics_path: Path) -> None:
    replace_block(readme, README_START, README_END, readme_block(json.loads(metrics_path.read_text())))
