"""The state sweep's block of ``docs/results.md``, rendered from its metrics.json alone (nothing typed
by hand): ``python tools/write_results.py state`` writes it."""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_advcurio.experiments.results_io import replace_block
from lerobot_advcurio.experiments.state.report import LARGE_K, SMALL_K, _fmt, _rho_cell, claim_table

README_START = "<!-- state-results:start (written by `python tools/write_results.py state`) -->"
README_END = "<!-- state-results:end -->"


def readme_block(m: dict) -> str:
    """The block of ``docs/results.md`` for a state sweep's metrics.json (nothing typed by hand; its
    link is relative to ``docs/``)."""
    ks = [str(k) for k in m["ensemble_sizes"]]
    lines = [
        f"From `advcurio-state-experiment --preset={m['preset']}` ({m['runs']} runs, seeds {m['seeds']}, "
        f"{m['runs_total_seconds'] / 3600:.1f} h of runs, {m['sweep_seconds'] / 60:.0f} min of sweep on 2 CPU cores; "
        f"mean ± standard error across seeds; verdicts yes / no only beyond 2 SE; "
        f"full report with compute tables: [report.md](results/state_{m['preset']}/report.md)).",
        "",
        "| env / metric | method | " + " | ".join(f"K={k}" for k in ks) + " |",
        "|---|---|" + "---|" * len(ks),
    ]
    for env, table_set in m["scores"].items():
        for metric, table in table_set.items():
            for method, row in table.items():
                lines.append(f"| {env} {metric} | {method} | " + " | ".join(_fmt(row[k]) for k in ks) + " |")
    lines += [
        "",
        f"The paper's claim, adversarial curiosity ahead of MAX at small K (K ≤ {SMALL_K}) and MAX ahead at "
        f"K ≥ {LARGE_K}; cells are adversarial − MAX:",
        "",
        *claim_table(m["claim"], ks, digits=1),
    ]
    checks = m.get("utility_check", {})
    if checks:
        lines += [
            "",
            "Does the utility track the model's true error? Spearman rho on held-out real transitions "
            "(mean over each run's checks; mean ± SE over seeds) and D's AUC at the last check:",
            "",
            "| env | method | "
            + " | ".join(f"rho K={k}" for k in ks)
            + " | "
            + " | ".join(f"D AUC K={k}" for k in ks)
            + " |",
            "|---|---|" + "---|" * (2 * len(ks)),
        ]
        for env, table in checks.items():
            for method in ("adversarial", "max", "tvax"):
                row = table.get(method)
                if row is None:
                    continue
                cells = [_rho_cell(row[k], "rho") if k in row else "-" for k in ks]
                cells += [_fmt(row[k]["d_auc_last"], 2) if k in row else "-" for k in ks]
                lines.append(f"| {env} | {method} | " + " | ".join(cells) + " |")
    wall = {
        method: {k: sum(m["compute"][env][method][k]["wall_s"] for env in m["compute"]) for k in ks}
        for method in m["methods"]
    }
    lines += [
        "",
        "Exploration wall-clock per run (s, both envs summed, this machine):",
        "",
        "| method | " + " | ".join(f"K={k}" for k in ks) + " |",
        "|---|" + "---|" * len(ks),
    ]
    lines += [f"| {method} | " + " | ".join(f"{wall[method][k]:.0f}" for k in ks) + " |" for method in m["methods"]]
    return "\n".join(lines)


def update_readme(readme: Path, metrics_path: Path) -> None:
    """Replace the state-sweep block of ``readme`` (``docs/results.md``) with the rendering of ``metrics_path``."""
    replace_block(readme, README_START, README_END, readme_block(json.loads(Path(metrics_path).read_text())))
