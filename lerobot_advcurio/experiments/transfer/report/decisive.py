"""The decisive run's report: pre-registration, sanity row, primary verdict, secondary rows.

Plain data in (per-seed L2 of the three fine-tunes on each held-out set), files out:
``metrics.json`` (schema ``decisive-1``), ``report.md`` and ``figures/primary.png``. Every number of
the report and of the README block comes from metrics.json.

- Per seed, a comparison's value is the paired % difference of full-frame L2, ``100 (L2_base -
  L2_other) / L2_base`` (positive = the other has lower error), averaged over the three held-out
  sets.
- Sanity (first): random 2 N against random N. "yes" (more data help) when its t interval is above
  0; without it the data cannot be told apart, and the primary cannot be read.
- Primary: curious N against random N, decided by :func:`experiments.decision.decide` with the
  pre-registered margin.
- Secondary (labelled so): the primary comparison on each held-out set alone, Holm-corrected over
  the three.
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_advcurio.experiments.decision import decide, holm
from lerobot_advcurio.experiments.results_io import replace_block, write_json
from lerobot_advcurio.experiments.transfer.layout import HELDOUT_SETS

SCHEMA = "decisive-1"
README_START = "<!-- decisive-results:start (written by `python tools/write_results.py decisive`) -->"
README_END = "<!-- decisive-results:end -->"


def _pct(base: float | None, other: float | None) -> float | None:
    if base is None or other is None or not base > 0:
        return None
    return 100.0 * (base - other) / base


def per_seed(l2: dict, base: str, other: str, sets=HELDOUT_SETS) -> list[float]:
    """Per seed (in ``l2``'s order): the % difference averaged over ``sets``; seeds missing a value
    are left out."""
    out = []
    for runs in l2.values():
        diffs = [_pct(runs[base][h], runs[other][h]) for h in sets]
        if all(d is not None for d in diffs):
            out.append(sum(diffs) / len(diffs))
    return out


def build_metrics(
    design: dict,
    preset: str,
    seeds,
    l2: dict,
    pretrained_l2: dict,
    budget: dict,
    timings: dict,
    settings: dict,
    oracle: dict | None = None,
) -> dict:
    sanity = decide(per_seed(l2, "random_n", "random_2n"), margin=0.0)
    primary = decide(per_seed(l2, "random_n", "curious_n"), margin=float(design["margin_pct"]))
    secondary = {
        h: decide(per_seed(l2, "random_n", "curious_n", (h,)), margin=float(design["margin_pct"])) for h in HELDOUT_SETS
    }
    adjusted = holm({h: s["p"] for h, s in secondary.items()})
    for h, s in secondary.items():
        s["p_holm"] = adjusted[h]
        s["verdict_holm"] = _holm_verdict(s)
    oracle = oracle or {}
    oracle_rows = {
        key: decide([x for x in oracle.get(key, []) if x == x], margin=0.0) for key in ("rho", "rho_given_motion")
    }
    adjusted_oracle = holm({k: r["p"] for k, r in oracle_rows.items()})
    for k, r in oracle_rows.items():
        r["p_holm"] = adjusted_oracle[k]
        r["verdict_holm"] = _holm_verdict(r)
    motion_error = [x for x in oracle.get("rho_motion_error", []) if x == x]
    return {
        "schema": SCHEMA,
        "oracle": {
            "family": "D's unrealism vs M's true error on the pretrained model that planned (Holm over 2; "
            "intervals over replans)",
            "rows": oracle_rows,
            "rho_motion_error_mean": sum(motion_error) / len(motion_error) if motion_error else None,
        },
        "preset": preset,
        "design": design,
        "seeds": list(seeds),
        "budget": budget,
        "l2": l2,
        "pretrained_l2": pretrained_l2,
        "sanity": {"comparison": "random 2N vs random N", **sanity},
        "primary": {"comparison": "curious N vs random N", **primary},
        "secondary": {"family": "primary comparison per held-out set (Holm over 3)", "rows": secondary},
        "timings_s": timings,
        "stage_seconds_total": sum(timings.values()),
        "settings": settings,
    }


def _holm_verdict(s: dict) -> str:
    """A secondary row: "yes" / "no" at Holm-adjusted 5 % in the direction of its mean, else inconclusive."""
    if s.get("p_holm") is None or s.get("mean") is None:
        return "inconclusive"
    if s["p_holm"] < 0.05:
        return "yes" if s["mean"] > 0 else "no (the other way)"
    return "inconclusive"


def _ci(r: dict) -> str:
    if r.get("low") is None:
        mean = "n/a" if r.get("mean") is None else f"{r['mean']:+.2f} %"
        return f"{mean} (no interval: {r['n']} seed(s){'' if r['n'] < 2 else ', no spread'})"
    return f"{r['mean']:+.2f} % (95 % CI {r['low']:+.2f} .. {r['high']:+.2f}, t = {r['t']:.3f} at {r['n'] - 1} df, {r['n']} seeds)"


def report_lines(m: dict, preregistration: str | None) -> list[str]:
    d, s, p = m["design"], m["sanity"], m["primary"]
    lines = [f"# Do curious data beat random data? (`{m['preset']}`, decisive design)", ""]

    def bold(verdict: str) -> str:  # a one-seed preview sets no verdict in bold
        return verdict if len(m["seeds"]) == 1 else f"**{verdict}**"

    if len(m["seeds"]) == 1:
        lines += [
            "**One seed: a preview.** The interval over seeds needs two or more; every verdict below is "
            "inconclusive by construction. The committed run has the seeds its pre-registration names.",
            "",
        ]
    lines += ["## Pre-registration", ""]
    lines += [preregistration.strip(), ""] if preregistration else ["(no preregistration.md in the run's folder)", ""]
    lines += [
        "## Sanity: does the experiment see data at all?",
        "",
        "Random data at 2N against random data at N, same budget; per seed the paired % difference of "
        "full-frame L2 averaged over the three held-out sets (positive = 2N has lower error).",
        "",
        f"- {_ci(s)}: {bold(s['verdict'])}"
        + ("" if s["verdict"] == "yes" else " (the primary cannot be read as evidence)"),
        "",
        "## Primary: curious N against random N",
        "",
        f"Rule: yes if the interval's lower bound > 0; no if its upper bound < +{d['margin_pct']:g} % (no useful gain); "
        "otherwise inconclusive.",
        "",
        f"- {_ci(p)}: {bold(p['verdict'])}",
        "",
        f"Fine-tune budget (chosen on validation data): {m['budget']['steps']} steps ({m['budget']['rule']}); "
        "mean validation L2 by steps: "
        + ", ".join(f"{k}: {v:.5f}" for k, v in m["budget"]["mean_validation_l2"].items()),
        "",
        "## Secondary (Holm-corrected over the three held-out sets)",
        "",
        "| held-out set | curious vs random (%) | p | p (Holm) | verdict |",
        "|---|---|---|---|---|",
    ]
    for h, r in m["secondary"]["rows"].items():
        pv = "n/a" if r.get("p") is None else f"{r['p']:.3f}"
        ph = "n/a" if r.get("p_holm") is None else f"{r['p_holm']:.3f}"
        mean = (
            "n/a"
            if r.get("mean") is None
            else f"{r['mean']:+.2f} ± {r['se']:.2f}"
            if r.get("se")
            else f"{r['mean']:+.2f}"
        )
        lines.append(f"| {h} | {mean} | {pv} | {ph} | {r['verdict_holm']} |")
    lines += [
        "",
        "## Secondary: the oracle on the pretrained model that planned (Holm over the two rows)",
        "",
        "Per replan, Spearman rho between D's unrealism and M's true error on executed candidates, and the "
        "same with each candidate's commanded motion partialled out; intervals over replans.",
        "",
        "| measure | mean | 95 % interval | replans | p (Holm) | verdict |",
        "|---|---|---|---|---|---|",
    ]
    names = {"rho": "rho(unrealism, true error)", "rho_given_motion": "rho given commanded motion"}
    for key, r in m["oracle"]["rows"].items():
        interval = "n/a" if r.get("low") is None else f"{r['low']:+.3f} .. {r['high']:+.3f}"
        mean = "n/a" if r.get("mean") is None else f"{r['mean']:+.3f}"
        ph = "n/a" if r.get("p_holm") is None else f"{r['p_holm']:.3f}"
        lines.append(f"| {names[key]} | {mean} | {interval} | {r['n']} | {ph} | {r['verdict_holm']} |")
    lines += [
        "",
        "## Per seed",
        "",
        "| seed | "
        + " | ".join(f"{run} L2 ({h})" for run in ("random_n", "random_2n", "curious_n") for h in HELDOUT_SETS)
        + " |",
    ]
    lines.append("|---|" + "---|" * (3 * len(HELDOUT_SETS)))
    for seed, runs in m["l2"].items():
        cells = [
            ("n/a" if runs[run][h] is None else f"{runs[run][h]:.5f}")
            for run in ("random_n", "random_2n", "curious_n")
            for h in HELDOUT_SETS
        ]
        lines.append(f"| {seed} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Pretrained model alone: "
        + ", ".join(f"{h} {v:.5f}" for h, v in m["pretrained_l2"].items() if v is not None)
        + ".",
        "",
        f"Stage time in all: {m['stage_seconds_total'] / 60:.1f} min.",
        "",
        "![per-seed primary differences](figures/primary.png)",
    ]
    return lines


def plot(m: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for row, (_name, key) in enumerate(
        (("sanity: random 2N vs N", "sanity"), ("primary: curious vs random", "primary"))
    ):
        r = m[key]
        values = per_seed(m["l2"], "random_n", "random_2n" if key == "sanity" else "curious_n")
        ax.scatter(values, [row] * len(values), alpha=0.5, s=14)
        if r.get("low") is not None:
            ax.errorbar(
                [r["mean"]],
                [row + 0.2],
                xerr=[[r["mean"] - r["low"]], [r["high"] - r["mean"]]],
                fmt="o",
                color="k",
                capsize=4,
            )
        ax.text(1.01, row, r["verdict"], transform=ax.get_yaxis_transform(), va="center")
    ax.axvline(0, color="grey", lw=0.8)
    ax.axvline(float(m["design"]["margin_pct"]), color="grey", lw=0.8, ls="--")
    ax.set_yticks([0, 1], ["sanity: random 2N vs N", "primary: curious vs random"])
    ax.set_xlabel("% lower held-out L2 (per seed; mean and 95 % t interval)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_decisive_results(out: Path, **data) -> dict:
    out = Path(out)
    m = build_metrics(**data)
    pre = out / "preregistration.md"
    write_json(out / "metrics.json", m)
    plot(m, out / "figures" / "primary.png")
    (out / "report.md").write_text("\n".join(report_lines(m, pre.read_text() if pre.is_file() else None)) + "\n")
    return {"report": str(out / "report.md"), "metrics": str(out / "metrics.json")}


def readme_block(m: dict) -> str:
    """The README's results summary of a decisive run, from its metrics.json."""
    s, p = m["sanity"], m["primary"]
    n = m["design"]["n"]
    return "\n".join(
        [
            f"Pre-registered primary endpoint: curious vs random domain-B data at N = {n} episodes, the paired % "
            f"difference of held-out L2 over {len(m['seeds'])} seeds, fine-tuned {m['budget']['steps']} steps (chosen on validation data).",
            "",
            f"- Sanity, random 2N vs N: {_ci(s)}: **{s['verdict']}**.",
            f"- Primary, curious vs random: {_ci(p)}: **{p['verdict']}**.",
        ]
    )


def update_readme(readme: Path, metrics_path: Path) -> None:
    """Replace the decisive-run block of ``readme`` with the rendering of ``metrics_path``."""
    replace_block(readme, README_START, README_END, readme_block(json.loads(Path(metrics_path).read_text())))
