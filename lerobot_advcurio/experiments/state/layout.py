"""What a state sweep is made of and where its files go: read by the sweep and by its report.

Plain data (no torch): :class:`StatePreset` says what is crossed, :func:`run_path` where one run's
result lives under the sweep's output folder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lerobot_advcurio.experiments.state.explore import ExploreSettings


@dataclass(frozen=True)
class StatePreset:
    """The size of one sweep: what is crossed, and the ``ExploreSettings`` every run shares."""

    envs: tuple[str, ...]
    methods: tuple[str, ...]
    ensemble_sizes: tuple[int, ...]
    seeds: tuple[int, ...]
    steps: tuple[tuple[str, int], ...]  # per env
    explore: tuple[tuple[str, object], ...] = ()  # ExploreSettings overrides

    def settings(self, env: str, method: str, k: int, seed: int) -> ExploreSettings:
        from lerobot_advcurio.experiments.state.explore import ExploreSettings

        return ExploreSettings(
            env=env, method=method, ensemble_size=k, seed=seed, steps=dict(self.steps)[env], **dict(self.explore)
        )


def run_path(out: Path, env: str, method: str, k: int, seed: int) -> Path:
    """The result file of one run (env, method, ensemble size K, seed) of the sweep under ``out``."""
    return out / "runs" / env / f"{method}_k{k}_s{seed}.json"
