"""The fair experiment's report (issue 19) on a synthetic output folder.

The fixture writes small eval / control / compute / oracle / calibration / domain-A files at the
paths of ``experiments.transfer.layout`` with known numbers, and fake dataset columns for the exploration
step; the tests check the report's numbers against those files, the verdict rule, n/a handling,
the report's header, the figures and the README block.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from fixture_paths import FIXTURES

from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.layout import ARMS, HELDOUT_SETS, PLANNING_ARMS
from lerobot_advcurio.experiments.transfer.report import (
    README_END,
    README_START,
    readme_results,
    update_readme,
    verdict,
    write_results,
)
from lerobot_advcurio.sim.spec import WORKSPACE_HIGH, WORKSPACE_LOW

NS = (5, 10)
HORIZON = 3
WINDOWS = 8
# full-frame L2 per arm before the per-seed / per-N wobble: curious clearly better, disagreement
# clearly worse, curious_online the same as random up to noise
BASE_L2 = {"random": 0.010, "curious": 0.008, "curious_online": 0.010, "disagreement": 0.012}
PNG = b"\x89PNG\r\n\x1a\n"


def _write(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj))


def _eval(rng, l2: float, annotated: bool, object_l2: float | None = None) -> dict:
    window_l2 = (l2 * (1 + 0.2 * rng.standard_normal(WINDOWS))).tolist()
    window_l2 = [w - np.mean(window_l2) + l2 for w in window_l2]  # the windows' mean is exactly l2
    ev = {
        "windows": WINDOWS,
        "horizon": HORIZON,
        "per_step": {
            "model_l2": [l2] * HORIZON,
            "copy_l2": [0.02] * HORIZON,
            "model_psnr": [20.0] * HORIZON,
            "copy_psnr": [17.0] * HORIZON,
            "model_ssim": [0.8] * HORIZON,
            "copy_ssim": [0.7] * HORIZON,
        },
        "l2": l2,
        "copy_last_frame_l2": 0.02,
        "l2_at_h": l2,
        "copy_last_frame_l2_at_h": 0.02,
        "psnr": 20.0,
        "ssim": 0.8,
        "copy_last_frame_psnr": 17.0,
        "copy_last_frame_ssim": 0.7,
        "window_l2": window_l2,
        "d_auc": 0.7,
        "d_real_logit": 1.0,
        "d_fake_logit": -1.0,
    }
    if annotated:
        contact = [i % 2 == 0 for i in range(WINDOWS)]
        ev.update(
            {
                "object_l2": object_l2,
                "copy_last_frame_object_l2": 0.05,
                "object_windows": [WINDOWS] * HORIZON,
                "object_windows_skipped": [0] * HORIZON,
                "contact_l2": float(np.mean([w for w, c in zip(window_l2, contact, strict=True) if c])),
                "copy_last_frame_contact_l2": 0.03,
                "contact_windows": sum(contact),
                "window_object_l2": (
                    None if object_l2 is None else [object_l2 * (1 + 0.1 * x) for x in rng.standard_normal(WINDOWS)]
                ),
                "window_contact": contact,
            }
        )
        ev["per_step"]["model_object_l2"] = [object_l2] * HORIZON
    return ev


def _columns(rng, episodes: int, length: int, grasp_p: float, with_objects: bool, hug_walls: bool = False) -> dict:
    low, high = np.asarray(WORKSPACE_LOW[:2]), np.asarray(WORKSPACE_HIGH[:2])
    n = episodes * length
    state = np.zeros((n, 5))
    state[:, :2] = low + (high - low) * rng.random((n, 2))
    if hug_walls:  # every other frame 5 mm from the low-x wall
        state[::2, 0] = low[0] + 0.005
    action = rng.uniform(-1, 1, (n, 5))
    applied = action.copy()
    applied[::3, :3] *= 0.5
    force = np.where(rng.random(n) < grasp_p, rng.uniform(1, 5, n), 0.0)
    cols = {
        "state": state,
        "gripper_force": force,
        "grasped": force > 0,
        "episode_index": np.repeat(np.arange(episodes), length),
        "action": action,
        "applied_action": applied,
    }
    if with_objects:  # two objects under the gripper's first position; each moves 1 cm per step in x
        pos = np.zeros((n, 6))
        steps = np.tile(np.arange(length), episodes) * 0.01
        start = np.repeat(state[::length, :2], length, axis=0)  # each episode's first gripper xy
        for k in range(2):
            pos[:, 3 * k], pos[:, 3 * k + 1] = start[:, 0] + steps, start[:, 1]
        cols["object_positions"] = pos
    return cols


def _train_config(out: Path, seed: int, n: int, steps: int = 3) -> dict:
    return {
        "steps": steps,
        "batch_size": 2,
        "seed": seed,
        "optimizer": {"type": "adam", "lr": 2e-4, "betas": [0.5, 0.999]},
        "scheduler": None,
        "dataset": {"repo_id": "local/x", "episodes": list(range(n))},
        "policy": {
            "type": "advcurio",
            "pretrained_path": str(out / "train" / "pretrain" / "checkpoints" / "last" / "pretrained_model"),
        },
    }


def build_output(
    out: Path, seeds, *, annotate_random_set: bool = False, with_objects: bool = False, aux: bool = True
) -> dict:
    """Write a synthetic experiment's result files under ``out``; returns write_results' kwargs."""
    rng = np.random.default_rng(0)
    for h in HELDOUT_SETS:
        annotated = h != "random" or annotate_random_set
        _write(layout.pretrained_eval(out, h), _eval(rng, 0.015, annotated, 0.04 if annotated else None))
        for s in seeds:
            for arm in ARMS:
                for n in NS:
                    l2 = BASE_L2[arm] * (1 + 0.01 * s) * (1 - 0.001 * n) + (
                        rng.normal(0, 2e-4) if arm == "curious_online" else 0.0
                    )
                    # disagreement has no object pixels on `task`: its object L2 is n/a there
                    obj = None if (h == "task" and arm == "disagreement") else 3 * l2
                    _write(layout.arm_eval(out, s, h, arm, n), _eval(rng, l2, annotated, obj if annotated else None))
    for s in seeds:  # what each fine-tune's train_config.json records: the same budget for every arm
        for arm in ARMS:
            for n in NS:
                _write(layout.finetune_checkpoint(out, s, arm, n) / "train_config.json", _train_config(out, s, n))
    for s in seeds:  # the pretrained model alone on the same tasks: succeeds on every other one
        if aux:
            tasks = [
                {
                    "seed": 700_000 + i,
                    "object_index": i % 3,
                    "success": i % 2 == 0,
                    "initial_distance": 0.06,
                    "final_distance": 0.04,
                }
                for i in range(6)
            ]
            _write(
                layout.control_file(out, s, layout.PRETRAINED_ONLY, 0),
                {"success_rate": 0.5, "mean_final_distance": 0.04, "mean_initial_distance": 0.06, "tasks": tasks},
            )
        for arm in ARMS:
            tasks = [
                {
                    "seed": 700_000 + i,
                    "object_index": i % 3,
                    "success": bool((i + ARMS.index(arm)) % 3 == 0),
                    "initial_distance": 0.06,
                    "final_distance": 0.05 - 0.002 * ARMS.index(arm) + 0.001 * i,
                }
                for i in range(6)
            ]
            _write(
                layout.control_file(out, s, arm, max(NS)),
                {
                    "success_rate": float(np.mean([t["success"] for t in tasks])),
                    "mean_final_distance": float(np.mean([t["final_distance"] for t in tasks])),
                    "mean_initial_distance": 0.06,
                    "tasks": tasks,
                },
            )
            if aux:
                _write(
                    layout.compute_file(out, s, arm),
                    {
                        "collect_s": 10.0 + ARMS.index(arm),
                        "planning_s": 0.0 if arm == "random" else 8.0 * ARMS.index(arm),
                        "replans": 0 if arm == "random" else 40,
                        "flops_per_replan": None if arm == "random" else (4e9 if arm == "disagreement" else 1e9),
                        "refit_s": 30.0 if arm == "curious_online" else None,
                        "refits": 4 if arm == "curious_online" else None,
                    },
                )
                _write(
                    layout.oracle_file(out, layout.online_last_name(s)),
                    {
                        "replans": 10,
                        "candidates": 8,
                        "rho": {"mean": 0.3 + 0.1 * s, "se": 0.05, "n": 10},
                        "plan_minus_random_l2": {"mean": 0.001, "se": 0.0005},
                        "records": [],
                    },
                )
    if aux:
        _write(
            layout.calibration_file(out),
            {
                "distance_m": 0.04,
                "steps": 20,
                "validation_success_rate": 0.35,
                "validation_tasks": 20,
                "candidates": [],
            },
        )
        _write(
            layout.oracle_file(out, "pretrained"),
            {
                "replans": 10,
                "candidates": 8,
                "rho": {"mean": 0.05, "se": 0.04, "ci95": [-0.03, 0.13], "n": 10},
                "plan_minus_random_l2": {"mean": 0.0, "se": 0.001},
            },
        )
        _write(layout.domain_a_eval(out), {**_eval(rng, 0.009, False), "copy_last_frame_l2": 0.012})
    columns = {
        arm: {
            s: _columns(
                rng, 4, 10, {"random": 0.05, "curious": 0.3}.get(arm, 0.1), with_objects, hug_walls=arm == "curious"
            )
            for s in seeds
        }
        for arm in ARMS
    }
    settings = {
        "preset": "synthetic",
        "n_max": max(NS),
        "episode_length": 10,
        "finetune_steps": 3,
        "finetune_batch_size": 2,
        "model_preset": "tiny",
        "pretrain_steps": 4,
        "pretrain_batch_size": 2,
        "domain_a_episodes": 2,
        "cem_samples": 8,
        "cem_iterations": 1,
        "cem_elites": 2,
        "replan_interval": 2,
    }
    budget = {"episodes_per_seed": max(NS), "finetune_steps": 3}
    return {
        "preset": "synthetic",
        "settings": settings,
        "seeds": list(seeds),
        "sample_counts": list(NS),
        "columns": columns,
        "budgets": {arm: dict(budget) for arm in ARMS},
        "timings": {"collect": 1.0, "total_before_report": 120.0},
        "command": "advcurio-experiment --preset=synthetic",
    }


def _examples():
    rng = np.random.default_rng(1)
    frames = lambda k: rng.random((k, 12, 16, 3))  # noqa: E731
    return {
        h: {
            "context": frames(2),
            "ground truth": frames(HORIZON),
            **{f"{arm} N=10": frames(HORIZON) for arm in ("pretrained", *ARMS)},
        }
        for h in HELDOUT_SETS[:1]  # one set's panel (each takes ~1.5 s to draw); the tiny run draws all three
    }


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory):
    out = tmp_path_factory.mktemp("two_seeds")
    kwargs = build_output(out, (0, 1), with_objects=True)
    write_results(out, **kwargs, examples=_examples())
    return out, json.loads((out / "metrics.json").read_text())


@pytest.fixture(scope="module")
def one_seed(tmp_path_factory):
    out = tmp_path_factory.mktemp("one_seed")
    kwargs = build_output(out, (3,), aux=False)
    write_results(out, **kwargs)
    return out, json.loads((out / "metrics.json").read_text())


def test_verdict_rule_on_hand_cases():
    assert verdict(2.0, 1.0) == "inconclusive"  # exactly 2 SE is not beyond 2 SE
    assert verdict(-2.0, 1.0) == "inconclusive"
    assert verdict(2.001, 1.0) == "yes"
    assert verdict(-2.001, 1.0) == "no"
    assert verdict(0.5, 1.0) == "inconclusive"
    assert verdict(0.0, 0.0) == "inconclusive"
    assert verdict(1e-9, 0.0) == "inconclusive"  # no spread at all (one seed): no evidence either way
    assert verdict(1.0, None) == "inconclusive"  # no SE: nothing can be claimed
    assert verdict(1.0, math.nan) == "inconclusive"
    assert verdict(None, 1.0) == verdict(math.nan, 1.0) == "n/a"


def test_improvements_are_computed_from_the_files(two_seeds):
    out, m = two_seeds
    assert m["schema"] == 2
    for h in HELDOUT_SETS:
        for arm in PLANNING_ARMS:
            for n in NS:
                per_seed, per_seed_obj = [], []
                for s in (0, 1):
                    r = json.loads(layout.arm_eval(out, s, h, "random", n).read_text())
                    a = json.loads(layout.arm_eval(out, s, h, arm, n).read_text())
                    per_seed.append(100 * (r["l2"] - a["l2"]) / r["l2"])
                    if a.get("object_l2") is not None and r.get("object_l2") is not None:
                        per_seed_obj.append(100 * (r["object_l2"] - a["object_l2"]) / r["object_l2"])
                c = m["prediction"][h]["improvement_pct"][arm][str(n)]["l2"]
                assert c["per_seed"] == pytest.approx(per_seed)
                assert c["mean"] == pytest.approx(np.mean(per_seed))
                assert c["se"] == pytest.approx(np.std(per_seed, ddof=1) / math.sqrt(2))
                assert c["se_over"] == "seeds"
                assert c["verdict"] == verdict(c["mean"], c["se"])
                if len(per_seed_obj) == 2:
                    assert m["prediction"][h]["improvement_pct"][arm][str(n)]["object_l2"]["mean"] == pytest.approx(
                        np.mean(per_seed_obj)
                    )
    # the fixture's arms: curious 20 % better than random, disagreement 20 % worse, in every seed
    imp = m["prediction"]["random"]["improvement_pct"]
    assert imp["curious"]["10"]["l2"]["mean"] == pytest.approx(20.0)
    assert imp["curious"]["10"]["l2"]["verdict"] == "yes"
    assert imp["disagreement"]["10"]["l2"]["verdict"] == "no"


def test_one_seed_se_is_over_the_paired_windows(one_seed):
    out, m = one_seed
    h, arm, n = "interaction", "curious", 10
    r = json.loads(layout.arm_eval(out, 3, h, "random", n).read_text())
    a = json.loads(layout.arm_eval(out, 3, h, arm, n).read_text())
    c = m["prediction"][h]["improvement_pct"][arm][str(n)]
    d = np.asarray(r["window_l2"]) - np.asarray(a["window_l2"])
    assert c["l2"]["se_over"] == "windows"
    assert c["l2"]["se"] == pytest.approx(100 * d.std(ddof=1) / math.sqrt(len(d)) / r["l2"])
    contact = np.asarray(r["window_contact"])
    dc = d[contact]
    assert c["contact_l2"]["se"] == pytest.approx(100 * dc.std(ddof=1) / math.sqrt(len(dc)) / r["contact_l2"])
    do = np.asarray(r["window_object_l2"]) - np.asarray(a["window_object_l2"])
    assert c["object_l2"]["se"] == pytest.approx(100 * do.std(ddof=1) / math.sqrt(len(do)) / r["object_l2"])
    # control: one seed, so the SE is over the paired tasks
    ctrl = m["control"]["vs_random"]["curious"]["success_pp"]
    assert ctrl["se_over"] == "tasks" and ctrl["se"] is not None
    assert "one seed only" in (out / "report.md").read_text()


def test_a_one_seed_report_opens_with_a_toy_banner_and_bolds_no_verdict(one_seed, two_seeds):
    out, m = one_seed
    verdicts = [
        c["l2"]["verdict"] for arms in m["prediction"]["interaction"]["improvement_pct"].values() for c in arms.values()
    ]
    assert {"yes", "no"} & set(verdicts), "the fixture should hold a yes or a no to hide"
    report = (out / "report.md").read_text()
    assert report.index("**A toy run: one seed.**") < report.index("## Rules fixed before the run")
    assert "**yes**" not in report and "**no**" not in report
    two = (two_seeds[0] / "report.md").read_text()
    assert "A toy run" not in two and ("**yes**" in two or "**no**" in two)  # seeds: verdicts stand out


def test_missing_metrics_are_reported_as_na(two_seeds, one_seed):
    out, m = two_seeds
    # the random held-out set has no annotations: object and contact L2 are n/a there
    c = m["prediction"]["random"]["improvement_pct"]["curious"]["10"]
    assert c["object_l2"]["verdict"] == c["contact_l2"]["verdict"] == "n/a"
    assert c["object_l2"]["mean"] is None
    assert m["prediction"]["random"]["arms"]["curious"]["10"]["object_l2"] is None
    # disagreement has no object pixels on `task`
    assert m["prediction"]["task"]["improvement_pct"]["disagreement"]["5"]["object_l2"]["verdict"] == "n/a"
    assert m["prediction"]["task"]["improvement_pct"]["curious"]["5"]["object_l2"]["verdict"] != "n/a"
    report = (out / "report.md").read_text()
    assert "| curious | 10 | n/a | n/a | n/a | n/a |" in report
    # no calibration, oracle, compute or domain-A files: the one-seed report says n/a and does not fail
    out1, m1 = one_seed
    assert m1["oracle"]["pretrained"] is None and m1["domain_a"] is None and m1["control"]["calibration"] is None
    assert all(v is None for v in m1["compute"]["arms"].values())
    r1 = (out1 / "report.md").read_text()
    assert "Calibration: n/a" in r1 and "No domain-A held-out evaluation was written: n/a." in r1
    # no object positions in the one-seed datasets: displacement n/a, and the report says why
    assert m1["exploration"]["arms"]["random"]["object_displacement"] is None
    assert "do not record object positions" in r1


def test_control_oracle_compute_and_domain_a_come_from_the_files(two_seeds):
    out, m = two_seeds
    n = max(NS)
    runs = {arm: [json.loads(layout.control_file(out, s, arm, n).read_text()) for s in (0, 1)] for arm in ARMS}
    for arm in PLANNING_ARMS:
        dist = [
            100 * (r["mean_final_distance"] - a["mean_final_distance"]) / r["mean_final_distance"]
            for r, a in zip(runs["random"], runs[arm], strict=True)
        ]
        c = m["control"]["vs_random"][arm]["final_distance_pct"]
        assert c["mean"] == pytest.approx(np.mean(dist))
        success = [
            100 * (a["success_rate"] - r["success_rate"]) for r, a in zip(runs["random"], runs[arm], strict=True)
        ]
        assert m["control"]["vs_random"][arm]["success_pp"]["mean"] == pytest.approx(np.mean(success))
    assert m["control"]["calibration"]["distance_m"] == 0.04
    assert m["oracle"]["online_last_pooled"]["mean"] == pytest.approx(0.35)
    assert m["oracle"]["online_last_pooled"]["se"] == pytest.approx(0.05)
    assert m["oracle"]["pretrained"]["rho"]["mean"] == pytest.approx(0.05)
    assert m["compute"]["disagreement_over_curious"]["flops_per_replan"] == pytest.approx(4.0)
    assert m["compute"]["disagreement_over_curious"]["planning_s_per_replan"] == pytest.approx(3.0)
    assert m["compute"]["arms"]["curious_online"]["refit_s"] == pytest.approx(30.0)
    da = json.loads(layout.domain_a_eval(out).read_text())
    assert m["domain_a"]["model_over_copy_last"] == pytest.approx(da["l2"] / da["copy_last_frame_l2"])
    assert m["budgets_equal"] is True


def test_exploration_uses_the_columns(two_seeds):
    _, m = two_seeds
    e = m["exploration"]
    assert set(e["arms"]) == set(ARMS)
    # the fixture's curious data grasp far more often than random's
    assert e["vs_random"]["curious"]["grasp_fraction"]["mean"] > 0.15
    # two objects moving 1 cm per step over 10 steps: 2 * 9 * 0.01 m per episode
    assert e["arms"]["random"]["object_displacement"] == pytest.approx(0.18)
    for key in ("visit_entropy", "near_wall", "lost_motion", "contact_fraction", "cells_visited"):
        assert e["arms"]["curious"][key] is not None
    # walls are measured, not claimed: their comparison reads higher / lower, never yes / no
    for arm in PLANNING_ARMS:
        for key in ("near_wall", "lost_motion"):
            assert e["vs_random"][arm][key]["verdict"] in ("higher", "lower", "inconclusive")
    assert e["vs_random"]["curious"]["near_wall"]["verdict"] == "higher"  # the fixture's curious data hug the walls


def test_report_header_states_the_rules(two_seeds):
    out, _ = two_seeds
    report = (out / "report.md").read_text()
    head = report.split("## Setup")[0]
    assert "## Rules fixed before the run" in head
    for phrase in (
        "disjoint from every arm",
        "before any arm collected",
        "never used to choose a setting",
        "validation seed range",
        "exceeds 2 standard errors",
        "inconclusive",
        "across the 2 seeds",
    ):
        assert phrase in head, phrase
    assert "this run: 2 seeds instead of 5; no N = 20, 40." in report
    for h in HELDOUT_SETS:
        assert f"### Held-out set `{h}`" in report
    for section in ("## Exploration", "## Control", "## Oracle check", "## Compute", "## Pretraining on domain A"):
        assert section in report


def test_figures_are_pngs(two_seeds):
    out, m = two_seeds
    paths = [
        m["figures"]["l2_improvement"],
        m["figures"]["coverage"],
        m["figures"]["gripper_force"],
        *m["figures"]["predictions"].values(),
    ]
    assert list(m["figures"]["predictions"]) == list(HELDOUT_SETS[:1])  # the sets that were given examples
    for rel in paths:
        data = (out / rel).read_bytes()
        assert data[:8] == PNG, rel
        assert f"({rel})" in (out / "report.md").read_text()


def test_schema_2_readme_block_renders(two_seeds, tmp_path):
    _, m = two_seeds
    block = readme_results(m)
    for h in HELDOUT_SETS:
        assert f"full-frame L2 lower on held-out `{h}`" in block
    assert "push-to-goal success higher" in block and "visit entropy" in block
    row = next(line for line in block.splitlines() if line.startswith("| full-frame L2 lower on held-out `random`"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == 1 + len(PLANNING_ARMS)
    imp = m["prediction"]["random"]["improvement_pct"]["curious"][str(max(NS))]["l2"]
    assert cells[1].startswith(f"{imp['mean']:+.1f} ± {imp['se']:.1f}%") and "(**yes**)" in cells[1]
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{README_START}\nold\n{README_END}\noutro\n")
    metrics = tmp_path / "metrics.json"
    metrics.write_text(json.dumps(m))
    update_readme(readme, metrics)
    text = readme.read_text()
    assert block.strip() in text and "old" not in text and text.endswith("outro\n")


def test_old_format_metrics_keep_their_rendering():
    """A first-format metrics.json (the two-arm run once committed under docs/results/small)."""
    old = json.loads((FIXTURES / "metrics_schema1.json").read_text())
    assert "schema" not in old
    assert readme_results(old).startswith("From `advcurio-experiment")
    assert "| paper's claim |" in readme_results(old)


def test_gripper_force_histogram_says_no_contact_instead_of_empty_axes(tmp_path, monkeypatch):
    """Arms whose data hold no gripper contact: the figure says so, with a y axis from 0."""
    from lerobot_advcurio.experiments.transfer import figures

    drawn = {}
    real_save = figures._save
    monkeypatch.setattr(figures, "_save", lambda fig, path: drawn.setdefault("fig", fig) and real_save(fig, path))
    out = figures.gripper_force_hist({"random": np.zeros(30), "curious": np.zeros(30)}, tmp_path / "f.png")
    assert out.is_file()
    ax = drawn["fig"].axes[0]
    assert "no gripper contact in any arm's data" in [t.get_text() for t in ax.texts]
    assert ax.get_ylim()[0] == 0
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["random (no contact)", "curious (no contact)"]


def test_the_budget_check_reads_what_each_fine_tune_recorded(tmp_path):
    """The check compares the arms' own train_config.json files: it fails when one arm's fine-tune
    ran other steps or other episodes (the old check compared two copies of the preset's budget)."""
    from lerobot_advcurio.experiments.transfer.report import budget_mismatches, budgets_equal, recorded_budgets

    for arm in ARMS:
        for n in NS:
            _write(layout.finetune_checkpoint(tmp_path, 0, arm, n) / "train_config.json", _train_config(tmp_path, 0, n))
    assert budgets_equal(recorded_budgets(tmp_path, [0], NS))
    n = max(NS)
    _write(
        layout.finetune_checkpoint(tmp_path, 0, "curious", n) / "train_config.json",
        _train_config(tmp_path, 0, n, steps=4),
    )
    wrong = budget_mismatches(recorded_budgets(tmp_path, [0], NS))
    assert wrong and "curious steps=4" in wrong[0], wrong
    cfg = _train_config(tmp_path, 0, n)
    cfg["dataset"]["episodes"] = list(range(1, n + 1))
    _write(layout.finetune_checkpoint(tmp_path, 0, "curious", n) / "train_config.json", cfg)
    assert any("not the first" in line for line in budget_mismatches(recorded_budgets(tmp_path, [0], NS)))
    (layout.finetune_checkpoint(tmp_path, 0, "curious", n) / "train_config.json").unlink()
    assert any("no recorded" in line for line in budget_mismatches(recorded_budgets(tmp_path, [0], NS)))


def test_the_curiosity_checks_describe_the_run_from_its_own_files(tmp_path):
    from lerobot_advcurio.experiments.transfer.curiosity_checks import describe_setting

    assert "not recorded" in describe_setting(tmp_path)
    (tmp_path / "a" / "meta").mkdir(parents=True)
    (tmp_path / "a" / "meta" / "info.json").write_text(json.dumps({"total_episodes": 37}))
    ck = tmp_path / "pretrain" / "checkpoints" / "last" / "pretrained_model"
    ck.mkdir(parents=True)
    config = {
        "steps": 123,
        "batch_size": 4,
        "dataset": {"root": str(tmp_path / "a")},
        "policy": {"cem_samples": 48, "cem_iterations": 3},
    }
    (ck / "train_config.json").write_text(json.dumps(config))
    assert describe_setting(tmp_path) == (
        "37 random domain-A episodes, 123 pretraining steps of batch 4; CEM 48 samples x 3 iterations"
    )


def test_control_has_a_pretrained_only_row(two_seeds, one_seed):
    """The push task also runs with the pretrained model alone, so that "better than random" can be
    told apart from "hurt less by its fine-tune"; runs without it say n/a."""
    out, m = two_seeds
    pre = m["control"]["pretrained"]
    random_rate = m["control"]["arms"]["random"]["success_rate"]
    assert pre["success_rate"] == pytest.approx(0.5)
    assert pre["random_minus_pretrained_pp"]["mean"] == pytest.approx(100 * (random_rate - 0.5))
    report = (out / "report.md").read_text()
    assert "| pretrained only (no fine-tune) | 50" in report
    out1, m1 = one_seed  # written without it
    assert m1["control"]["pretrained"] is None
    assert "| pretrained only (no fine-tune) | n/a" in (out1 / "report.md").read_text()


def test_an_oracle_summary_without_spread_is_none_not_nan():
    """Two tiny replans, one of them degenerate: the SE over one value is undefined. metrics.json
    held NaN there (not JSON, and the finite-metrics check failed on it)."""
    import math

    from lerobot_advcurio.experiments.transfer.report.sections import _oracle_summary

    nan = float("nan")
    summary = {
        "replans": 2,
        "rho": {"mean": 0.3, "se": 0.1, "ci95": [0.1, 0.5], "n": 2},
        "rho_given_motion": {"mean": 0.2, "se": nan, "ci95": [nan, nan], "n": 1},
    }
    out = _oracle_summary(summary)
    assert out["rho"] == summary["rho"]
    assert out["rho_given_motion"] == {"mean": 0.2, "se": None, "ci95": [None, None], "n": 1}
    assert not any(
        isinstance(v, float) and not math.isfinite(v)
        for v in json.loads(json.dumps(out))["rho_given_motion"].values()
        if not isinstance(v, list)
    )
