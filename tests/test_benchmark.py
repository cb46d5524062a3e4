"""advcurio-benchmark's measurement helpers: variants a goal compares are timed in turn."""

import pytest
import torch

from lerobot_advcurio.policy.configuration_advcurio import native_cpu_bf16
from lerobot_advcurio.scripts import benchmark


def test_variants_are_timed_round_by_round_and_ratios_are_paired():
    calls = []
    times = benchmark._interleaved_times({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, 3)
    assert calls == ["a", "b"] * 3  # in turn, not all of a then all of b
    assert set(times) == {"a", "b"} and all(len(t) == 3 and min(t) >= 0 for t in times.values())
    # a drift that slows both variants in round 2 cancels in the paired ratio
    assert benchmark._paired_ratio([2.0, 4.0, 2.2], [1.0, 2.0, 1.0]) == 2.0


def test_machine_record_says_what_timings_depend_on():
    machine = benchmark._machine()
    assert {"cpu_model", "cpu_capability", "native_cpu_bf16", "torch", "cpus"} <= set(machine)
    assert isinstance(machine["native_cpu_bf16"], bool) and machine["cpu_model"]


def test_planning_precisions_skip_emulated_bf16_and_reject_unknown_names():
    cpu = torch.device("cpu")
    auto = benchmark._precisions(benchmark.BenchmarkConfig(), cpu)
    assert auto == (("fp32", "bf16", "bf16_channels_last") if native_cpu_bf16() else ("fp32",))
    assert benchmark._precisions(benchmark.BenchmarkConfig(precisions="fp32,bf16"), cpu) == ("fp32", "bf16")
    with pytest.raises(ValueError, match="precisions"):
        benchmark.run(benchmark.BenchmarkConfig(only="planning", precisions="fp8"))
