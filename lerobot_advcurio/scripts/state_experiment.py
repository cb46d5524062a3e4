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

import sys

import draccus

from ..state.experiment import StateExperimentConfig, StateExperimentError


def _fail(message: str) -> None:
    print(f"advcurio-state-experiment: error: {message}", file=sys.stderr)
    sys.exit(2)


def main(argv: list[str] | None = None) -> None:
    try:
        cfg = draccus.parse(StateExperimentConfig, args=sys.argv[1:] if argv is None else argv)
    except draccus.utils.DecodingError as e:
        _fail(f"bad flag value: {' '.join(str(e).split())}")
    try:
        from ..state.experiment import run_sweep

        result = run_sweep(cfg)
    except StateExperimentError as e:
        _fail(str(e))
    print(f"report: {result['report']}  metrics: {result['metrics']}")


if __name__ == "__main__":
    main()
