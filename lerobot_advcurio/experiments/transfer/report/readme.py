"""The results block a metrics.json renders into a page (README.md or docs/results.md)."""

from __future__ import annotations

from pathlib import Path

from lerobot_advcurio.experiments.results_io import replace_block
from lerobot_advcurio.experiments.transfer.report.markdown import _fmt, _pm
from lerobot_advcurio.experiments.transfer.report.stats import (
    EXPLORATION_METRICS,
    METRIC_LABELS,
    PREDICTION_METRICS,
    SCHEMA,
    load_json,
)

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
    arms = m["arms"]
    planning = arms[1:]
    n = max(m["sample_counts"])
    se = "across seeds" if len(m["seeds"]) > 1 else "one seed: over paired windows / tasks / episodes"
    lines = [
        f"From `{m['command']}` (seeds {m['seeds']}; N = {n} episodes per arm; ± standard error {se}; verdict "
        f'"yes" / "no" only beyond 2 SE; total {m["timings_s"].get("total_before_report", float("nan")) / 60:.0f} min).',
        "",
        "| claim (arm vs random) | " + " | ".join(planning) + " |",
        "|---|" + "---|" * len(planning),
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
                    [imp[arm][str(n)][metric] for arm in planning],
                    unit="%",
                )
            )
    ctrl = m["control"]["vs_random"]
    lines.append(row("push-to-goal success higher (pp)", [ctrl[arm]["success_pp"] for arm in planning]))
    lines.append(
        row("push-to-goal final distance lower", [ctrl[arm]["final_distance_pct"] for arm in planning], unit="%")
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
            for arm in planning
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
