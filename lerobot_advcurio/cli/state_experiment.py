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

from pathlib import Path

from lerobot_advcurio.cli._cli import as_interrupt, fail, interrupted_status, parse, stop_cleanly_on_sigterm
from lerobot_advcurio.experiments.state.experiment import StateExperimentConfig, StateExperimentError

PROG = "advcurio-state-experiment"


def _interrupted(output_dir: str, e: KeyboardInterrupt) -> None:
    finished = sum(1 for _ in Path(output_dir).glob("runs/*/*.json"))
    kept = (
        f"{finished} finished run(s) are kept; rerun the same command to go on"
        if finished
        else "no run had finished; rerun the same command to start again"
    )
    fail(PROG, f"interrupted: {kept}", interrupted_status(e))


def main(argv: list[str] | None = None) -> None:
    cfg = parse(StateExperimentConfig, PROG, argv)
    stop_cleanly_on_sigterm()
    try:
        from lerobot_advcurio.experiments.state.experiment import run_sweep

        result = run_sweep(cfg)
    except StateExperimentError as e:
        fail(PROG, str(e))
    except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: one line, what is kept, how to go on
        _interrupted(cfg.output_dir, e)
    except Exception as e:  # an interrupt that surfaced as another error (during an import, say)
        if (interrupt := as_interrupt(e)) is None:
            raise
        _interrupted(cfg.output_dir, interrupt)
    print(f"report: {result['report']}  metrics: {result['metrics']}")


if __name__ == "__main__":
    main()
