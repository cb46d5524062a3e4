"""The arms of the transfer experiment, one entry each: what collects the arm's domain-B data, which
pretrained model it plans with (if any), the stages it needs, and its label in the report.

An arm is data: :class:`Arm`. The plan (``transfer.plan``) gives every arm of the experiment the same
stages (collection, a fine-tune per N, evaluation, control), the same episode seeds and the same
fine-tune budget (the preset's, the fairness rule); the report reads the arms from ``metrics.json``.
So adding an arm is one entry, e.g. ``Experiment(cfg, arms=(*ARM_ENTRIES, Arm("still", ...)))``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from lerobot_advcurio.experiments.transfer.presets import ExperimentPreset, cem_overrides
from lerobot_advcurio.experiments.transfer.seeds import arm_seed


@dataclass
class Collector:
    """What one collection drives: ``actor`` (``reset(seed)`` and ``observation -> action``), the
    policy id recorded in the dataset, the planner whose replans are timed and an online refit."""

    actor: object
    policy_id: str
    planner: object | None = None
    refit: object | None = None


@dataclass(frozen=True)
class Arm:
    """One arm.

    Args:
        name: its datasets, checkpoints and metrics keys (``b_<name>``, ``<name>_n<N>``).
        label: what the report says it is.
        make: ``(experiment, arm, env, domain, first_episode_seed) -> Collector``.
        checkpoint: the model its planner loads (``pretrained`` or ``ensemble``), None without one.
        objective: the planner's objective where it is not the checkpoint's own (e.g. ``disagreement``).
        online: refit M and D during collection (the preset's ``online_every`` / ``online_steps``).
    """

    name: str
    label: str
    make: Callable
    checkpoint: str | None = None
    objective: str | None = None
    online: bool = False

    @property
    def needs(self) -> tuple[str, ...]:
        """The stages that make what this arm's collection loads."""
        return {"pretrained": ("pretrain",), "ensemble": ("pretrain_ensemble",), None: ()}[self.checkpoint]


def random_collector(ex, arm: Arm, env, domain: str, first_episode_seed: int) -> Collector:
    from lerobot_advcurio.data.random_policy import RandomPolicy

    return Collector(RandomPolicy(seed=first_episode_seed), "random")


def scripted_collector(ex, arm: Arm, env, domain: str, first_episode_seed: int) -> Collector:
    from lerobot_advcurio.data.scripted_policy import InteractionPolicies

    return Collector(InteractionPolicies([env], seed=first_episode_seed), "scripted")


def planned_collector(ex, arm: Arm, env, domain: str, first_episode_seed: int) -> Collector:
    """CEM with the arm's checkpoint and objective (and, for an online arm, a refit every
    ``online_every`` episodes)."""
    from lerobot_advcurio.data.collect import checkpoint_id
    from lerobot_advcurio.policy.runner import EnvPolicy
    from lerobot_advcurio.sim.domains import get_domain

    checkpoint = ex.checkpoint(arm.checkpoint)
    overrides = cem_overrides(ex.p)
    if arm.objective is not None:
        overrides["planning_objective"] = arm.objective
    actor = EnvPolicy.from_checkpoint(checkpoint, device=ex.cfg.device, task=get_domain(domain).task, **overrides)
    collector = Collector(actor, f"{arm.name}:{checkpoint_id(checkpoint)}", planner=actor.policy)
    if arm.online:
        from lerobot_advcurio.policy.online import OnlineRefit

        collector.refit = OnlineRefit(
            actor,
            every=ex.p.online_every,
            steps=ex.p.online_steps,
            batch_size=ex.p.finetune_batch_size,
            seed=first_episode_seed,
            source=checkpoint,
            progress=ex.cfg.progress,
        )
    return collector


def task_collector(ex, arm: Arm, env, domain: str, first_episode_seed: int) -> Collector:
    """The pretrained model pushing an object to a goal (the calibrated push task), per episode."""
    import json

    from lerobot_advcurio.experiments.transfer import layout
    from lerobot_advcurio.experiments.transfer.control import GoalPerEpisode

    collector = planned_collector(ex, arm, env, domain, first_episode_seed)
    calibration = json.loads(layout.calibration_file(ex.out).read_text())
    collector.actor = GoalPerEpisode(collector.actor, env, calibration["distance_m"])
    collector.policy_id += f":push{calibration['distance_m']}"
    return collector


def scripted_task_collector(ex, arm: Arm, env, domain: str, first_episode_seed: int) -> Collector:
    """The push task of each episode's seed solved by a straight scripted push (no model): the held-out
    task set of a model-level run, at the largest push distance the presets try."""
    from lerobot_advcurio.experiments.transfer.control import ScriptedPushPerEpisode

    distance = max(ex.p.control_distances)
    return Collector(ScriptedPushPerEpisode(env, distance), f"scripted_push{distance}")


# the four arms, the baseline first (every other arm is compared with it)
ARM_ENTRIES: tuple[Arm, ...] = (
    Arm("random", "random Gaussian deltas (RoboNet's collection policy)", random_collector),
    Arm("curious", "CEM on D's unrealism, the pretrained M and D", planned_collector, checkpoint="pretrained"),
    Arm(
        "curious_online",
        "CEM on D's unrealism, M and D refit during collection",
        planned_collector,
        checkpoint="pretrained",
        online=True,
    ),
    Arm(
        "disagreement",
        "CEM on the ensemble's disagreement (MAX's objective)",
        planned_collector,
        checkpoint="ensemble",
        objective="disagreement",
    ),
)
# the held-out sets' collections (not arms: nothing is fine-tuned on them)
HELDOUT_COLLECTORS: dict[str, Arm] = {
    "random": Arm("random", "random episodes", random_collector),
    "interaction": Arm("scripted", "scripted grasps and pushes", scripted_collector),
    "task": Arm("task", "the pretrained model's push-to-goal rollouts", task_collector, "pretrained", "goal_distance"),
    "task_scripted": Arm("task_scripted", "the push tasks solved by a straight scripted push", scripted_task_collector),
}


def arm_budgets(p: ExperimentPreset, arms: tuple[Arm, ...]) -> dict[str, dict]:
    """What each arm gets by design: the same episodes, seeds and fine-tune (the report checks what
    each arm's recorded training config says it did)."""
    return {
        arm.name: {
            "episodes_per_seed": p.n_max,
            "episode_length": p.episode_length,
            "episode_seeds": {s: [arm_seed(s), arm_seed(s) + p.n_max - 1] for s in p.seeds},
            "sample_counts": list(p.sample_counts),
            "finetune_steps": p.finetune_steps,
            "finetune_batch_size": p.finetune_batch_size,
            "seeds": list(p.seeds),
        }
        for arm in arms
    }
