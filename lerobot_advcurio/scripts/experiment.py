"""``advcurio-experiment``: the domain-transfer experiment end to end, with a report.

Examples::

    advcurio-experiment --preset=tiny --output_dir=outputs/experiment_tiny      # minutes
    advcurio-experiment --preset=small --output_dir=outputs/experiment_small    # < 1 h on 2 cores
    advcurio-experiment --preset=small --seeds=[0] --sample_counts=[5,20]
    advcurio-experiment --preset=paper --device=cuda --output_dir=outputs/experiment_paper
    advcurio-experiment --domain_a_repo_id=local/robonet_sawyer --domain_a_root=outputs/datasets/robonet_sawyer

Rerun the same command after an interruption: finished stages are skipped.
"""

from __future__ import annotations

from ..evaluation.experiment import Experiment, ExperimentConfig, ExperimentError
from ._cli import fail, parse


def main(argv: list[str] | None = None) -> None:
    cfg = parse(ExperimentConfig, "advcurio-experiment", argv)
    try:
        experiment = Experiment(cfg)
        result = experiment.run()
    except ExperimentError as e:
        fail("advcurio-experiment", str(e))
    print(f"report: {result['report']}  metrics: {result['metrics']}")


if __name__ == "__main__":
    main()
