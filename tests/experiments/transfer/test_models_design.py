"""The model-level design (``--design=models``): every pretrained model a unit, held-out sets made
without a model, the analysis read only from unit files."""

from __future__ import annotations

import hashlib
import json
import statistics
from pathlib import Path

import pytest

from lerobot_advcurio.cli import experiment as cli
from lerobot_advcurio.experiments.transfer.models import MODELS_DESIGNS, ModelsExperiment
from lerobot_advcurio.experiments.transfer.presets import ExperimentConfig, ExperimentError
from lerobot_advcurio.experiments.transfer.report.decisive import per_seed
from lerobot_advcurio.experiments.transfer.report.models import build_models_metrics, variance_components

REPO = Path(__file__).resolve().parents[3]
VALIDATION_MODEL_SEED = 2000  # tools/budget_study.py


def _files(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in root.rglob("*") if p.is_file()
    }


@pytest.mark.slow
def test_two_tiny_models_run_as_units_with_one_task_set_and_a_model_level_report(tmp_path, capsys):
    out = tmp_path / "models"
    cli.main(["--design=models", "--preset=tiny", f"--output_dir={out}", "--progress=false"])
    design = MODELS_DESIGNS["tiny"]
    units = {ps: json.loads((out / "unit_results" / f"model_{ps}.json").read_text()) for ps in design.pretrain_seeds}
    # the held-out sets are the same bytes whichever model ran the unit (the task set included)
    for heldout in ("heldout_random", "heldout_interaction", "heldout_task"):
        a, b = (_files(out / "units" / f"model_{ps}" / "datasets" / heldout) for ps in design.pretrain_seeds)
        assert a and a == b, heldout
    # ... and the models differ: the comparison could fail
    fingerprints = [u["fingerprint_pretrained_l2"]["random"] for u in units.values()]
    assert fingerprints[0] != fingerprints[1]
    for k, (ps, u) in enumerate(units.items()):
        assert u["pretrain_seed"] == ps and u["seeds"] == design.seeds(k)
        prov = u["provenance"]
        assert prov["commit"] and prov["cpu_model"] and prov["torch"] and prov["lerobot"]
        assert prov["train_threads"] == [design.train_threads] and prov["pretrain_seed"] == ps
        train_config = out / "units" / f"model_{ps}" / "train" / "pretrain" / "checkpoints" / "last"
        assert json.loads((train_config / "pretrained_model" / "train_config.json").read_text())["seed"] == ps
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["schema"] == "models-1" and metrics["models"] == list(design.pretrain_seeds)
    assert metrics["primary"]["mean"] == pytest.approx(statistics.fmean(u["model_mean"] for u in units.values()))
    report = (out / "report.md").read_text()
    assert report.splitlines()[2].startswith("**Primary**") and "sigma_between" in report
    assert "| 2001 |" in report and "| 2002 |" in report
    assert (out / "preregistration.md").read_text().strip() in report
    # a rerun runs nothing again; one unit alone reads its committed file
    capsys.readouterr()
    cli.main(["--design=models", "--preset=tiny", f"--output_dir={out}", "--progress=false", "--units=[2002]"])
    assert "[model 2002] done earlier" in capsys.readouterr().out


def test_the_designs_variance_components_recompute_from_the_committed_runs():
    for design in MODELS_DESIGNS.values():
        groups = []
        for run in design.sd_sources:
            metrics = json.loads((REPO / "docs" / "results" / run / "metrics.json").read_text())
            groups.append(per_seed(metrics["l2"], "random_n", "curious_n"))
        c = variance_components(groups)
        assert c["sigma_between"] == pytest.approx(design.sigma_between_pct, abs=0.005)
        assert c["sigma_within"] == pytest.approx(design.sigma_within_pct, abs=0.005)


def test_variance_components_find_the_spread_they_were_given():
    within = [-1.0, 0.0, 1.0]  # sd 1 within every model
    groups = [[mu + w for w in within] for mu in (0.0, 2.0, 4.0, 6.0)]  # model means sd 2.58
    c = variance_components(groups)
    assert c["sigma_within"] == pytest.approx(1.0)
    assert c["sigma_between"] ** 2 == pytest.approx(statistics.variance([0, 2, 4, 6]) - 1.0 / 3)
    assert variance_components([[1.0, 2.0], [1.5, 1.5]])["sigma_between"] == 0.0  # negative estimate: 0


def _unit(ps: int, endpoints: list[float], rho: float) -> dict:
    return {
        "schema": "models-unit-1",
        "pretrain_seed": ps,
        "seeds": list(range(len(endpoints))),
        "endpoint_per_seed": endpoints,
        "sanity_per_seed": [5.0 + e / 10 for e in endpoints],
        "per_set_per_seed": dict.fromkeys(("random", "interaction", "task"), endpoints),
        "model_mean": statistics.fmean(endpoints),
        "oracle_rho": rho,
        "fingerprint_pretrained_l2": {"random": 0.01},
        "budget_steps": 50,
        "provenance": {"commit": "abc", "cpu_model": "cpu", "events": []},
    }


def test_the_primary_is_over_model_means_not_over_seeds():
    design = {"unit": {"margin_pct": 3.0}}
    # four models of three seeds each, consistent within and disagreeing between: the interval counts
    # the four model means (3 df), not the twelve seeds
    means, rhos = (9, -3, 8, -2), (0.2, -0.1, 0.1, 0.0)
    units = [
        _unit(2001 + k, [mu - 0.1, mu, mu + 0.1], rho) for k, (mu, rho) in enumerate(zip(means, rhos, strict=True))
    ]
    m = build_models_metrics(design, units)
    assert m["primary"]["n"] == 4 and m["primary"]["mean"] == pytest.approx(3.0)
    assert m["primary"]["verdict"] == "inconclusive"
    assert m["positive_models"] == 2
    assert m["secondary"]["rows"]["oracle_rho_vs_gain"]["rho"] == pytest.approx(1.0)
    assert all("p_holm" in r for r in m["secondary"]["rows"].values())


@pytest.mark.parametrize(("budget", "short"), [(60, True), (150, False)])
def test_the_report_says_whether_the_budget_leaves_n_short_of_its_best_and_where_the_units_ran(budget, short):
    from lerobot_advcurio.experiments.transfer.report.models import report_lines

    design = {"unit": {"margin_pct": 3.0, "budget_steps": budget, "budget_source": "study.json"}}
    study = {"best_n_steps": 120, "best_2n_steps": 110, "near_min_rule": "within 1 % of the minimum"}
    units = [_unit(2001 + k, [1.0 + k, 2.0, 3.0], 0.1 * k) for k in range(3)]
    units[2]["provenance"] = {**units[2]["provenance"], "cpu_model": "other cpu", "cpu_flags": ["avx2"]}
    m = build_models_metrics(design, units, budget_study=study)
    assert m["budget_check"]["n_short_of_its_best"] is short
    text = "\n".join(report_lines(m, planned_models=3))
    assert ("is not the N arm overfitting" in text) is short and ("partly measures N overfitting" in text) is not short
    assert "lowest at 120 steps" in text
    assert "ran on 2 machine classes" in text and "units 2001, 2002" in text and "other cpu (avx2)" in text
    assert build_models_metrics(design, units[:2])["budget_check"] is None  # no study: no claim


@pytest.mark.parametrize(
    ("flags", "phrase"),
    [
        (["--units=[7]"], "are not models of this design"),
        (["--seeds=[1]"], "drop --seeds"),
        (["--train_threads=1"], "fixes the threads and pretraining seeds itself"),
        (["--preset=quick"], "no design for preset"),
    ],
)
def test_bad_model_level_flags_are_one_line_errors(tmp_path, capsys, flags, phrase):
    argv = ["--design=models", "--preset=tiny", f"--output_dir={tmp_path / 'x'}", *flags]
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert phrase in err and "\n" not in err
    assert not (tmp_path / "x").exists()


def test_units_need_the_model_level_design(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["--preset=tiny", f"--output_dir={tmp_path / 'x'}", "--units=[2001]"])
    assert "--units needs --design=models" in capsys.readouterr().err


def test_a_model_level_design_refuses_seeds_that_reach_the_push_task_scenes():
    design = MODELS_DESIGNS["tiny"]
    with pytest.raises(ExperimentError, match="keep them below 600"):
        type(design)(**{**design.__dict__, "first_seed": 598})


def test_the_preregistration_names_every_model_seed_and_the_size():
    text = ModelsExperiment(ExperimentConfig(preset="tiny", design="models", output_dir="unused")).preregistration()
    for k, ps in enumerate(MODELS_DESIGNS["tiny"].pretrain_seeds):
        assert f"{ps}: seeds {MODELS_DESIGNS['tiny'].seeds(k)}" in text
    assert "expected half-width" in text and "one degree of freedom" in text and "**Command**" in text


def test_the_small_designs_budget_is_the_committed_validation_studys_and_not_at_its_grid_end():
    design = MODELS_DESIGNS["small"]
    study = json.loads((REPO / design.unit.budget_source).read_text())
    curve = {int(k): v for k, v in study["mean_curve_n"].items()}
    near_min = min(s for s in curve if curve[s] <= 1.01 * min(curve.values()))
    assert design.unit.budget_steps == study["near_min_steps"] == near_min
    assert min(curve) < near_min < max(curve)
    assert design.last_seed < 600 and len(design.pretrain_seeds) == 16
    assert VALIDATION_MODEL_SEED not in design.pretrain_seeds  # the study's model is not a unit


def test_the_analysis_of_committed_units_reads_only_the_unit_files(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("write_results", REPO / "tools" / "write_results.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    (tmp_path / "units").mkdir()
    for k, ps in enumerate(MODELS_DESIGNS["tiny"].pretrain_seeds):
        (tmp_path / "units" / f"model_{ps}.json").write_text(json.dumps(_unit(ps, [1.0 + k, 2.0 + k], 0.1 * k)))
    readme = (REPO / "README.md").read_bytes()
    assert tool.main(["models", "tiny", str(tmp_path)]) == 0
    assert (REPO / "README.md").read_bytes() == readme  # a folder outside docs/results leaves the README alone
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["models"] == [2001, 2002] and metrics["primary"]["mean"] == pytest.approx(2.0)  # (1.5 + 2.5) / 2
    (tmp_path / "units" / "model_9.json").write_text(json.dumps(_unit(9, [1.0], 0.0)))
    with pytest.raises(ExperimentError, match="is not a unit of this design"):
        tool.main(["models", "tiny", str(tmp_path)])


def test_the_readme_block_renders_the_model_level_metrics_and_says_an_early_stop():
    from lerobot_advcurio.experiments.transfer.report.models import readme_block

    design = {"unit": {"margin_pct": 3.0, "budget_steps": 60, "budget_source": "s.json", "n": 2}}
    units = [_unit(2001 + k, [1.0 + k, 2.0, 3.0 + k], 0.1 * k) for k in range(4)]
    m = build_models_metrics(design, units)
    block = readme_block(m, planned_models=4)
    p = m["primary"]
    assert f"{p['mean']:+.2f} % (95 % CI {p['low']:+.2f} .. {p['high']:+.2f}" in block
    assert f"**{p['verdict']}**" in block and "then over 4 models, fine-tuned 60 steps" in block
    assert f"sigma_between {m['variance_components']['sigma_between']:.2f} %" in block
    assert "early stop" not in block and "early stop" in readme_block(m, planned_models=16)
    # the primary is evidence only where the sanity row says yes (the pre-registered rule)
    assert ("Not evidence" in block) is (m["sanity"]["verdict"] != "yes")
    m["sanity"]["verdict"] = "inconclusive"
    from lerobot_advcurio.experiments.transfer.report.models import report_lines

    assert "Not evidence" in readme_block(m, 4) and "**Not evidence:**" in "\n".join(report_lines(m, 4))
    m["sanity"]["verdict"] = "yes"
    assert "Not evidence" not in readme_block(m, 4) + "\n".join(report_lines(m, 4))
    ROOT_README = REPO / "README.md"
    from lerobot_advcurio.experiments.results_io import read_block
    from lerobot_advcurio.experiments.transfer.report.models import README_END, README_START

    committed = REPO / "docs" / "results" / "models_small" / "metrics.json"
    if README_START in ROOT_README.read_text():  # the committed run's block is its metrics' rendering
        metrics = json.loads(committed.read_text())
        assert read_block(ROOT_README, README_START, README_END) == readme_block(metrics, 16).strip()
