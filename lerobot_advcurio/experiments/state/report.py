"""Aggregate a state sweep: ``metrics.json``, ``report.md`` and the two figures.

- ``figures/half_cheetah_tasks.png`` (the seed paper's Fig. 4 style): exploitation return on
  running and flipping against ensemble size K, one line per method (mean +- standard error).
- ``figures/ant_coverage_vs_ensemble.png`` (Fig. 5 style): U-maze cells covered against K.
- compute: wall-clock and FLOPs per method and K (the compute-constraint claim).
- the paper's claim, checked as stated: adversarial ahead of MAX at small K, MAX ahead at K >= 16.
- the utility check: Spearman rho of each method's utility with the model's true error on
  transitions it was not trained on (real ones, and the explorer's own actions simulated from
  the same states), and D's AUC (real vs predicted next states) over the run.

Verdicts follow the transfer experiment's rule: "yes" / "no" only where the difference is beyond
2 standard errors across seeds, otherwise "inconclusive".
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from lerobot_advcurio.experiments.decision import two_se_sign
from lerobot_advcurio.experiments.results_io import mean_se, write_json
from lerobot_advcurio.experiments.state.layout import StatePreset, run_path
from lerobot_advcurio.experiments.state.objectives import DESCRIPTIONS

SMALL_K = 4  # "small K": K <= 4
LARGE_K = 16  # the paper: MAX ahead at K >= 16
D_SATURATED_AUC = 0.99  # D tells (nearly) every prediction from the real next state


def collect_runs(out: Path, p: StatePreset) -> dict:
    runs: dict = {}
    for env in p.envs:
        for method in p.methods:
            for k in p.ensemble_sizes:
                for seed in p.seeds:
                    path = run_path(out, env, method, k, seed)
                    if path.exists():
                        runs[(env, method, k, seed)] = json.loads(path.read_text())
    return runs


def _stat(values: list[float]) -> dict:
    m, se = mean_se(values)
    return {"mean": m, "se": se, "n": len(values), "values": values}


def aggregate(runs: dict, p: StatePreset) -> dict:
    scores: dict = {}  # env -> metric -> method -> K -> stat
    compute: dict = {}  # env -> method -> K -> compute stats
    for env in p.envs:
        metrics = ["coverage"] if env == "ant_maze" else ["running", "flipping"]
        for metric in metrics:
            table = scores.setdefault(env, {}).setdefault(metric, {})
            for method in p.methods:
                for k in p.ensemble_sizes:
                    vals, seeds = [], []
                    for seed in p.seeds:
                        r = runs.get((env, method, k, seed))
                        if r is not None:
                            vals.append(float(r["coverage"]) if metric == "coverage" else r["tasks"][metric]["return"])
                            seeds.append(seed)
                    table.setdefault(method, {})[str(k)] = {**_stat(vals), "seeds": seeds}
        for method in p.methods:
            for k in p.ensemble_sizes:
                rs = [runs[(env, method, k, s)] for s in p.seeds if (env, method, k, s) in runs]
                if not rs:
                    continue
                avg = lambda f, rs=rs: sum(f(r) for r in rs) / len(rs)  # noqa: E731
                compute.setdefault(env, {}).setdefault(method, {})[str(k)] = {
                    "wall_s": avg(lambda r: r["timing"]["explore_total"]),
                    "planning_s": avg(lambda r: r["timing"]["planning"]),
                    "model_fit_s": avg(lambda r: r["timing"]["model_fit"]),
                    "utility_flops_per_transition": avg(lambda r: r["flops"]["utility_per_transition"]),
                    "utility_flops_total": avg(lambda r: r["flops"]["utility_total"]),
                    "model_fit_flops_total": avg(lambda r: r["flops"]["model_fit_total"]),
                }
    return {
        "scores": scores,
        "compute": compute,
        "claim": check_claim(scores, p),
        "utility_check": utility_checks(runs, p),
    }


def sign_verdict(mean: float | None, se: float | None) -> str:
    """``positive`` / ``negative`` where ``mean`` is beyond 2 SE from 0, else ``inconclusive`` (also
    without a mean: ``decision.two_se_sign``)."""
    sign = two_se_sign(mean, se)
    return "inconclusive" if sign == "n/a" else sign


def utility_checks(runs: dict, p: StatePreset) -> dict:
    """env -> method -> K -> per-seed means of the runs' checks, with mean, SE and the rho verdicts."""
    out: dict = {}
    for env in p.envs:
        for method in p.methods:
            for k in p.ensemble_sizes:
                checks = [
                    runs[(env, method, k, s)].get("utility_check")
                    for s in p.seeds
                    if (env, method, k, s) in runs and runs[(env, method, k, s)].get("utility_check")
                ]
                if not checks:
                    continue
                row = {}
                for key in ("rho_mean", "rho_own_action_mean", "d_auc_first", "d_auc_last", "d_auc_mean"):
                    values = [c[key] for c in checks if c.get(key) is not None]
                    row[key.removesuffix("_mean") if key.startswith("rho") else key] = _stat(values)
                for key in ("rho", "rho_own_action"):
                    row[f"{key}_verdict"] = sign_verdict(row[key]["mean"], row[key]["se"]) if row[key]["n"] else "n/a"
                row["d_saturated"] = bool(row["d_auc_last"]["n"]) and row["d_auc_last"]["mean"] >= D_SATURATED_AUC
                out.setdefault(env, {}).setdefault(method, {})[str(k)] = row
    return out


def check_claim(scores: dict, p: StatePreset) -> dict:
    """Per env metric: adversarial minus MAX at small K and at large K (positive = adversarial ahead)."""
    out: dict = {}
    if "adversarial" not in p.methods or "max" not in p.methods:
        return out
    for env, metrics in scores.items():
        for metric, table in metrics.items():
            row = {}
            for k in p.ensemble_sizes:
                a, m = table["adversarial"][str(k)], table["max"][str(k)]
                if a["n"] and m["n"]:
                    row[str(k)] = {
                        "adversarial_minus_max": a["mean"] - m["mean"],
                        "se": math.sqrt(a["se"] ** 2 + m["se"] ** 2),
                    }
            small = _per_seed_average(table, [k for k in p.ensemble_sizes if k <= SMALL_K])
            large = _per_seed_average(table, [k for k in p.ensemble_sizes if k >= LARGE_K])
            out[f"{env}/{metric}"] = {
                "by_k": row,
                "small_k": small,
                "large_k": large,
                "adversarial_ahead_at_small_k": small is not None and small["mean"] > 0,
                "max_ahead_at_large_k": large is not None and large["mean"] < 0,
                "small_k_tested": small is not None,
                "large_k_tested": large is not None,
            }
    return out


def _per_seed_average(table: dict, ks: list[int]) -> dict | None:
    """Adversarial minus MAX averaged over ``ks`` within each seed, then mean and SE over seeds.

    The runs of one seed are not independent samples across K (adversarial's K = 1 and K = 4 runs
    can even be identical: K does not enter its utility), so the SE comes from the per-seed
    averages, over the seeds that have every run of the group; None without any."""
    per_seed: dict[int, list[float]] = {}
    tested = 0
    for k in ks:
        a, m = table["adversarial"].get(str(k)), table["max"].get(str(k))
        if not a or not m or not a["n"] or not m["n"]:
            continue
        tested += 1
        mv = dict(zip(m["seeds"], m["values"], strict=True))
        for seed, value in zip(a["seeds"], a["values"], strict=True):
            if seed in mv:
                per_seed.setdefault(seed, []).append(value - mv[seed])
    complete = [sum(d) / len(d) for d in per_seed.values() if len(d) == tested]
    if not complete:
        return None
    mean, se = mean_se(complete)
    return {"mean": mean, "se": se, "n_seeds": len(complete), "per_seed": complete}


def claim_verdict(c: dict, which: str) -> str:
    """``which`` = ``small_k`` (adversarial ahead?) or ``large_k`` (MAX ahead?) of one claim row:
    **yes** / **no** where the averaged difference is beyond 2 SE in the claimed / the other
    direction, else inconclusive."""
    avg = c[which]
    if avg is None:
        return "not tested"
    sign = sign_verdict(avg["mean"], avg["se"])
    if sign == "inconclusive":
        return "inconclusive"
    claimed = "positive" if which == "small_k" else "negative"  # adversarial − MAX
    return "**yes**" if sign == claimed else "**no**"


def claim_table(claims: dict, ks: list, digits: int) -> list[str]:
    """The claim's table: adversarial − MAX per K (mean ± SE, ``digits`` decimals) and both verdicts."""
    lines = [
        "| env / metric | " + " | ".join(f"K={k}" for k in ks) + " | adversarial ahead, small K | MAX ahead, large K |",
        "|---|" + "---|" * (len(ks) + 2),
    ]
    for key, c in claims.items():
        cells = [
            f"{c['by_k'][str(k)]['adversarial_minus_max']:+.{digits}f} ± {c['by_k'][str(k)]['se']:.{digits}f}"
            if str(k) in c["by_k"]
            else "-"
            for k in ks
        ]
        lines.append(
            f"| {key} | " + " | ".join(cells) + f" | {claim_verdict(c, 'small_k')} | {claim_verdict(c, 'large_k')} |"
        )
    return lines


def plot(agg: dict, p: StatePreset, figures: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures.mkdir(parents=True, exist_ok=True)
    made = []
    panels = {
        "half_cheetah_tasks.png": ("half_cheetah", ["running", "flipping"], "return (real env)"),
        "ant_coverage_vs_ensemble.png": ("ant_maze", ["coverage"], "U-maze cells visited (of 7)"),
    }
    for name, (env, metrics, ylabel) in panels.items():
        if env not in agg["scores"]:
            continue
        fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 3.8), squeeze=False)
        for ax, metric in zip(axes[0], metrics, strict=True):
            for method, row in agg["scores"][env][metric].items():
                ks = [k for k in p.ensemble_sizes if row[str(k)]["n"]]
                ax.errorbar(
                    ks,
                    [row[str(k)]["mean"] for k in ks],
                    yerr=[row[str(k)]["se"] for k in ks],
                    marker="o",
                    capsize=3,
                    label=method,
                    lw=2.5 if method == "adversarial" else 1.2,
                )
            ax.set_xscale("log", base=2)
            ax.set_xticks(list(p.ensemble_sizes), [str(k) for k in p.ensemble_sizes])
            ax.set_xlabel("ensemble size K")
            ax.set_ylabel(ylabel)
            ax.set_title(f"{env} {metric}" if env == "half_cheetah" else "Ant U maze coverage")
            ax.grid(alpha=0.3)
        axes[0][-1].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(figures / name, dpi=120)
        plt.close(fig)
        made.append(str(figures / name))
    return made


def _fmt(s: dict, digits: int = 1) -> str:
    if not s["n"]:
        return "-"
    return f"{s['mean']:.{digits}f} ± {s['se']:.{digits}f}" if s["n"] > 1 else f"{s['mean']:.{digits}f}"


def _rho_cell(row: dict, key: str) -> str:
    s = row[key]
    if not s["n"]:
        return "n/a"
    verdict = row[f"{key}_verdict"]
    return f"{_fmt(s, 2)} ({verdict})" if verdict != "inconclusive" else _fmt(s, 2)


def utility_check_lines(checks: dict, ks: list) -> list[str]:
    """report.md's section on whether the utilities track the model's true error, and D's health."""
    lines = [
        "## Does the utility track the model's error?",
        "",
        "Before every refit but the first, on the newest real transitions (not yet trained on): "
        "Spearman rho between the run's utility and the ensemble-mean model's true error "
        "||ŝ' − s'|| (normalised units); *own action*: the same states with the explorer's own "
        "(deterministic) action, its true outcome simulated from the state. A run's value is the "
        "mean over its checks; mean ± SE over seeds, (positive) / (negative) where beyond 2 SE. "
        "PERX's utility is the squared error itself (rho = 1 by construction); random has none.",
        "",
    ]
    for env, table in checks.items():
        lines += [
            f"### {env}",
            "",
            "| method | "
            + " | ".join(f"K={k}" for k in ks)
            + " | "
            + " | ".join(f"own action K={k}" for k in ks)
            + " |",
            "|---|" + "---|" * (2 * len(ks)),
        ]
        for method, row in table.items():
            if method == "random":
                continue
            cells = [_rho_cell(row[str(k)], "rho") if str(k) in row else "-" for k in ks]
            cells += [_rho_cell(row[str(k)], "rho_own_action") if str(k) in row else "-" for k in ks]
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += [
        "### D's health",
        "",
        "D's AUC, real next states vs the ensemble's predictions, on the same held-out transitions "
        f"(0.5: chance; >= {D_SATURATED_AUC}: saturated, D recognises every prediction). First / last "
        "check of the run, mean ± SE over seeds.",
        "",
        "| env | method | " + " | ".join(f"K={k}" for k in ks) + " |",
        "|---|---|" + "---|" * len(ks),
    ]
    saturated = []
    for env, table in checks.items():
        for method, row in table.items():
            cells = []
            for k in ks:
                r = row.get(str(k))
                if r is None or not r["d_auc_last"]["n"]:
                    cells.append("-")
                    continue
                cells.append(f"{_fmt(r['d_auc_first'], 2)} → {_fmt(r['d_auc_last'], 2)}")
                if r["d_saturated"]:
                    saturated.append(f"{env} {method} K={k}")
            lines.append(f"| {env} | {method} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"D saturated (last-check AUC >= {D_SATURATED_AUC}) in: {', '.join(saturated)}."
        if saturated
        else f"D saturated (last-check AUC >= {D_SATURATED_AUC}) nowhere.",
    ]
    return lines


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min" if seconds < 3600 else f"{seconds / 3600:.2f} h"


def _toy_banner(p: StatePreset) -> list[str]:
    """A sweep of one seed says so before any table: it shows that every method runs, not which is better."""
    if len(p.seeds) >= 2:
        return []
    explore = dict(p.explore)
    warmup = explore.get("warmup_steps")
    steps = ", ".join(f"{env} {n}" for env, n in p.steps)
    after = f", the first {warmup} of them random for every method" if warmup else ""
    return [
        f"**A toy sweep: one seed and {steps} steps{after}.** It shows that every method and env runs "
        "end to end; its numbers are not evidence and no verdict below can be other than inconclusive.",
        "",
    ]


def write_report(out: Path, p: StatePreset, preset: str, sweep_seconds: float) -> dict:
    runs = collect_runs(out, p)
    agg = aggregate(runs, p)
    figures = plot(agg, p, out / "figures")
    metrics = {
        "preset": preset,
        "runs": len(runs),
        "seeds": list(p.seeds),
        "ensemble_sizes": list(p.ensemble_sizes),
        "methods": list(p.methods),
        "envs": list(p.envs),
        "sweep_seconds": sweep_seconds,
        "runs_total_seconds": sum(r["timing"]["total"] for r in runs.values()),
        **agg,
        "figures": figures,
    }
    write_json(out / "metrics.json", metrics)

    ks = list(p.ensemble_sizes)
    lines = [
        f"# State-based sweep: adversarial curiosity vs MAX (preset `{preset}`)",
        "",
        f"{len(runs)} runs: envs {', '.join(p.envs)}; methods {', '.join(p.methods)}; K in {ks}; "
        f"seeds {list(p.seeds)}; steps {dict(p.steps)}. Mean ± standard error over seeds.",
        "",
        *_toy_banner(p),
        "Methods:",
        "",
        *[f"- `{method}`: {DESCRIPTIONS[method]}" for method in p.methods],
        "",
    ]
    for env, table_set in agg["scores"].items():
        for metric, table in table_set.items():
            what = (
                "cells of the 7-cell U maze visited during exploration"
                if metric == "coverage"
                else f"return of a policy planned in the explored model, {metric} task, real env"
            )
            lines += [
                f"## {env} — {metric}",
                "",
                f"({what})",
                "",
                "| method | " + " | ".join(f"K={k}" for k in ks) + " |",
                "|---|" + "---|" * len(ks),
            ]
            for method, row in table.items():
                lines.append(f"| {method} | " + " | ".join(_fmt(row[str(k)]) for k in ks) + " |")
            lines.append("")
    lines += [
        "## The paper's claim",
        "",
        f"Claim: adversarial curiosity ahead of MAX at small K (here K <= {SMALL_K}), MAX ahead at "
        f"K >= {LARGE_K}. Difference = adversarial − MAX (mean ± combined SE).",
        "",
        *claim_table(agg["claim"], ks, digits=2),
    ]
    lines += ["", *utility_check_lines(agg["utility_check"], ks)]
    lines += [
        "",
        "## Compute per method and K",
        "",
        "Wall-clock of the exploration phase (s, mean over seeds, this machine) and FLOPs "
        "(torch.utils.flop_counter): one utility evaluation per imagined/replayed transition, "
        "and the run's totals for utility evaluation and model fitting.",
        "",
    ]
    for env, table in agg["compute"].items():
        lines += [
            f"### {env}",
            "",
            "| method | K | explore wall s | planning s | model fit s | "
            "utility FLOPs / transition | utility GFLOPs total | model-fit GFLOPs total |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for method, row in table.items():
            for k, c in row.items():
                lines.append(
                    f"| {method} | {k} | {c['wall_s']:.1f} | {c['planning_s']:.1f} | {c['model_fit_s']:.1f} | "
                    f"{c['utility_flops_per_transition']:.3g} | {c['utility_flops_total'] / 1e9:.3g} | "
                    f"{c['model_fit_flops_total'] / 1e9:.3g} |"
                )
        lines.append("")
    lines += ["## Figures", ""] + [f"![{Path(f).stem}](figures/{Path(f).name})" for f in figures]
    lines += [
        "",
        f"Time: {_duration(metrics['runs_total_seconds'])} summed over the runs; this invocation "
        f"{_duration(sweep_seconds)} (a resumed sweep skips finished runs).",
    ]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return {
        "report": str(out / "report.md"),
        "metrics": str(out / "metrics.json"),
        "figures": figures,
        "runs": len(runs),
    }


__all__ = [
    "aggregate",
    "check_claim",
    "claim_verdict",
    "collect_runs",
    "plot",
    "write_report",
]
