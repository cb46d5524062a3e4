"""``advcurio-experiment``: the domain-transfer experiment end to end, with a report.

Examples::

    advcurio-experiment --preset=tiny --output_dir=outputs/experiment_tiny      # ~3 min
    advcurio-experiment --preset=small --output_dir=outputs/experiment_small    # ~1.5 h on 2 cores
    advcurio-experiment --preset=small --seeds=[0] --sample_counts=[5,20]
    advcurio-experiment --preset=paper --device=cuda --output_dir=outputs/experiment_paper
    advcurio-experiment --domain_a_repo_id=local/robonet_sawyer --domain_a_root=outputs/datasets/robonet_sawyer
    advcurio-experiment --design=decisive --preset=small --output_dir=outputs/decisive_small
    advcurio-experiment --design=models --preset=small --output_dir=outputs/models_small --units=[2001]

Rerun the same command after an interruption: finished stages are skipped. One experiment at a time
per ``--output_dir`` (``<output_dir>/.lock``). Training runs lerobot-train's pipeline in this
process (stock checkpoints); with ``--subprocess_training=true`` each run is a ``lerobot-train``
child instead, which dies with the experiment.

Errors are one line ``advcurio-experiment: error: ...``: exit 2 for bad input (a flag, a domain-A
dataset without the camera, state or action the experiment needs, a folder in a stage's way, an
output folder another experiment is using), 1 when the machine failed the run (disk full, read-only
folder): fix that and rerun the same command.
"""

from __future__ import annotations

import sys
from pathlib import Path

from lerobot_advcurio.cli._cli import (
    ENVIRONMENT,
    as_interrupt,
    fail,
    interrupted_status,
    one_line,
    os_error,
    parse,
    stop_cleanly_on_sigterm,
)
from lerobot_advcurio.experiments.transfer.experiment import Experiment, ExperimentConfig, ExperimentError

PROG = "advcurio-experiment"


def _finished_stages(output_dir: str) -> bool:
    """Whether a run in ``output_dir`` has finished stages a rerun keeps (its own, or its units')."""
    try:
        out = Path(output_dir)
        return any(out.glob("stages/*.json")) or any(out.glob("units/*/stages/*.json"))
    except OSError:
        return False


def _asks_help(argv: list[str] | None) -> bool:
    args = sys.argv[1:] if argv is None else argv
    return "--help" in args or "-h" in args


def _interrupted(output_dir: str, e: KeyboardInterrupt) -> None:
    kept = (
        "finished stages are kept; rerun the same command to go on"
        if _finished_stages(output_dir)
        else "no stage had finished; rerun the same command to start again"
    )
    fail(PROG, f"interrupted: {kept}", interrupted_status(e))


def preset_help() -> str:
    """``--preset``'s help, from the presets themselves: each one's scale and the designs it has."""
    from lerobot_advcurio.experiments.transfer.models import MODELS_DESIGNS
    from lerobot_advcurio.experiments.transfer.presets import DESIGNS, EXPERIMENT_PRESETS

    parts = []
    for name, p in EXPERIMENT_PRESETS.items():
        designs = ["arms"] + [d for d, table in (("decisive", DESIGNS), ("models", MODELS_DESIGNS)) if name in table]
        parts.append(
            f"`{name}`: {p.model_preset} model, {p.pretrain_steps} pretraining steps on {p.domain_a_episodes} "
            f"domain-A episodes, {len(p.seeds)} seed(s), CEM {p.cem_samples}x{p.cem_iterations} "
            f"(designs: {', '.join(designs)})"
        )
    return "the experiment's size. " + "; ".join(parts) + ". Times per preset: docs/cli.md."


def main(argv: list[str] | None = None) -> None:
    from lerobot_advcurio.data.collect import CollectionError
    from lerobot_advcurio.data.folders import FolderError

    cfg = parse(ExperimentConfig, PROG, argv, flag_help={"preset": preset_help()} if _asks_help(argv) else None)
    stop_cleanly_on_sigterm()
    try:
        if cfg.design not in ("arms", "decisive", "models"):
            raise ExperimentError(f"--design must be arms, decisive or models, got {cfg.design!r}")
        if cfg.preregistration is not None and cfg.design == "arms":
            raise ExperimentError("--preregistration needs --design=decisive or --design=models")
        if cfg.units is not None and cfg.design != "models":
            raise ExperimentError("--units needs --design=models")
        if cfg.design == "models":
            from lerobot_advcurio.experiments.transfer.models import ModelsExperiment

            experiment = ModelsExperiment(cfg)
            if cfg.preregistration is not None:
                from pathlib import Path

                Path(cfg.preregistration).parent.mkdir(parents=True, exist_ok=True)
                Path(cfg.preregistration).write_text(experiment.preregistration() + "\n")
                print(f"pre-registration: {cfg.preregistration}")
                return
        elif cfg.design == "decisive":
            from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment, decisive_command

            experiment = DecisiveExperiment(cfg)
            if cfg.preregistration is not None:
                from pathlib import Path

                Path(cfg.preregistration).parent.mkdir(parents=True, exist_ok=True)
                Path(cfg.preregistration).write_text(experiment.preregistration(decisive_command(cfg)) + "\n")
                print(f"pre-registration: {cfg.preregistration}")
                return
        else:
            experiment = Experiment(cfg)
        result = experiment.run()
    except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: one line, what is kept, how to go on
        _interrupted(cfg.output_dir, e)
    except ExperimentError as e:
        fail(PROG, one_line(e))
    except (CollectionError, FolderError) as e:  # a stage's collection refused its folder or its input
        fail(PROG, one_line(e))
    except OSError as e:  # disk full, read-only or not our folder: the path and the fix
        fail(
            PROG,
            os_error(
                e,
                cfg.output_dir,
                rerun="rerun the same command"
                + (" (finished stages are kept)" if _finished_stages(cfg.output_dir) else ""),
                not_writable="choose a writable --output_dir",
            ),
            ENVIRONMENT,
        )
    except Exception as e:  # an interrupt that surfaced as another error (during an import, say)
        if (interrupt := as_interrupt(e)) is None:
            raise
        _interrupted(cfg.output_dir, interrupt)
    print(f"report: {result['report']}  metrics: {result['metrics']}")


if __name__ == "__main__":
    main()
