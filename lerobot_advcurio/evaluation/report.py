"""The experiment's results: ``metrics.json``, the figures and ``report.md``, from the stage outputs.

Nothing here is typed in by hand: every number comes from the files the stages wrote.

Standard errors: across seeds when there are two or more; with one seed, over the control-set
windows (for the improvement: of the paired per-window L2 differences, relative to random's L2).
"""

from __future__ import annotations

import json
import math
import shlex
from pathlib import Path

import numpy as np

from . import figures
from ..results_io import mean_se, replace_block, write_json
from .experiment import ARMS
from .exploration import dataset_columns, exploration_stats
from .prediction import psnr_from_mse


def _load(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def _window_se(values: list[float]) -> float:
    v = np.asarray(values, dtype=float)
    return float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else 0.0


def prediction_metrics(exp) -> tuple[dict, dict]:
    """``prediction`` and ``improvement_pct`` sections of metrics.json."""
    p = exp.p
    evals = {
        (seed, arm, n): _load(exp.out / f"seed_{seed}" / "eval" / f"{arm}_n{n}.json")
        for seed in p.seeds for arm in ARMS for n in p.sample_counts
    }
    prediction: dict = {arm: {} for arm in ARMS}
    improvement: dict = {}
    for n in p.sample_counts:
        for arm in ARMS:
            runs = [evals[(s, arm, n)] for s in p.seeds]
            l2, se = mean_se([r["l2"] for r in runs])
            if len(runs) == 1:
                se = _window_se(runs[0]["window_l2"])
            prediction[arm][str(n)] = {
                "l2": l2, "l2_se": se,
                "l2_at_h": mean_se([r["l2_at_h"] for r in runs])[0],
                "psnr": mean_se([psnr_from_mse(r["per_step"]["model_l2"]) for r in runs])[0],
                "ssim": mean_se([r["ssim"] for r in runs])[0],
                "per_seed_l2": [r["l2"] for r in runs],
            }
        per_seed = [100.0 * (evals[(s, "random", n)]["l2"] - evals[(s, "curious", n)]["l2"]) / evals[(s, "random", n)]["l2"]
                    for s in p.seeds]
        mean, se = mean_se(per_seed)
        if len(p.seeds) == 1:
            s = p.seeds[0]
            diff = np.asarray(evals[(s, "random", n)]["window_l2"]) - np.asarray(evals[(s, "curious", n)]["window_l2"])
            se = 100.0 * _window_se(diff.tolist()) / evals[(s, "random", n)]["l2"]
        improvement[str(n)] = {"mean": mean, "se": se, "per_seed": per_seed}
    pre = _load(exp.out / "eval" / "pretrained_only.json")
    prediction["pretrained_only"] = {"l2": pre["l2"], "l2_se": _window_se(pre["window_l2"]), "l2_at_h": pre["l2_at_h"],
                                     "psnr": psnr_from_mse(pre["per_step"]["model_l2"]), "ssim": pre["ssim"]}
    prediction["copy_last_frame"] = {"l2": pre["copy_last_frame_l2"], "l2_at_h": pre["copy_last_frame_l2_at_h"],
                                     "psnr": psnr_from_mse(pre["per_step"]["copy_l2"]), "ssim": pre["copy_last_frame_ssim"]}
    return prediction, improvement


def exploration_metrics(exp) -> tuple[dict, dict, dict]:
    """``exploration`` section, pooled visit counts and the non-zero forces per arm."""
    p = exp.p
    out, visits, forces = {}, {}, {}
    for arm in ARMS:
        per_seed, v_sum, f_all = [], None, []
        for seed in p.seeds:
            cols = dataset_columns(*exp.dataset(f"b_{arm}", seed))
            stats = exploration_stats(cols)
            per_seed.append(stats)
            v = np.asarray(stats["visits"])
            v_sum = v if v_sum is None else v_sum + v
            f_all.append(cols["gripper_force"])
        forces[arm] = np.concatenate(f_all)
        nonzero = forces[arm][forces[arm] > 1e-3]
        visits[arm] = v_sum
        out[arm] = {
            "cells_visited": float(np.mean([s["cells_visited"] for s in per_seed])),
            "cells_visited_pooled": int((v_sum > 0).sum()),
            "cells_total": per_seed[0]["cells_total"],
            "grasp_fraction": float(np.mean([s["grasp_fraction"] for s in per_seed])),
            "contact_fraction": float(np.mean([s["contact_fraction"] for s in per_seed])),
            "mean_nonzero_force": float(nonzero.mean()) if len(nonzero) else 0.0,
        }
    return out, visits, forces


def control_metrics(exp) -> dict:
    p = exp.p
    n = max(p.sample_counts)
    out = {}
    for arm in ARMS:
        runs = [_load(exp.out / f"seed_{s}" / "control" / f"{arm}_n{n}.json") for s in p.seeds]
        rates = [r["success_rate"] for r in runs]
        out[arm] = {
            "success_rate": float(np.mean(rates)),
            "success_rate_se": mean_se(rates)[1],
            "mean_final_distance": float(np.mean([r["mean_final_distance"] for r in runs])),
            "mean_initial_distance": float(np.mean([r["mean_initial_distance"] for r in runs])),
            "tasks_per_seed": p.control_tasks,
            "model": f"fine-tuned on N={n}",
        }
    return out


def reproduce_command(cfg) -> str:
    args = ["advcurio-experiment", f"--preset={cfg.preset}", f"--output_dir={cfg.output_dir}"]
    if cfg.seeds is not None:
        args.append(f"--seeds=[{','.join(map(str, cfg.seeds))}]")
    if cfg.sample_counts is not None:
        args.append(f"--sample_counts=[{','.join(map(str, cfg.sample_counts))}]")
    for name in ("pretrain_steps", "finetune_steps", "domain_a_repo_id", "domain_a_root"):
        if getattr(cfg, name) is not None:
            args.append(f"--{name}={getattr(cfg, name)}")
    if cfg.device != "cpu":
        args.append(f"--device={cfg.device}")
    return " ".join(shlex.quote(a) for a in args)


def write_report(exp, budgets: dict, wall_s: float) -> dict:
    """Write metrics.json, figures/ and report.md; returns a short summary for the stage marker."""
    from .prediction import example_predictions, load_policy

    p, out = exp.p, exp.out
    prediction, improvement = prediction_metrics(exp)
    exploration, visits, forces = exploration_metrics(exp)
    control = control_metrics(exp)
    timings = {**exp.timings, "total_before_report": wall_s}
    metrics = {
        "preset": exp.cfg.preset,
        "seeds": list(p.seeds),
        "sample_counts": list(p.sample_counts),
        "prediction": prediction,
        "improvement_pct": improvement,
        "exploration": exploration,
        "control": control,
        "timings_s": timings,
        "budgets": budgets,
        "settings": exp.settings,
        "command": reproduce_command(exp.cfg),
    }
    fig_dir = out / "figures"
    figures.coverage_heatmaps(visits, fig_dir / "coverage_heatmaps.png")
    figures.gripper_force_hist(forces, fig_dir / "gripper_force_hist.png")
    ns = list(p.sample_counts)
    figures.l2_improvement(ns, [improvement[str(n)]["mean"] for n in ns], [improvement[str(n)]["se"] for n in ns],
                           fig_dir / "l2_improvement.png")
    seed, n = p.seeds[0], max(ns)
    models = {"pretrained": exp.pretrained(), f"curious N={n}": exp.finetuned(seed, "curious", n),
              f"random N={n}": exp.finetuned(seed, "random", n)}
    loaded = {}
    for name, path in models.items():
        policy, pre, _ = load_policy(path, device=exp.cfg.device)
        loaded[name] = (policy, pre)
    rows = example_predictions(loaded, *exp.dataset("b_control"), which=0)
    figures.prediction_grid(rows, fig_dir / "predictions.png")

    write_json(out / "metrics.json", metrics)
    (out / "report.md").write_text(render_markdown(metrics, p, wall_s))
    return {"report": str(out / "report.md"), "metrics": str(out / "metrics.json")}


def _pm(mean: float, se: float, fmt: str = "{:.5f}") -> str:
    return f"{fmt.format(mean)} ± {fmt.replace('+', '').format(se)}"


def render_markdown(m: dict, p, wall_s: float) -> str:
    pred, imp, expl, ctrl = m["prediction"], m["improvement_pct"], m["exploration"], m["control"]
    se_note = ("standard error across seeds" if len(m["seeds"]) > 1
               else "one seed: standard error over the control-set windows")
    lines = [
        f"# Adversarial curiosity, domain transfer A → B (preset `{m['preset']}`)",
        "",
        f"Reproduce: `{m['command']}`",
        "",
        f"Seeds {m['seeds']}; per seed and arm {p.n_max} domain-B episodes of {p.episode_length} steps "
        f"(both arms from the same episode seeds); fine-tuning {p.finetune_steps} steps, batch "
        f"{p.finetune_batch_size}, on the first N episodes; evaluation on {p.control_episodes} random "
        f"control episodes from disjoint seeds. Model preset `{p.model_preset}`, pretrained "
        f"{p.pretrain_steps} steps (batch {p.pretrain_batch_size}) on {p.domain_a_episodes} domain-A episodes. "
        f"CEM {p.cem_samples} samples × {p.cem_iterations} iterations, {p.cem_elites} elites, replanning "
        f"every {p.replan_interval} steps{' (bf16 autocast)' if p.cem_bf16 else ''}. Total wall time "
        f"{wall_s / 60:.1f} min.",
        "",
        "## Prediction error on the domain-B control set",
        "",
        f"L2 = mean squared error per pixel over the predicted horizon (frames in [0, 1]); ± {se_note}. "
        "Improvement = (L2 random − L2 curious) / L2 random.",
        "",
        "| N | L2 curious | L2 random | improvement (%) | PSNR curious / random | SSIM curious / random |",
        "|---|---|---|---|---|---|",
    ]
    for n in m["sample_counts"]:
        c, r, i = pred["curious"][str(n)], pred["random"][str(n)], imp[str(n)]
        lines.append(
            f"| {n} | {_pm(c['l2'], c['l2_se'])} | {_pm(r['l2'], r['l2_se'])} | {_pm(i['mean'], i['se'], '{:+.1f}')} | "
            f"{c['psnr']:.2f} / {r['psnr']:.2f} | {c['ssim']:.3f} / {r['ssim']:.3f} |"
        )
    lines += [
        f"| pretrained only | {pred['pretrained_only']['l2']:.5f} | | | {pred['pretrained_only']['psnr']:.2f} | "
        f"{pred['pretrained_only']['ssim']:.3f} |",
        f"| copy last frame | {pred['copy_last_frame']['l2']:.5f} | | | {pred['copy_last_frame']['psnr']:.2f} | "
        f"{pred['copy_last_frame']['ssim']:.3f} |",
        "",
        "![L2 improvement](figures/l2_improvement.png)",
        "",
        "![predictions](figures/predictions.png)",
        "",
        "## Exploration (domain-B data of each arm)",
        "",
        "| | curious | random |",
        "|---|---|---|",
        f"| workspace cells visited (of {expl['curious']['cells_total']}, mean per seed) | "
        f"{expl['curious']['cells_visited']:.1f} | {expl['random']['cells_visited']:.1f} |",
        f"| cells visited, all seeds pooled | {expl['curious']['cells_visited_pooled']} | {expl['random']['cells_visited_pooled']} |",
        f"| frames with a grasp | {100 * expl['curious']['grasp_fraction']:.1f}% | {100 * expl['random']['grasp_fraction']:.1f}% |",
        f"| frames with gripper contact | {100 * expl['curious']['contact_fraction']:.1f}% | "
        f"{100 * expl['random']['contact_fraction']:.1f}% |",
        f"| mean non-zero gripper force (N) | {expl['curious']['mean_nonzero_force']:.2f} | "
        f"{expl['random']['mean_nonzero_force']:.2f} |",
        "",
        "![coverage](figures/coverage_heatmaps.png)",
        "",
        "![gripper forces](figures/gripper_force_hist.png)",
        "",
        "## Control: push an object to a goal image (CEM, `goal_distance` objective)",
        "",
        "| model | success rate | mean final distance (m) | mean initial distance (m) |",
        "|---|---|---|---|",
    ]
    for arm in ARMS:
        c = ctrl[arm]
        lines.append(f"| {arm}, {c['model']} | {100 * c['success_rate']:.0f}% ± {100 * c['success_rate_se']:.0f} | "
                     f"{c['mean_final_distance']:.3f} | {c['mean_initial_distance']:.3f} |")
    lines += [
        "",
        f"{p.control_tasks} tasks per seed, {p.control_steps} steps each; success = object centre within 3 cm of the goal.",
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
    """The README's results block for one experiment's metrics.json (nothing typed by hand)."""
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


README_START = "<!-- results:start (written by `python -m lerobot_advcurio.evaluation.report`) -->"
README_END = "<!-- results:end -->"


def update_readme(readme: Path, metrics_path: Path) -> None:
    """Replace the README's results block with the rendering of ``metrics_path``."""
    replace_block(readme, README_START, README_END, readme_results(_load(metrics_path)))


if __name__ == "__main__":  # python -m lerobot_advcurio.evaluation.report README.md docs/results/small/metrics.json
    import sys

    update_readme(Path(sys.argv[1]), Path(sys.argv[2]))
