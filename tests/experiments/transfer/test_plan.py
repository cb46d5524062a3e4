"""The experiment is its design: a plan of stages built from the preset without running anything, arms
as entries. A toy arm added through one entry runs through every stage and reaches metrics.json and
the report's tables with no other change."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lerobot_advcurio.experiments.runner import PlanError, Stage, check_plan
from lerobot_advcurio.experiments.transfer.arms import ARM_ENTRIES, Arm, Collector
from lerobot_advcurio.experiments.transfer.experiment import Experiment, ExperimentConfig


def _stage(name, kind="evaluate", inputs=()):
    return Stage(name, lambda: {}, lambda r: "", kind=kind, inputs=inputs)


def test_a_plan_with_a_repeated_name_an_unknown_kind_or_a_later_input_is_refused():
    check_plan([_stage("a"), _stage("b", inputs=("a",))])
    with pytest.raises(PlanError, match="two stages are named 'a'"):
        check_plan([_stage("a"), _stage("a")])
    with pytest.raises(PlanError, match="has kind 'think'"):
        check_plan([_stage("a", kind="think")])
    with pytest.raises(PlanError, match=r"stage 'a' reads \['b'\], which no earlier stage makes"):
        check_plan([_stage("a", inputs=("b",)), _stage("b")])


@pytest.mark.parametrize(
    ("threads", "omp", "said"), [(1, None, True), (2, None, False), (1, "1", False)], ids=["short", "all", "user"]
)
def test_a_run_that_got_fewer_threads_than_cores_says_so_before_its_first_stage(
    tmp_path, monkeypatch, threads, omp, said
):
    """A run started while other jobs held the cores kept one thread for two hours (the second
    decisive run); nothing said so. Now its first line does, unless the user chose the count."""
    from lerobot_advcurio import threads as threads_module
    from lerobot_advcurio.experiments.runner import StageRunner

    reason = f"{threads} torch thread(s): 1 of 2 cores in use by other processes"
    monkeypatch.setattr(threads_module, "claim", lambda: threads_module.Claim(threads, 2, threads, 1.0, reason))
    if omp:
        monkeypatch.setenv("OMP_NUM_THREADS", omp)
    else:
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    runner = StageRunner(tmp_path, progress=False)
    runner.run([_stage("a")])
    assert runner.log_lines[-1].startswith("[a]")
    assert (
        runner.log_lines[0].startswith("[threads] 1 torch thread(s): 1 of 2 cores in use")
        if said
        else len(runner.log_lines) == 1
    ), runner.log_lines
    if said:
        assert "Ctrl-C" in runner.log_lines[0] and "OMP_NUM_THREADS" in runner.log_lines[0]


@pytest.mark.parametrize("preset", ["tiny", "small"])
def test_every_stage_reads_only_what_earlier_stages_made(preset, tmp_path):
    """Both designs' plans pass the check; every fine-tune reads its arm's collection, every
    evaluation the held-out sets, and the report everything before it."""
    from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment

    for exp in (
        Experiment(ExperimentConfig(preset=preset, output_dir=str(tmp_path / "a"), progress=False)),
        DecisiveExperiment(ExperimentConfig(preset=preset, design="decisive", output_dir=str(tmp_path / "d"))),
    ):
        plan = exp.plan()
        check_plan(plan)
        by_name = {s.name: s for s in plan}
        for s in plan:
            if s.kind == "finetune" and s.seed is not None:
                assert any(i.startswith(f"seed{s.seed}_collect_") for i in s.inputs), s
            if s.kind == "evaluate" and s.seed is not None:
                assert {"heldout_random", "heldout_interaction", "heldout_task"} <= set(s.inputs), s
        assert set(by_name["report"].inputs) == set(by_name) - {"report"}
    assert not (tmp_path / "a").exists() and not (tmp_path / "d").exists()  # building a plan writes nothing


class HoldStill:
    """A toy collection policy: the zero action every step (the arm stays where it starts)."""

    def reset(self, seed=None):
        pass

    def __call__(self, observation):
        return np.zeros(5, dtype=np.float32)


def _still(ex, arm, env, domain, first_episode_seed):
    return Collector(HoldStill(), "still")


def _resume_shared_stages(exp, done: Path) -> list[str]:
    """Put the shared stages (domain A, pretraining, held-out sets, the push task) of the finished
    tiny run ``done`` into ``exp``'s folder, outputs and markers, as a rerun of an interrupted run
    finds them; the names of the stages copied."""
    from lerobot_advcurio.experiments.transfer.plan import shared_stages

    names = []
    for stage in shared_stages(exp):
        top = Path(*stage.output.relative_to(exp.out).parts[:2])  # datasets/<name>, train/<run>, a file
        src, dst = done / top, exp.out / top
        if src.is_dir():
            shutil.copytree(src, dst, symlinks=True)
        else:
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
        (exp.out / "stages").mkdir(parents=True, exist_ok=True)
        shutil.copy2(done / "stages" / f"{stage.name}.json", exp.out / "stages" / f"{stage.name}.json")
        names.append(stage.name)
    return names


@pytest.mark.slow
def test_a_toy_arm_added_as_one_entry_reaches_metrics_and_the_report(tmp_path, tiny_four_arm):
    arms = (ARM_ENTRIES[0], Arm("still", "holds still (a toy arm)", _still))  # random and the toy arm
    out = tmp_path / "toy"
    exp = Experiment(ExperimentConfig(preset="tiny", output_dir=str(out), progress=False), arms=arms)
    stages = exp.planned_stages()
    assert "seed0_collect_still" in stages and "seed0_still_n2_finetune" in stages and "seed0_control_still" in stages
    assert not any("curious" in s for s in stages)  # arms not in the list do not run
    assert "pretrain_ensemble" not in stages  # no arm plans with the ensemble: it is not trained
    # the stages every arm list shares are the session's tiny run's (made once); the arms' run here
    shared = _resume_shared_stages(exp, tiny_four_arm[0])
    assert {"collect_a", "pretrain", "heldout_random", "calibrate_control"} <= set(shared)
    exp.run()
    assert all(any(line.startswith(f"[{name}] done earlier") for line in exp.runner.log_lines) for name in shared)

    m = json.loads((out / "metrics.json").read_text())
    assert m["arms"] == ["random", "still"]
    assert json.loads((out / "settings.json").read_text())["arms"] == m["arms"]
    for heldout in m["heldout_sets"]:
        assert set(m["prediction"][heldout]["arms"]) == set(m["arms"])
        assert set(m["prediction"][heldout]["improvement_pct"]) == {"still"}
    assert set(m["control"]["arms"]) == set(m["arms"]) and "still" in m["control"]["vs_random"]
    assert "still" in m["exploration"]["vs_random"] and m["budgets"]["still"] == m["budgets"]["random"]
    assert m["budgets_equal"] is True and m["budget_mismatches"] == []
    report = (out / "report.md").read_text()
    assert "| metric | random | still |" in report  # the exploration table
    assert "| metric | still − random | verdict |" in report
