"""Does this machine make the same pretrained model as the one a committed unit recorded?

    python tools/fingerprint.py SCRATCH_DIR UNIT_FILE

Runs the unit's shared stages only (domain A, the pretraining with its seed and thread count, the
held-out sets, the pretrained-only evaluation) in SCRATCH_DIR, from the design the unit file names,
and compares the pretrained-only L2 on the three held-out sets with the unit's recorded fingerprint.
Prints one JSON line (this machine, both fingerprints, equal or not); exit 0 either way.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    scratch, unit_file = Path(argv[0]), Path(argv[1])
    from lerobot_advcurio.experiments.results_io import provenance
    from lerobot_advcurio.experiments.transfer.models import ModelsExperiment
    from lerobot_advcurio.experiments.transfer.plan import shared_stages
    from lerobot_advcurio.experiments.transfer.presets import ExperimentConfig

    unit = json.loads(unit_file.read_text())
    preset = unit["unit_metrics"]["preset"]
    models = ModelsExperiment(ExperimentConfig(preset=preset, design="models", output_dir=str(scratch), progress=False))
    ex = models.unit(unit["pretrain_seed"])
    ex.prepare()
    result = {}
    for stage in shared_stages(ex):
        result = ex.runner.run_stage(stage)
    here = {h: result[h]["l2"] for h in ("random", "interaction", "task")}
    recorded = unit["fingerprint_pretrained_l2"]
    print(
        json.dumps(
            {
                "pretrain_seed": unit["pretrain_seed"],
                "equal": here == recorded,
                "here": here,
                "recorded": recorded,
                "machine_here": {k: provenance()[k] for k in ("cpu_model", "cpu_flags", "torch")},
                "machine_recorded": {k: unit["provenance"].get(k) for k in ("cpu_model", "cpu_flags", "torch")},
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
