"""The speed goals of ``advcurio-benchmark`` read off its results: one row per goal, met or not.

:func:`goal_rows` knows where each section (``benchmarks.suite``) puts the measured figure and its
goal; :func:`goal_table` renders the rows as the short table the command prints.
"""

from __future__ import annotations


def _row(section: str, goal: str, measured: float | None, target: float, higher_is_better: bool) -> dict:
    met = None if measured is None else (measured >= target if higher_is_better else measured <= target)
    return {
        "section": section,
        "goal": goal,
        "measured": measured,
        "target": target,
        "direction": ">=" if higher_is_better else "<=",
        "met": met,
    }


def goal_rows(results: dict) -> list[dict]:
    """``[{section, goal, measured, target, met}]`` for every goal the results hold."""
    rows: list[dict] = []
    env = results.get("env")
    if env:
        rows.append(_row("env", "sim steps/s (resets included)", env.get("steps_per_s"), env["goal_steps_per_s"], True))
    collect = results.get("collect")
    if collect:
        rows.append(
            _row(
                "collect",
                "s per 100 random episodes",
                collect.get("seconds_per_100_episodes"),
                collect["goal_seconds_per_100_episodes"],
                False,
            )
        )
    for preset, row in (results.get("train") or {}).items():
        if isinstance(row, dict) and "goal_ratio" in row:
            for what in ("time", "memory"):
                rows.append(
                    _row(
                        "train",
                        f"{preset}: L1 + GAN / L1 only, {what}",
                        row.get(f"{what}_ratio"),
                        row["goal_ratio"],
                        False,
                    )
                )
    for preset, row in (results.get("train") or {}).items():
        if isinstance(row, dict) and row.get("goal_of_matmul") is not None:
            rows.append(
                _row(
                    "train",
                    f"{preset}: training step GFLOP/s / fp32 matmul",
                    row.get("of_matmul"),
                    row["goal_of_matmul"],
                    True,
                )
            )
    for preset, row in (results.get("planning") or {}).items():
        if not (isinstance(row, dict) and "goals" in row):
            continue
        goals = row["goals"]
        for mode in ("fp32", "bf16", "bf16_channels_last"):
            res = row.get(mode)
            if not res:
                continue
            cur = res.get("curiosity", {})
            if goals.get("curiosity_replan_s") is not None:
                rows.append(
                    _row(
                        "planning",
                        f"{preset} {mode}: curiosity replan s",
                        cur.get("replan_s"),
                        goals["curiosity_replan_s"],
                        False,
                    )
                )
            rows.append(
                _row(
                    "planning",
                    f"{preset} {mode}: curiosity / bare rollout",
                    cur.get("over_rollout"),
                    goals["curiosity_over_rollout_max"],
                    False,
                )
            )
            for name, r in res.items():
                if name.startswith("disagreement_k") and name != "disagreement_k1":
                    k = int(name.removeprefix("disagreement_k"))
                    # the goal is a floor on the cost: K members cost at least 0.8 K rollouts
                    rows.append(
                        _row(
                            "planning",
                            f"{preset} {mode}: disagreement K={k} / rollout",
                            r.get("over_rollout"),
                            0.8 * k,
                            True,
                        )
                    )
    curious = results.get("collect_curious")
    if curious:
        n = curious.get("num_envs")
        for preset, row in curious.items():
            if isinstance(row, dict) and "speedup" in row:
                rows.append(
                    _row(
                        "collect_curious", f"{preset}: {n} envs / 1 env", row["speedup"], curious["goal_speedup"], True
                    )
                )
                share = min(row[f"envs_{k}"]["planning_share"] for k in (1, n) if f"envs_{k}" in row)
                rows.append(
                    _row("collect_curious", f"{preset}: planning share", share, curious["goal_planning_share"], True)
                )
    experiment = results.get("experiment")
    if experiment:
        for kind, row in experiment.get("stage_kinds", {}).items():
            rows.append(
                _row(
                    "experiment",
                    f"{kind}: overhead share",
                    row.get("overhead_share"),
                    experiment["goal_overhead_share"],
                    False,
                )
            )
            if kind == "finetune":
                rows.append(
                    _row(
                        "experiment",
                        "finetune: s a stage adds",
                        row.get("added_s_max"),
                        experiment["goal_finetune_added_s"],
                        False,
                    )
                )
    contended = results.get("contended")
    if contended:
        rows.append(
            _row(
                "contended", "each of two trainings / one alone", contended.get("ratio"), contended["goal_ratio"], True
            )
        )
    rollout = results.get("rollout")
    if rollout:
        for mode in ("sync", "rtc"):
            if mode in rollout:
                rows.append(
                    _row("rollout", f"{mode}: frames / commanded", rollout[mode]["ratio"], rollout["goal_ratio"], True)
                )
    return rows


def goal_table(results: dict) -> str:
    """The rows as a fixed-width text table, with a count of goals met."""
    rows = goal_rows(results)
    if not rows:
        return "no goals measured"
    width = max(len(f"{r['section']}  {r['goal']}") for r in rows)
    lines = [f"{'goal':<{width}}  {'measured':>9}  {'target':>10}  met"]
    for r in rows:
        measured = "-" if r["measured"] is None else f"{r['measured']:.3g}"
        met = {True: "yes", False: "NO", None: "-"}[r["met"]]
        target = f"{r['direction']} {r['target']:.3g}"
        lines.append(f"{r['section'] + '  ' + r['goal']:<{width}}  {measured:>9}  {target:>10}  {met}")
    met = sum(r["met"] is True for r in rows)
    lines.append(f"{met} of {len(rows)} goals met")
    return "\n".join(lines)
