"""Collection stages: a sim dataset from an arm's (or a held-out set's) collector, the planner's
time and replans recorded; an arm's compute record with its FLOPs per replan."""

from __future__ import annotations

import time

from lerobot_advcurio.experiments.results_io import write_json
from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.arms import Arm
from lerobot_advcurio.experiments.transfer.presets import HELDOUT_SEEDS, cem_overrides
from lerobot_advcurio.experiments.transfer.seeds import arm_seed
from lerobot_advcurio.sim.spec import IMAGE_SIZE


def collect(
    ex,
    name: str,
    domain: str,
    source: Arm | str,
    episodes: int,
    first_episode_seed: int,
    run_seed: int | None = None,
    annotations: bool = False,
) -> dict:
    """``episodes`` episodes of ``source`` (an :class:`Arm`, or the name of an arm or of a held-out
    collector: ``random``, ``scripted``, ``task``) from episode seeds ``first_episode_seed + i`` into
    dataset ``name`` (of experiment seed ``run_seed``, None for the shared datasets); planning time
    and replans are recorded."""
    from lerobot_advcurio.data.collect import CollectionSpec, collect as collect_episodes
    from lerobot_advcurio.sim.env import BinArmEnv

    arm = ex.collector(source) if isinstance(source, str) else source
    repo_id, root = ex.dataset(name, run_seed)
    env = BinArmEnv(domain=domain, image_size=IMAGE_SIZE, episode_length=ex.p.episode_length)
    try:
        c = arm.make(ex, arm, env, domain, first_episode_seed)
        spec = CollectionSpec(
            domain=domain,
            policy=c.policy_id,
            seed=first_episode_seed,
            image_size=IMAGE_SIZE,
            video=True,
            episode_length=ex.p.episode_length,
            autograsp=True,
            repo_id=repo_id,
            online_update_every=ex.p.online_every if c.refit is not None else 0,
            online_update_steps=ex.p.online_steps if c.refit is not None else 0,
            heldout_annotations=annotations,
        )
        with PlanTimer(c.planner) as timer:
            summary = collect_episodes(
                env, c.actor, spec, root, episodes, resume=True, progress=ex.cfg.progress, refit=c.refit
            )
    finally:
        env.close()
    out = {
        "root": str(root),
        "repo_id": repo_id,
        "episodes": episodes,
        "seed": first_episode_seed,
        "grasp_fraction": summary.get("grasp_fraction"),
        "planning_s": timer.seconds,
        "replans": timer.calls,
    }
    for key in ("refits", "refit_steps", "refit_seconds"):
        if key in summary:
            out[key] = summary[key]
    return out


def collect_arm(ex, seed: int, arm: Arm) -> dict:
    """An arm's domain-B collection for ``seed`` and its compute record (``layout.compute_file``).

    Planning time and replans count the episodes collected by this call (a collection resumed after a
    kill times only the rest; the time per replan stays comparable); FLOPs per replan are counted on
    one replan of the arm's planner."""
    flops = replan_flops(ex, arm) if arm.checkpoint is not None else None
    t0 = time.perf_counter()
    result = collect(ex, f"b_{arm.name}", "B", arm, ex.p.n_max, arm_seed(seed), run_seed=seed)
    compute = {
        "collect_s": time.perf_counter() - t0,
        "planning_s": result["planning_s"],
        "replans": result["replans"],
        "flops_per_replan": flops,
        "refit_s": result.get("refit_seconds"),
        "refits": result.get("refits"),
    }
    write_json(layout.compute_file(ex.out, seed, arm.name), compute)
    return {**result, "compute": str(layout.compute_file(ex.out, seed, arm.name))}


def replan_flops(ex, arm: Arm) -> float:
    """FLOPs of one replan of ``arm``'s planner (convolutions and matmuls, torch's counter) from a
    domain-B start frame; scored in one thread, which the counter sees (the scores are the same)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from lerobot_advcurio.policy.runner import EnvPolicy
    from lerobot_advcurio.sim.env import BinArmEnv

    overrides = {**cem_overrides(ex.p), "cem_workers": 1}
    if arm.objective is not None:
        overrides["planning_objective"] = arm.objective
    actor = EnvPolicy.from_checkpoint(ex.checkpoint(arm.checkpoint), device=ex.cfg.device, **overrides)
    env = BinArmEnv(domain="B", image_size=IMAGE_SIZE, episode_length=ex.p.episode_length)
    try:
        obs, _ = env.reset(seed=HELDOUT_SEEDS["random"])
        actor.reset(seed=0)
        # the first action is one replan; FlopCounterMode cannot see through spectral norm under
        # inference mode (EnvPolicy's own call): no_grad instead
        with torch.random.fork_rng(), torch.no_grad(), FlopCounterMode(display=False) as counter:
            actor.policy.select_action(actor._batch(obs))
        return float(counter.get_total_flops())
    finally:
        env.close()


class PlanTimer:
    """Counts the replans of ``policy`` (an AdvCurioPolicy, or None) and their seconds while active."""

    def __init__(self, policy):
        self.policy, self.calls, self.seconds = policy, 0, 0.0

    def __enter__(self):
        if self.policy is not None:
            plan = self.policy.plan

            def timed(*args, **kwargs):
                t0 = time.perf_counter()
                try:
                    return plan(*args, **kwargs)
                finally:
                    self.calls += 1
                    self.seconds += time.perf_counter() - t0

            self.policy.plan = timed
        return self

    def __exit__(self, *exc):
        if self.policy is not None:
            del self.policy.plan
        return False
