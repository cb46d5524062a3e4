"""report.md of a four-arm run, rendered from its metrics.json alone."""

from __future__ import annotations

import math
import re

from lerobot_advcurio.experiments.transfer.report.stats import (
    AIM_CONTROL_TASKS,
    AIM_ENSEMBLE_SIZE,
    AIM_SAMPLE_COUNTS,
    AIM_SEEDS,
    EXPLORATION_METRICS,
    METRIC_LABELS,
    PREDICTION_METRICS,
    RULES,
    _num,
    verdict,
)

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
    arms = m["arms"]
    baseline, planning = arms[0], arms[1:]
    s = m["settings"]
    seeds, ns = m["seeds"], m["sample_counts"]
    n_max = max(ns)
    g = s.get
    lines = [
        f"# Adversarial curiosity, domain transfer A → B (preset `{m['preset']}`)",
        "",
        f"Reproduce: `{m['command']}`",
        "",
        *(
            [
                "**A toy run: one seed.** It shows that every stage runs end to end. Its standard errors are "
                "over the windows (or tasks) of that one seed, not over seeds, so no verdict below is evidence "
                "and none is set in bold. Results need the seeds of a pre-registered run.",
                "",
            ]
            if len(seeds) < 2
            else []
        ),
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
        f"recorded them: {'yes' if m['budgets_equal'] else '**NO**'}."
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
        f"Wall time before the report {m['timings_s'].get('total_before_report', math.nan) / 60:.1f} min.",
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
            for arm in planning:
                for n in ns:
                    a, r = h["arms"][arm][str(n)], h["arms"][baseline][str(n)]
                    c = h["improvement_pct"][arm][str(n)][metric]
                    lines.append(
                        f"| {arm} | {n} | {_fmt(a[metric])} | {_fmt(r[metric])} | {_claim(c)} | {_se_over(c)} |"
                    )
            pre, copy = h["pretrained_only"], h["copy_last_frame"]
            lines += ["", f"Reference: pretrained only {_fmt(pre[metric])}, copy-last-frame {_fmt(copy[metric])}.", ""]
        lines += ["| model | L2 | PSNR | SSIM |", "|---|---|---|---|"]
        for arm in arms:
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
        "| metric | " + " | ".join(arms) + " |",
        "|---|" + "---|" * len(arms),
    ]
    for key, (label, scale, fmt) in EXPLORATION_METRICS.items():
        cells = []
        for arm in arms:
            v, se = e["arms"][arm][key], e["arms"][arm][f"{key}_se"]
            cells.append(
                "n/a" if v is None else fmt.format(scale * v) + ("" if se is None else f" ± {fmt.format(scale * se)}")
            )
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append(
        f"| cells visited, all seeds pooled (of {e['arms'][baseline]['cells_total']}) | "
        + " | ".join(str(e["arms"][arm]["cells_visited_pooled"]) for arm in arms)
        + " |"
    )
    if not e["object_displacement_recorded"]:
        lines += ["", "Object displacement: n/a, the arms' datasets do not record object positions."]
    lines += [
        "",
        "Claim: the arm's data explore more than random's (difference arm − random; the wall rows are "
        "no claim, only higher / lower by the same rule).",
        "",
        "| metric | " + " | ".join(f"{arm} − random | verdict" for arm in planning) + " |",
        "|---|" + "---|---|" * len(planning),
    ]
    for key, (label, scale, fmt) in EXPLORATION_METRICS.items():
        cells = []
        for arm in planning:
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
    rows = [("pretrained only (no fine-tune)", ctrl.get("pretrained"))] + [(arm, ctrl["arms"][arm]) for arm in arms]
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
    for arm in planning:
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
    for arm in arms:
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
    text = "\n".join(lines)
    if len(seeds) < 2:  # one seed: the verdicts stay, but none in bold
        text = _VERDICT_CELL.sub(r"| \1", text)
    return text


_VERDICT_CELL = re.compile(r"\| \*\*(yes|no)\*\*(?= \|)")
