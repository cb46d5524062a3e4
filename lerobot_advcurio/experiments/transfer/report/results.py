"""metrics.json, figures/ and report.md of a four-arm run, from plain data (what the report stage
hands over) and the files under the output folder."""

from __future__ import annotations

import shlex
from pathlib import Path

from lerobot_advcurio.experiments.results_io import write_json
from lerobot_advcurio.experiments.transfer import figures
from lerobot_advcurio.experiments.transfer.layout import ARMS, HELDOUT_SETS
from lerobot_advcurio.experiments.transfer.presets import reproducibility_flags
from lerobot_advcurio.experiments.transfer.report.markdown import render_markdown
from lerobot_advcurio.experiments.transfer.report.sections import (
    budget_mismatches,
    budgets_equal,
    compute_section,
    control_section,
    domain_a_section,
    exploration_section,
    oracle_section,
    prediction_section,
    recorded_budgets,
)
from lerobot_advcurio.experiments.transfer.report.stats import SCHEMA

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
    args += reproducibility_flags(cfg)
    return " ".join(shlex.quote(a) for a in args)


def build_metrics(
    out: Path,
    *,
    preset: str,
    settings: dict,
    seeds,
    sample_counts,
    arms=ARMS,
    columns: dict,
    budgets: dict,
    timings: dict,
    command: str,
) -> tuple[dict, dict, dict]:
    """metrics.json's content from the files under ``out`` and the arms' dataset ``columns``;
    also the pooled visits and the forces per arm (for the figures)."""
    seeds, ns, arms = list(seeds), list(sample_counts), list(arms)
    exploration, visits, forces = exploration_section({arm: columns[arm] for arm in arms})
    metrics = {
        "schema": SCHEMA,
        "preset": preset,
        "seeds": seeds,
        "sample_counts": ns,
        "arms": arms,
        "heldout_sets": list(HELDOUT_SETS),
        "se_over": "seeds" if len(seeds) > 1 else "one seed: paired per window / task / episode",
        "prediction": prediction_section(out, seeds, ns, arms),
        "exploration": exploration,
        "control": control_section(out, seeds, max(ns), arms),
        "oracle": oracle_section(out, seeds),
        "compute": compute_section(out, seeds, arms),
        "domain_a": domain_a_section(out),
        "budgets": budgets,
        # what each fine-tune's own train_config.json recorded, compared across the arms
        "budget_mismatches": budget_mismatches(recorded_budgets(out, seeds, ns, arms)),
        "budgets_equal": budgets_equal(recorded_budgets(out, seeds, ns, arms)),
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
    arms=ARMS,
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
        arms=arms,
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
            for arm in m["arms"][1:]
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
        figures.prediction_panel(
            rows, out / name, title=f"held-out set `{heldout}`: one window (the tables average every window)"
        )
        m["figures"]["predictions"][heldout] = name
    write_json(out / "metrics.json", m)
    (out / "report.md").write_text(render_markdown(m))
    return {"report": str(out / "report.md"), "metrics": str(out / "metrics.json")}
