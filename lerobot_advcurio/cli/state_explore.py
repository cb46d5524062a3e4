"""``advcurio-state-explore``: one exploration run of the state-based pipeline (MAX's loop).

Examples::

    advcurio-state-explore --env=half_cheetah --method=adversarial --ensemble_size=1 --seed=0 --steps=1000
    advcurio-state-explore --env=ant_maze --method=max --ensemble_size=32 --steps=12000 --output=max_ant.json
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from lerobot_advcurio.cli._cli import fail, parse
from lerobot_advcurio.experiments.state.explore import ExploreError, ExploreSettings

PROG = "advcurio-state-explore"


@dataclass
class StateExploreConfig(ExploreSettings):
    """Settings of one run (every field is a ``--flag``; the ones a user usually changes come first).

    Args:
        env: ``half_cheetah`` (action noise N(0, 0.02); tasks running, flipping) or ``ant_maze``
            (the 7-cell U maze; coverage).
        method: ``adversarial`` (ours), ``max`` (Jensen-Renyi divergence), ``tvax``, ``jdrx``,
            ``perx`` or ``random``.
        ensemble_size: K, the number of dynamics models (MAX: 32).
        seed: seeds the env, the networks and the sampling.
        steps: real-env steps of exploration.
        warmup_steps: uniformly random steps before the first model fit (MAX: 256).
        episode_length: real-env steps before a reset.
        train_every: refit the model and re-plan every this many real steps (MAX: 25).
        model_iters / model_batch: joint ensemble + discriminator steps per refit, batch per member.
        hidden / layers: ensemble MLP width and depth (MAX: 512 x 4, swish).
        disc_hidden / disc_layers: discriminator MLP width and depth.
        adv_weight: weight of the adversarial term in the ensemble's loss (0: the ensemble ignores D).
        n_actors / horizon: imagined rollouts per planning round and their length (MAX: 128 x 50).
        plan_rounds / sac_updates / sac_batch / sac_hidden: SAC rounds per re-plan, updates per round,
            batch and width.
        task_plan_rounds: SAC rounds per exploitation task in the final model.
        eval_steps: real-env steps of each exploitation evaluation.
        cell_size: ant maze cell size (m).
        coverage_every: record the coverage curve every this many steps.
        check_size: transitions of each utility check before a refit (0: no checks).
        output: write the run's metrics here (JSON); default: print only.
        progress: show a tqdm progress bar.
    """

    output: str | None = None
    progress: bool = True


def main(argv: list[str] | None = None) -> None:
    cfg = parse(StateExploreConfig, PROG, argv)
    fields = {f.name for f in dataclasses.fields(ExploreSettings)}
    settings = ExploreSettings(**{k: v for k, v in dataclasses.asdict(cfg).items() if k in fields})
    if cfg.output and Path(cfg.output).is_dir():  # checked now, not after the run
        fail(PROG, f"--output {cfg.output} is a folder; give a file path, e.g. {Path(cfg.output) / 'run.json'}")
    try:
        from lerobot_advcurio.experiments.state.explore import explore

        result = explore(settings, progress=cfg.progress)
    except ExploreError as e:
        fail(PROG, str(e))
    if cfg.output:
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.output).write_text(json.dumps(result, indent=2))
    summary = {k: result[k] for k in ("coverage", "tasks", "timing", "flops") if k in result}
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
