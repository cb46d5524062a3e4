"""``advcurio-benchmark``: the project's speed goals, measured in one run on this machine.

Examples::

    advcurio-benchmark                       # everything
    advcurio-benchmark --only=env --output=outputs/bench.json

Prints one row per speed goal (measured, target, met) and writes every figure to ``--output``.
The sections and their goals: :mod:`lerobot_advcurio.benchmarks.suite`.
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_advcurio.benchmarks.goals import goal_table
from lerobot_advcurio.benchmarks.suite import BenchmarkConfig, run
from lerobot_advcurio.cli._cli import fail, parse


def main(argv: list[str] | None = None) -> None:
    cfg = parse(BenchmarkConfig, "advcurio-benchmark", argv)
    try:
        results = run(cfg)
    except ValueError as e:
        fail("advcurio-benchmark", str(e))
    print(goal_table(results))
    if cfg.output:
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.output).write_text(json.dumps(results, indent=2))
        print(f"every figure and the machine: {cfg.output}")
    else:
        print("pass --output=FILE.json to keep every figure and the machine record")


if __name__ == "__main__":
    main()
