"""``advcurio-state-experiment``: methods x ensemble sizes x seeds on HalfCheetah and the ant maze,
with ``report.md``, ``metrics.json`` and ``figures/``.

Examples::

    advcurio-state-experiment --preset=tiny --output_dir=outputs/state_tiny        # minutes
    advcurio-state-experiment --preset=small --output_dir=outputs/state_small      # the README's sweep
    advcurio-state-experiment --preset=small --envs=[ant_maze] --ensemble_sizes=[1,32]
    advcurio-state-experiment --preset=paper --output_dir=outputs/state_paper      # MAX's scale

Rerun the same command after an interruption: finished runs are skipped.
"""

from __future__ import annotations

from lerobot_advcurio.cli._cli import fail, parse
from lerobot_advcurio.experiments.state.experiment import StateExperimentConfig, StateExperimentError

PROG = "advcurio-state-experiment"


def main(argv: list[str] | None = None) -> None:
    cfg = parse(StateExperimentConfig, PROG, argv)
    try:
        from lerobot_advcurio.experiments.state.experiment import run_sweep

        result = run_sweep(cfg)
    except StateExperimentError as e:
        fail(PROG, str(e))
    print(f"report: {result['report']}  metrics: {result['metrics']}")


if __name__ == "__main__":
    main()
