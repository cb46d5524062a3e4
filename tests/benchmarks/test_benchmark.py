"""advcurio-benchmark's measurement helpers: variants a goal compares are timed in turn."""

import json
import re
import time

import pytest
import torch

from lerobot_advcurio.benchmarks import suite
from lerobot_advcurio.cli import benchmark
from lerobot_advcurio.policy.configuration_advcurio import native_cpu_bf16


def test_variants_are_timed_round_by_round_and_ratios_are_paired():
    calls = []
    times = suite._interleaved_times({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, 3)
    assert calls == ["a", "b"] * 3  # in turn, not all of a then all of b
    assert set(times) == {"a", "b"} and all(len(t) == 3 and min(t) >= 0 for t in times.values())
    # a drift that slows both variants in round 2 cancels in the paired ratio
    assert suite._paired_ratio([2.0, 4.0, 2.2], [1.0, 2.0, 1.0]) == 2.0


def test_machine_record_says_what_timings_depend_on():
    machine = suite._machine()
    assert {"cpu_model", "cpu_capability", "native_cpu_bf16", "torch", "cpus"} <= set(machine)
    assert isinstance(machine["native_cpu_bf16"], bool) and machine["cpu_model"]


def test_planning_precisions_skip_emulated_bf16_and_reject_unknown_names():
    cpu = torch.device("cpu")
    auto = suite._precisions(suite.BenchmarkConfig(), cpu)
    assert auto == (("fp32", "bf16", "bf16_channels_last") if native_cpu_bf16() else ("fp32",))
    assert suite._precisions(suite.BenchmarkConfig(precisions="fp32,bf16"), cpu) == ("fp32", "bf16")
    with pytest.raises(ValueError, match="precisions"):
        suite.run(suite.BenchmarkConfig(only="planning", precisions="fp8"))


def test_cli_env_section_writes_the_machine_record_and_positive_numbers(tmp_path, capsys):
    out = tmp_path / "bench" / "b.json"  # the parent folder is created
    benchmark.main(["--only=env", "--env_episodes=1", f"--output={out}"])  # returns: exit status 0
    results = json.loads(out.read_text())
    assert set(results) == {"machine", "env"}  # only the chosen section ran
    assert {"cpu_model", "cpu_capability", "native_cpu_bf16", "torch", "cpus"} <= set(results["machine"])
    env = results["env"]
    assert set(env) == {
        "steps",
        "steps_per_s",
        "steps_per_s_without_resets",
        "reset_ms",
        "render_ms",
        "goal_steps_per_s",
    }
    assert env["steps"] == 30  # 1 episode x the env's 30 steps
    for key in ("steps_per_s", "steps_per_s_without_resets", "reset_ms", "render_ms"):
        assert isinstance(env[key], float) and env[key] > 0, (key, env[key])
    assert env["steps_per_s_without_resets"] >= env["steps_per_s"]  # the same steps in less time
    printed = capsys.readouterr().out
    # a short table, met or not per goal; the figures only in --output (it printed ~130 lines of JSON twice)
    assert printed.startswith("[env] done in ") and "{" not in printed
    assert "env  sim steps/s (resets included)" in printed
    assert "1 of 1 goals met" in printed or "0 of 1 goals met" in printed
    assert f"every figure and the machine: {out}" in printed


def test_the_goal_table_says_met_or_not_per_goal():
    from lerobot_advcurio.benchmarks.goals import goal_rows, goal_table

    results = {
        "env": {"steps_per_s": 250.0, "goal_steps_per_s": 300},
        "contended": {"ratio": 0.45, "goal_ratio": 0.4},
        "rollout": {"goal_ratio": 1.0, "sync": {"ratio": 0.69}, "rtc": {"ratio": 1.0}},
        "train": {
            "tiny": {
                "time_ratio": 1.3,
                "memory_ratio": 1.4,
                "goal_ratio": 1.35,
                "of_matmul": 0.12,
                "goal_of_matmul": 0.3,
            },
            "small": {
                "time_ratio": 1.2,
                "memory_ratio": 1.3,
                "goal_ratio": 1.35,
                "of_matmul": 0.65,
                "goal_of_matmul": 0.6,
            },
        },
    }
    met = {r["goal"]: r["met"] for r in goal_rows(results)}
    assert met == {
        "sim steps/s (resets included)": False,
        "each of two trainings / one alone": True,
        "sync: frames / commanded": False,
        "rtc: frames / commanded": True,
        "tiny: L1 + GAN / L1 only, time": True,
        "tiny: L1 + GAN / L1 only, memory": False,
        "small: L1 + GAN / L1 only, time": True,
        "small: L1 + GAN / L1 only, memory": True,
        "tiny: training step GFLOP/s / fp32 matmul": False,
        "small: training step GFLOP/s / fp32 matmul": True,
    }
    table = goal_table(results)
    assert table.endswith("6 of 10 goals met")
    # each target says which way is better
    assert re.search(r"env  sim steps/s \(resets included\) +250 +>= 300 +NO", table), table
    assert re.search(r"tiny: L1 \+ GAN / L1 only, time +1\.3 +<= 1\.35 +yes", table), table


def test_cli_unknown_section_exits_2_with_one_line_naming_the_valid_ones(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        benchmark.main(["--only=env,gpu", f"--output={tmp_path / 'b.json'}"])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert err.count("\n") == 0, err
    assert err.startswith("advcurio-benchmark: error: unknown benchmark section(s) ['gpu']"), err
    assert "valid are env, collect, train, planning" in err
    assert captured.out == "" and list(tmp_path.iterdir()) == []  # failed before any section ran or wrote


@pytest.mark.parametrize("flag", ["--env_episodes=0", "--collect_episodes=-1", "--repeats=0"])
def test_cli_counts_below_one_exit_2_before_any_section(tmp_path, capsys, flag):
    with pytest.raises(SystemExit) as exc:
        benchmark.main(["--only=env", flag, f"--output={tmp_path / 'b.json'}"])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    name, value = flag[2:].split("=")
    assert captured.err.strip() == f"advcurio-benchmark: error: --{name} must be >= 1, got {value}"
    assert captured.out == "" and list(tmp_path.iterdir()) == []


def test_compute_meter_counts_the_outermost_call_into_the_running_stage():
    """The experiment section's overhead = stage wall time - metered compute: a metered call inside
    another (a predictor forward inside a training step) must not count twice."""
    _ComputeMeter = suite._ComputeMeter

    meter = _ComputeMeter()
    inner = meter.wrap(lambda: time.sleep(0.05), "rollouts")
    outer = meter.wrap(lambda: (inner(), time.sleep(0.05)), "train_steps")
    outer()  # no stage running: not counted
    assert meter.seconds == {}
    meter.current = "seed0_random_n1_finetune"
    outer()
    inner()
    got = meter.seconds["seed0_random_n1_finetune"]
    assert set(got) == {"train_steps", "rollouts"}
    assert 0.1 <= got["train_steps"] < 0.2 and 0.05 <= got["rollouts"] < 0.1
    kinds = {
        "collect_a": "collect_random",
        "heldout_random": "collect_random",
        "heldout_interaction": "collect_random",
        "heldout_a": "collect_random",
        "seed0_collect_random": "collect_random",
        "heldout_task": "collect_planning",
        "seed0_collect_curious": "collect_planning",
        "seed0_collect_curious_online": "collect_planning",
        "seed0_collect_disagreement": "collect_planning",
        "pretrain": "pretrain",
        "pretrain_ensemble": "pretrain",
        "seed0_curious_online_n2_finetune": "finetune",
        "evaluate_pretrained": "evaluate",
        "evaluate_domain_a": "evaluate",
        "seed0_random_n1_evaluate": "evaluate",
        "calibrate_control": "control",
        "seed0_control_curious": "control",
        "oracle_pretrained": "oracle",
        "seed0_oracle_online": "oracle",
        "report": "report",
    }
    # the kinds come from the tiny experiment's plan (nothing is run)
    from lerobot_advcurio.experiments.transfer.experiment import Experiment, ExperimentConfig

    plan = Experiment(ExperimentConfig(preset="tiny", output_dir="unused", progress=False)).plan()
    assert {s.name: s.kind for s in plan if s.name in kinds} == kinds
