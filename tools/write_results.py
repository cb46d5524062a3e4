"""Writes the generated result blocks of README.md and docs/results.md from committed metrics.json files.

    python tools/write_results.py decisive README.md docs/results/decisive_small3/metrics.json
    python tools/write_results.py transfer docs/results.md docs/results/small/metrics.json
    python tools/write_results.py state docs/results.md docs/results/state_small/metrics.json
    python tools/write_results.py curiosity-checks docs/results.md docs/results/curiosity_small/metrics.json
    python tools/write_results.py curiosity-summary OUTPUT_DIR docs/results/curiosity_small/metrics.json
    python tools/write_results.py presets docs/cli.md
    python tools/write_results.py models small docs/results/models_small

``models PRESET FOLDER`` writes FOLDER/metrics.json and FOLDER/report.md of a model-level run from
the unit files committed in FOLDER/units (and its FOLDER/preregistration.md), nothing else; for a
folder under docs/results, also the README's model-level block where README.md has its markers.

Each block sits between its ``<!-- ...:start -->`` / ``<!-- ...:end -->`` markers; a test pins every
block to its metrics file, so rerun this after committing new metrics.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

USAGE = __doc__.split("\n\n")[1]


def main(argv: list[str]) -> int:
    if len(argv) == 2 and argv[0] == "presets":  # the preset table, from the code
        from lerobot_advcurio.experiments.results_io import replace_block
        from lerobot_advcurio.experiments.transfer.presets import PRESET_TABLE_END, PRESET_TABLE_START, preset_table

        replace_block(Path(argv[1]), PRESET_TABLE_START, PRESET_TABLE_END, preset_table())
        return 0
    if len(argv) == 3 and argv[0] == "models":  # a model-level run's analysis, from its committed units
        from lerobot_advcurio.experiments.transfer.models import ModelsExperiment
        from lerobot_advcurio.experiments.transfer.presets import ExperimentConfig
        from lerobot_advcurio.experiments.transfer.report.models import README_START, update_readme

        folder = Path(argv[2])
        run = ModelsExperiment(ExperimentConfig(preset=argv[1], design="models", output_dir=str(folder)))
        result = run.analyse(folder / "units")
        repo = Path(__file__).resolve().parents[1]
        readme = repo / "README.md"
        committed = folder.resolve().is_relative_to(repo / "docs" / "results")  # a committed run's folder
        if committed and README_START in readme.read_text():  # then the README's block, where it has one
            update_readme(readme, Path(result["metrics"]), len(run.design.pretrain_seeds))
        print(json.dumps(result["primary"]))
        return 0
    if len(argv) != 3 or argv[0] not in ("decisive", "transfer", "state", "curiosity-checks", "curiosity-summary"):
        print(f"usage:\n{USAGE}", file=sys.stderr)
        return 2
    kind, target, source = argv[0], Path(argv[1]), Path(argv[2])
    if kind == "decisive":
        from lerobot_advcurio.experiments.transfer.report.decisive import update_readme
    elif kind == "transfer":
        from lerobot_advcurio.experiments.transfer.report import update_readme
    elif kind == "state":
        from lerobot_advcurio.experiments.state.results_block import update_readme
    elif kind == "curiosity-checks":
        from lerobot_advcurio.experiments.transfer.curiosity_checks import update_readme
    else:
        from lerobot_advcurio.experiments.transfer.curiosity_checks import summarise

        source.write_text(json.dumps(summarise(target), indent=2))
        return 0
    update_readme(target, source)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
