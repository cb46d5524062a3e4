"""The decisive design: pre-registration, a budget chosen on validation data, sanity row first,
primary verdict by the t interval, resume, and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fixture_paths import ROOT

from lerobot_advcurio.experiments.transfer.decisive import choose_budget
from lerobot_advcurio.experiments.transfer.experiment import ExperimentConfig, ExperimentError
from lerobot_advcurio.experiments.transfer.presets import DESIGNS, DecisiveDesign


def test_the_budget_is_the_smallest_after_which_more_steps_stop_helping():
    assert choose_budget({25: 1.0, 50: 0.9, 100: 0.895, 200: 0.80}, 0.01) == 50  # 100 gains < 1 %
    assert choose_budget({25: 1.0, 50: 0.9, 100: 0.8}, 0.01) == 100  # every step helps: the largest
    assert choose_budget({25: 1.0, 50: 1.01}, 0.01) == 25  # more steps hurt: the smallest


def test_designs_are_checked():
    with pytest.raises(ExperimentError):
        DecisiveDesign(n=0, budget_grid=(10,))
    with pytest.raises(ExperimentError):
        DecisiveDesign(n=5, budget_grid=(50, 25))
    assert {"tiny", "quick", "small"} <= set(DESIGNS)


def _main(argv, capsys):
    from lerobot_advcurio.cli.experiment import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    return e.value.code, capsys.readouterr().err.strip()


def test_bad_designs_are_one_line_errors(tmp_path, capsys):
    code, err = _main(["--design=bogus", f"--output_dir={tmp_path / 'x'}"], capsys)
    assert code == 2 and err.count("\n") == 0 and "--design must be arms, decisive or models" in err
    code, err = _main(["--design=decisive", "--preset=paper", f"--output_dir={tmp_path / 'x'}"], capsys)
    assert code == 2 and "no design for preset 'paper'" in err
    code, err = _main(["--preregistration=p.md", f"--output_dir={tmp_path / 'x'}"], capsys)
    assert code == 2 and "needs --design=decisive" in err
    assert not (tmp_path / "x").exists()  # nothing written


def test_the_preregistration_names_endpoint_rule_seeds_budgets_and_command(tmp_path, capsys):
    from lerobot_advcurio.cli.experiment import main

    path = tmp_path / "pre" / "preregistration.md"
    main(
        [
            "--design=decisive",
            "--preset=small",
            "--seeds=[0,1,2]",
            f"--output_dir={tmp_path / 'run'}",
            f"--preregistration={path}",
        ]
    )
    text = path.read_text()
    assert "N = 2 episodes" in text and "t = 4.303 at 2 df" in text and "upper bound < +3 %" in text
    assert "**Seeds**: [0, 1, 2]" in text and "grid [25, 50, 100]" in text and "learning rate constant" in text
    assert f"--output_dir={tmp_path / 'run'}" in text and "--seeds=[0,1,2]" in text
    assert not (tmp_path / "run").exists()  # writing the pre-registration runs nothing


@pytest.mark.slow
def test_the_tiny_decisive_run_reports_preregistration_sanity_and_primary_in_that_order(decisive_tiny):
    _, out = decisive_tiny
    m = json.loads((out / "metrics.json").read_text())
    assert m["schema"] == "decisive-1" and m["seeds"] == [0, 1]
    assert m["budget"]["steps"] in DESIGNS["tiny"].budget_grid
    for key in ("sanity", "primary"):
        assert m[key]["n"] == 2 and m[key]["verdict"] in ("yes", "no", "inconclusive")
        assert m[key]["t"] == pytest.approx(12.706, abs=1e-3)  # 1 df
    assert set(m["secondary"]["rows"]) == {"random", "interaction", "task"}
    report = (out / "report.md").read_text()
    order = [report.index(h) for h in ("## Pre-registration", "## Sanity", "## Primary", "## Secondary")]
    assert order == sorted(order)
    assert (out / "preregistration.md").read_text().strip() in report
    assert (out / "figures" / "primary.png").stat().st_size > 0


@pytest.mark.slow
def test_the_budget_is_chosen_before_any_fine_tune_meets_a_heldout_set(decisive_tiny):
    _, out = decisive_tiny
    marks = {p.stem: p.stat().st_mtime_ns for p in (out / "stages").glob("*.json")}
    evaluations = [t for name, t in marks.items() if name.startswith("seed") and name.endswith("_evaluate")]
    assert evaluations and marks["choose_budget"] < min(evaluations)
    steps = json.loads((out / "budget.json").read_text())["steps"]
    for run in ("random_n", "random_2n", "curious_n"):  # every run trained with the chosen budget
        config = out / "seed_0" / "train" / run / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        assert json.loads(config.read_text())["steps"] == steps


@pytest.mark.slow
def test_a_rerun_resumes_and_another_preregistration_is_refused(decisive_tiny, capsys):
    from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment

    cfg, out = decisive_tiny
    before = json.loads((out / "metrics.json").read_text())
    marker = Path(out / "stages" / "report.json")
    marker.unlink()  # only the report runs again
    DecisiveExperiment(cfg).run()
    after = json.loads((out / "metrics.json").read_text())
    assert {k: v for k, v in after.items() if k != "timings_s"} == {k: v for k, v in before.items() if k != "timings_s"}
    other = ExperimentConfig(preset="tiny", design="decisive", seeds=[0, 2], output_dir=str(out), progress=False)
    with pytest.raises(ExperimentError, match="pre-registers another run|other settings"):
        DecisiveExperiment(other).run()


def _committed_endpoint_sd(source: str) -> float:
    """The per-seed SD of the endpoint (curious vs random at N = 10, the three held-out sets
    averaged) in the committed run ``docs/results/<source>``, recomputed from its metrics.json."""
    import statistics

    m = json.loads((ROOT / "docs" / "results" / source / "metrics.json").read_text())
    sets = ("random", "interaction", "task")
    if source == "small":  # the four-arm run
        per_set = [m["prediction"][h]["improvement_pct"]["curious"]["10"]["l2"]["per_seed"] for h in sets]
        averaged = [sum(v) / 3 for v in zip(*per_set, strict=True)]
    else:  # a decisive run: its per-seed L2
        averaged = [
            sum(100 * (r["random_n"][h] - r["curious_n"][h]) / r["random_n"][h] for h in sets) / 3
            for r in m["l2"].values()
        ]
    return statistics.stdev(averaged)


def test_the_power_calculation_uses_the_spread_of_the_committed_run():
    """Each design's assumed SD is the one its source run measured (recomputed here, so it cannot
    drift from the file)."""
    for name in ("quick", "small"):
        design = DESIGNS[name]
        assert design.assumed_sd_pct == pytest.approx(_committed_endpoint_sd(design.sd_source), abs=0.005), name
    # the recomputation is the decisive report's own: its primary row's SD
    m = json.loads((ROOT / "docs/results/decisive_small/metrics.json").read_text())
    assert _committed_endpoint_sd("decisive_small") == pytest.approx(m["primary"]["sd"], rel=1e-9)


def test_the_docs_preset_table_is_the_code_s():
    """docs/cli.md's preset table is rendered from the presets (it said 200 episodes / 1000 steps /
    N 5, 10, 20 / 3 seeds for a `small` of 150 / 600 / 5, 10 / 5 seeds)."""
    from lerobot_advcurio.experiments.results_io import read_block
    from lerobot_advcurio.experiments.transfer.presets import PRESET_TABLE_END, PRESET_TABLE_START, preset_table

    docs = ROOT / "docs" / "cli.md"
    assert read_block(docs, PRESET_TABLE_START, PRESET_TABLE_END) == preset_table()


def test_readme_decisive_block_is_the_rendering_of_the_committed_metrics():
    from lerobot_advcurio.experiments.results_io import read_block
    from lerobot_advcurio.experiments.transfer.report.decisive import README_END, README_START, readme_block

    root = ROOT
    metrics = json.loads((root / "docs" / "results" / "decisive_small3" / "metrics.json").read_text())
    assert read_block(root / "README.md", README_START, README_END) == readme_block(metrics).strip()
    # the committed runs are the pre-registered ones: each folder's pre-registration opens its report
    for run in ("decisive_small", "decisive_small2", "decisive_small3"):
        prereg = (root / "docs" / "results" / run / "preregistration.md").read_text()
        report = (root / "docs" / "results" / run / "report.md").read_text()
        assert prereg.split("\n\nSizing")[0].split("\n\nWhy N = 2")[0].strip() in report


def _listing(root):
    """Every file with its size, but the folder's lock (which every run of the folder takes)."""
    return sorted((str(p.relative_to(root)), p.stat().st_size) for p in root.rglob("*") if p.name != ".lock")


@pytest.mark.parametrize(
    ("first", "second", "phrase"),
    [
        ("arms", "decisive", "holds a --design=arms run (preset tiny); this is a --design=decisive run"),
        ("decisive", "arms", "holds a --design=decisive run"),
        ("decisive", "models", "holds a --design=decisive run"),
    ],
)
def test_a_folder_holds_one_design_and_another_is_refused_before_anything_is_written(
    tmp_path, capsys, first, second, phrase
):
    from lerobot_advcurio.cli import experiment as cli
    from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment
    from lerobot_advcurio.experiments.transfer.experiment import Experiment

    out = tmp_path / "run"
    cfg = ExperimentConfig(preset="tiny", design=first, output_dir=str(out), progress=False)
    (DecisiveExperiment(cfg) if first == "decisive" else Experiment(cfg)).prepare()  # the folder a first run starts
    before = _listing(out)
    with pytest.raises(SystemExit) as exc:
        cli.main([f"--design={second}", "--preset=tiny", f"--output_dir={out}", "--progress=false"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert phrase in err and "use another --output_dir" in err and "\n" not in err
    assert _listing(out) == before
