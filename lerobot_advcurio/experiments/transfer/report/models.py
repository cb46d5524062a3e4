"""The model-level run's analysis: every pretrained model a unit, read only from the unit files.

Plain data in (one ``models-unit-1`` record per pretrained model: its per-seed endpoints, oracle and
provenance), files out: ``metrics.json`` (schema ``models-1``) and ``report.md``.

- Per model: the mean over its fine-tune seeds of the decisive design's per-seed endpoint (the paired
  % difference of full-frame L2, random N against curious N, averaged over the three held-out sets).
- Primary: the grand mean over models with a two-sided 95 % t interval at m - 1 df, decided by
  :func:`experiments.decision.decide` with the pre-registered margin ("yes" / "no" / "inconclusive").
- Sanity, first: the same at model level for random 2 N against random N (margin 0).
- Variance components (one-way random effects, the model as the group): sigma_within, sigma_between,
  the ICC, and how many models have a positive mean.
- Secondary, one Holm family: the primary on each held-out set alone (three), and across models the
  Spearman correlation of each model's oracle rho (D's unrealism vs M's true error) with its gain.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

from lerobot_advcurio.experiments.decision import decide, holm, t_sf
from lerobot_advcurio.experiments.results_io import replace_block, write_json
from lerobot_advcurio.experiments.transfer.layout import HELDOUT_SETS
from lerobot_advcurio.experiments.transfer.report.decisive import per_seed

SCHEMA = "models-1"
UNIT_SCHEMA = "models-unit-1"


def unit_record(pretrain_seed: int, metrics: dict, provenance: dict) -> dict:
    """One model's unit record from its decisive run's ``metrics.json`` and its provenance."""
    l2 = metrics["l2"]
    oracle = (metrics.get("oracle") or {}).get("rows", {}).get("rho", {})
    endpoint = per_seed(l2, "random_n", "curious_n")
    return {
        "schema": UNIT_SCHEMA,
        "pretrain_seed": pretrain_seed,
        "seeds": metrics["seeds"],
        "endpoint_per_seed": endpoint,
        "sanity_per_seed": per_seed(l2, "random_n", "random_2n"),
        "per_set_per_seed": {h: per_seed(l2, "random_n", "curious_n", (h,)) for h in HELDOUT_SETS},
        "model_mean": statistics.fmean(endpoint) if endpoint else None,
        "oracle_rho": oracle.get("mean"),
        "fingerprint_pretrained_l2": metrics["pretrained_l2"],
        "budget_steps": metrics["budget"]["steps"],
        "unit_metrics": metrics,
        "provenance": provenance,
    }


def variance_components(groups: list[list[float]]) -> dict:
    """One-way random effects on per-seed values grouped by model (ANOVA estimators; unequal group
    sizes use the usual n0): sigma_within, sigma_between (0 where the estimate is negative), ICC."""
    groups = [g for g in groups if len(g) >= 1]
    m = len(groups)
    sizes = [len(g) for g in groups]
    total = sum(sizes)
    if m < 2 or total <= m:
        return {"models": m, "sigma_within": None, "sigma_between": None, "icc": None}
    means = [statistics.fmean(g) for g in groups]
    grand = sum(sum(g) for g in groups) / total
    ssw = sum((x - mu) ** 2 for g, mu in zip(groups, means, strict=True) for x in g)
    ssb = sum(n * (mu - grand) ** 2 for n, mu in zip(sizes, means, strict=True))
    msw, msb = ssw / (total - m), ssb / (m - 1)
    n0 = (total - sum(n * n for n in sizes) / total) / (m - 1)
    var_b = max(0.0, (msb - msw) / n0)
    icc = var_b / (var_b + msw) if var_b + msw > 0 else None
    return {"models": m, "sigma_within": math.sqrt(msw), "sigma_between": math.sqrt(var_b), "icc": icc, "n0": n0}


def _spearman_row(x: list[float], y: list[float]) -> dict:
    """Spearman rho of paired values with a two-sided p from its t approximation (m - 2 df)."""
    from lerobot_advcurio.experiments.transfer.oracle import spearman

    pairs = [(a, b) for a, b in zip(x, y, strict=True) if a is not None and b is not None]
    m = len(pairs)
    if m < 3:
        return {"n": m, "rho": None, "p": None}
    rho = float(spearman([a for a, _ in pairs], [b for _, b in pairs]))
    if abs(rho) >= 1.0:
        return {"n": m, "rho": rho, "p": 0.0}
    t = rho * math.sqrt((m - 2) / (1 - rho * rho))
    return {"n": m, "rho": rho, "p": 2 * t_sf(abs(t), m - 2)}


def budget_check(design: dict, study: dict | None) -> dict | None:
    """Whether the fine-tune budget leaves the N arm short of its best validation error (then a 2N
    gain in the sanity row is not N overfitting), from the budget study the design names."""
    if not study or study.get("best_n_steps") is None:
        return None
    budget = int(design["unit"]["budget_steps"])
    best = int(study["best_n_steps"])
    return {
        "budget_steps": budget,
        "source": design["unit"]["budget_source"],
        "rule": study.get("near_min_rule") or study.get("rule"),
        "best_n_steps": best,
        "best_2n_steps": study.get("best_2n_steps"),
        "n_short_of_its_best": budget <= best,
    }


def machines(units: list[dict]) -> list[dict]:
    """The machine classes the units ran on (CPU model and SIMD flags, torch), with their units."""
    classes: dict[tuple, list[int]] = {}
    for u in units:
        prov = u["provenance"]
        key = (prov.get("cpu_model"), tuple(prov.get("cpu_flags") or ()), prov.get("torch"))
        classes.setdefault(key, []).append(u["pretrain_seed"])
    return [
        {"cpu_model": cpu, "cpu_flags": list(flags), "torch": torch, "units": seeds}
        for (cpu, flags, torch), seeds in classes.items()
    ]


def build_models_metrics(
    design: dict, units: list[dict], preregistration: str | None = None, budget_study: dict | None = None
) -> dict:
    units = sorted(units, key=lambda u: u["pretrain_seed"])
    margin = float(design["unit"]["margin_pct"])
    model_means = [u["model_mean"] for u in units]
    primary = decide(model_means, margin=margin)
    sanity = decide([statistics.fmean(u["sanity_per_seed"]) for u in units if u["sanity_per_seed"]], margin=0.0)
    secondary = {
        f"set_{h}": decide(
            [statistics.fmean(u["per_set_per_seed"][h]) for u in units if u["per_set_per_seed"][h]], margin=margin
        )
        for h in HELDOUT_SETS
    }
    secondary["oracle_rho_vs_gain"] = _spearman_row([u["oracle_rho"] for u in units], model_means)
    adjusted = holm({k: r["p"] for k, r in secondary.items()})
    for k, r in secondary.items():
        r["p_holm"] = adjusted[k]
    components = variance_components([u["endpoint_per_seed"] for u in units])
    return {
        "schema": SCHEMA,
        "design": design,
        "models": [u["pretrain_seed"] for u in units],
        "primary": {"comparison": "curious N vs random N, per-model means", **primary},
        "sanity": {"comparison": "random 2N vs random N, per-model means", **sanity},
        "variance_components": components,
        "positive_models": sum(1 for x in model_means if x is not None and x > 0),
        "per_model": [
            {
                "pretrain_seed": u["pretrain_seed"],
                "seeds": u["seeds"],
                "mean_pct": u["model_mean"],
                "sd_pct": statistics.stdev(u["endpoint_per_seed"]) if len(u["endpoint_per_seed"]) > 1 else None,
                "sanity_pct": statistics.fmean(u["sanity_per_seed"]) if u["sanity_per_seed"] else None,
                "oracle_rho": u["oracle_rho"],
                "fingerprint_pretrained_l2": u["fingerprint_pretrained_l2"],
                "budget_steps": u["budget_steps"],
                "commit": u["provenance"].get("commit"),
                "cpu": u["provenance"].get("cpu_model"),
                "events": len(u["provenance"].get("events", [])),
            }
            for u in units
        ],
        "secondary": {
            "family": "Holm over 4: the primary on each held-out set alone, and Spearman(oracle rho, gain) across models",
            "rows": secondary,
        },
        "budget_check": budget_check(design, budget_study),
        "machines": machines(units),
        "provenance": [u["provenance"] for u in units],
        "preregistration": preregistration,
    }


def _row(r: dict) -> str:
    if r.get("low") is None:
        return (
            f"{'n/a' if r.get('mean') is None else format(r['mean'], '+.2f') + ' %'} (no interval: {r['n']} model(s))"
        )
    return (
        f"{r['mean']:+.2f} % (95 % CI {r['low']:+.2f} .. {r['high']:+.2f}, t = {r['t']:.3f} at {r['n'] - 1} df, "
        f"{r['n']} models): **{r['verdict']}**"
    )


def report_lines(m: dict, planned_models: int) -> list[str]:
    c, p = m["variance_components"], m["primary"]
    done = len(m["models"])
    lines = ["# How often do curious data help? The pretrained model as the unit", ""]
    if done < planned_models:
        lines += [
            f"**{done} of the {planned_models} pre-registered models: an interim look, not the result.** "
            "The verdict below is the rule applied to the models so far.",
            "",
        ]

    def fmt(x, spec=".2f"):
        return "n/a" if x is None else format(x, spec)

    lines += [
        f"**Primary** (per model the mean over its seeds of the paired % difference, curious N against "
        f"random N, the three held-out sets averaged; then over models): {_row(p)}",
        "",
        *([f"{NOT_EVIDENCE}", ""] if m["sanity"]["verdict"] != "yes" else []),
        f"Variance components (model as the group): sigma_between {fmt(c['sigma_between'])} %, "
        f"sigma_within {fmt(c['sigma_within'])} % per seed, ICC {fmt(c['icc'])}; "
        f"{m['positive_models']} of {done} models have a positive mean.",
        "",
        f"**Sanity, first** (random 2N against random N, per-model means): {_row(m['sanity'])}",
        "",
        "| pretraining seed | seeds | mean % | sd % | sanity % | oracle rho | pretrained-only L2 (random set) | commit | CPU |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in m["per_model"]:
        lines.append(
            f"| {r['pretrain_seed']} | {', '.join(map(str, r['seeds']))} | {fmt(r['mean_pct'], '+.2f')} | "
            f"{fmt(r['sd_pct'])} | {fmt(r['sanity_pct'], '+.2f')} | {fmt(r['oracle_rho'], '+.3f')} | "
            f"{fmt(r['fingerprint_pretrained_l2'].get('random'), '.6f')} | {str(r['commit'])[:10]} | {r['cpu']} |"
        )
    b = m.get("budget_check")
    if b:
        lines += [
            "",
            f"**Budget.** Every arm fine-tunes {b['budget_steps']} steps, fixed before the run from `{b['source']}` "
            f"({b['rule']}). On those validation data the N arm's error is lowest at {b['best_n_steps']} steps, so at "
            + (
                f"{b['budget_steps']} steps N is short of its best, not past it: a 2N gain in the sanity row is "
                "not the N arm overfitting."
                if b["n_short_of_its_best"]
                else f"{b['budget_steps']} steps N is past its best: the sanity row partly measures N overfitting."
            ),
        ]
    classes = m.get("machines", [])
    if classes:
        lines += [
            "",
            "**Machines.** "
            + (
                "Every unit ran on one machine class: "
                if len(classes) == 1
                else f"The units ran on {len(classes)} machine classes (a model's bits follow the class): "
            )
            + "; ".join(
                f"{c['cpu_model']} ({', '.join(c['cpu_flags']) or 'no listed SIMD flags'}), torch {c['torch']}"
                + ("" if len(classes) == 1 else f": units {', '.join(map(str, c['units']))}")
                for c in classes
            )
            + ".",
        ]
    lines += ["", "**Secondary** (labelled so; " + m["secondary"]["family"] + "):", ""]
    for k, r in m["secondary"]["rows"].items():
        if k == "oracle_rho_vs_gain":
            lines.append(
                f"- Spearman(oracle rho, gain) across {r['n']} models: rho {fmt(r.get('rho'), '+.3f')}, "
                f"p {fmt(r.get('p'), '.3g')}, Holm p {fmt(r.get('p_holm'), '.3g')}"
            )
        else:
            lines.append(f"- {k[4:]} set alone: {_row(r)}, Holm p {fmt(r.get('p_holm'), '.3g')}")
    if m.get("preregistration"):
        lines += ["", "## Pre-registration", "", m["preregistration"]]
    return lines


# the pre-registered rule: the primary is read as evidence only where the sanity row says yes
NOT_EVIDENCE = (
    "**Not evidence:** the sanity row (random 2N against random N) is not *yes*, so by the pre-registered "
    "rule the primary's verdict is not read as evidence: the run did not show that it can see data."
)
README_START = "<!-- models-results:start (written by `python tools/write_results.py models`) -->"
README_END = "<!-- models-results:end -->"


def readme_block(m: dict, planned_models: int) -> str:
    """The README's summary of a model-level run, from its metrics.json alone."""
    c, p, s = m["variance_components"], m["primary"], m["sanity"]
    done = len(m["models"])
    n = m["design"]["unit"]["n"]
    seeds = sorted({len(r["seeds"]) for r in m["per_model"]})

    def fmt(x, spec=".2f"):
        return "n/a" if x is None else format(x, spec)

    lines = [
        f"Pre-registered primary endpoint: curious vs random domain-B data at N = {n} episodes, per pretrained "
        f"model the mean over its {'/'.join(map(str, seeds))} fine-tune seeds of the paired % difference of "
        f"held-out L2, then over {done} models"
        + ("" if done == planned_models else f" (of {planned_models} pre-registered: an early stop)")
        + f", fine-tuned {m['design']['unit']['budget_steps']} steps.",
        "",
        f"- Sanity, random 2N vs N: {_row(s)}.",
        f"- Primary, curious vs random: {_row(p)}."
        + ("" if s["verdict"] == "yes" else f" {NOT_EVIDENCE.replace('**Not evidence:** the', 'Not evidence: the')}"),
        f"- Spread: sigma_between {fmt(c['sigma_between'])} % across models, sigma_within "
        f"{fmt(c['sigma_within'])} % across seeds of one model (ICC {fmt(c['icc'])}); "
        f"{m['positive_models']} of {done} models have a positive mean.",
    ]
    return "\n".join(lines)


def update_readme(readme: Path, metrics_path: Path, planned_models: int) -> None:
    """Replace the model-level block of ``readme`` with the rendering of ``metrics_path``."""
    m = json.loads(Path(metrics_path).read_text())
    replace_block(readme, README_START, README_END, readme_block(m, planned_models))


def write_models_results(
    out: Path, design: dict, units: list[dict], planned_models: int, preregistration=None, budget_study=None
) -> dict:
    metrics = build_models_metrics(design, units, preregistration, budget_study)
    write_json(out / "metrics.json", metrics)
    report = out / "report.md"
    report.write_text("\n".join(report_lines(metrics, planned_models)) + "\n")
    return {"metrics": str(out / "metrics.json"), "report": str(report), "primary": metrics["primary"]}


__all__ = [
    "SCHEMA",
    "UNIT_SCHEMA",
    "README_END",
    "README_START",
    "build_models_metrics",
    "readme_block",
    "unit_record",
    "update_readme",
    "variance_components",
    "write_models_results",
]
