"""Evaluation stages: a model's prediction error on held-out sets, the push task's calibration on
validation scenes and its control runs, and the oracle check of D's realism against M's true error."""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_advcurio.experiments.results_io import write_json
from lerobot_advcurio.experiments.transfer import layout
from lerobot_advcurio.experiments.transfer.presets import (
    CALIBRATION_BAND,
    VALIDATION_TASK_SEED,
    cem_overrides,
)
from lerobot_advcurio.experiments.transfer.seeds import control_task_seed
from lerobot_advcurio.sim.spec import IMAGE_SIZE


def evaluate_on(ex, checkpoint: Path, dataset: tuple[str, Path], path: Path) -> dict:
    """The model at ``checkpoint`` on one dataset (repo id, root); its metrics, also written to ``path``."""
    from lerobot_advcurio.experiments.transfer.prediction import evaluate_prediction
    from lerobot_advcurio.policy.runner import load_policy

    policy, pre, _ = load_policy(checkpoint, device=ex.cfg.device)
    metrics = evaluate_prediction(policy, pre, *dataset, stride=ex.p.eval_stride, progress=ex.cfg.progress)
    write_json(path, metrics)
    return metrics


def evaluate(ex, checkpoint: Path, paths: dict[str, Path]) -> dict:
    """The model at ``checkpoint`` on each held-out set in ``paths`` (set -> output file)."""
    from lerobot_advcurio.experiments.transfer.prediction import evaluate_prediction
    from lerobot_advcurio.policy.runner import load_policy

    policy, pre, _ = load_policy(checkpoint, device=ex.cfg.device)
    out = {}
    for heldout, path in paths.items():
        repo_id, root = ex.dataset(f"heldout_{heldout}")
        metrics = evaluate_prediction(policy, pre, repo_id, root, stride=ex.p.eval_stride, progress=ex.cfg.progress)
        write_json(path, metrics)
        out[heldout] = {
            "l2": metrics["l2"],
            "copy_last_frame_l2": metrics["copy_last_frame_l2"],
            "object_l2": metrics.get("object_l2"),
            "file": str(path),
        }
    return out


def evaluate_domain_a(ex) -> dict:
    path = layout.domain_a_eval(ex.out)
    metrics = evaluate_on(ex, ex.pretrained(), ex.dataset("a_heldout"), path)
    return {
        "l2": metrics["l2"],
        "copy_last_frame_l2": metrics["copy_last_frame_l2"],
        "ratio_to_copy_last": metrics["l2"] / metrics["copy_last_frame_l2"]
        if metrics["copy_last_frame_l2"] > 0
        else None,
        "file": str(path),
    }


def push_actor(ex, checkpoint: Path):
    from lerobot_advcurio.policy.runner import EnvPolicy
    from lerobot_advcurio.sim.domains import get_domain

    return EnvPolicy.from_checkpoint(
        checkpoint,
        device=ex.cfg.device,
        task=get_domain("B").task,
        planning_objective="goal_distance",
        **cem_overrides(ex.p),
    )


def calibrate_control(ex) -> dict:
    """Pick the push task's distance and step count on validation scenes: the easiest setting
    (shortest push, most steps first) whose pretrained-only success lies in ``CALIBRATION_BAND``; if
    none does, the one closest to the band's middle (``in_band`` false)."""
    from lerobot_advcurio.experiments.transfer.control import evaluate_control, make_push_tasks
    from lerobot_advcurio.sim.env import BinArmEnv

    p = ex.p
    low, high = CALIBRATION_BAND
    candidates = [
        (d, steps)
        for d in sorted(p.control_distances)
        for steps in sorted({p.control_steps, max(p.control_steps // 2, 1)}, reverse=True)
    ]
    actor = push_actor(ex, ex.pretrained())
    env = BinArmEnv(domain="B", image_size=IMAGE_SIZE, episode_length=max(p.control_steps, 1))
    tried = []
    try:
        for distance, steps in candidates:
            tasks = make_push_tasks(env, p.validation_tasks, seed=VALIDATION_TASK_SEED, distance=distance)
            result = evaluate_control(
                env, actor, tasks, steps, progress=ex.cfg.progress, desc=f"calibrate {distance} m / {steps} steps"
            )
            tried.append(
                {
                    "distance_m": distance,
                    "steps": steps,
                    "success_rate": result["success_rate"],
                    "mean_final_distance": result["mean_final_distance"],
                }
            )
            if low <= result["success_rate"] <= high:
                break
    finally:
        env.close()
    in_band = [c for c in tried if low <= c["success_rate"] <= high]
    best = in_band[0] if in_band else min(tried, key=lambda c: abs(c["success_rate"] - (low + high) / 2))
    calibration = {
        "distance_m": best["distance_m"],
        "steps": best["steps"],
        "validation_success_rate": best["success_rate"],
        "validation_tasks": p.validation_tasks,
        "validation_seed": VALIDATION_TASK_SEED,
        "band": list(CALIBRATION_BAND),
        "in_band": bool(in_band),
        "candidates": tried,
    }
    write_json(layout.calibration_file(ex.out), calibration)
    return {k: calibration[k] for k in ("distance_m", "steps", "validation_success_rate", "in_band")}


def control(ex, checkpoint: Path, seed: int, path: Path, desc: str) -> dict:
    from lerobot_advcurio.experiments.transfer.control import evaluate_control, make_push_tasks
    from lerobot_advcurio.sim.env import BinArmEnv

    calibration = json.loads(layout.calibration_file(ex.out).read_text())
    steps = int(calibration["steps"])
    env = BinArmEnv(domain="B", image_size=IMAGE_SIZE, episode_length=max(steps, 1))
    try:
        tasks = make_push_tasks(
            env, ex.p.control_tasks, seed=control_task_seed(seed), distance=float(calibration["distance_m"])
        )
        result = evaluate_control(env, push_actor(ex, checkpoint), tasks, steps, progress=ex.cfg.progress, desc=desc)
    finally:
        env.close()
    result["distance_m"], result["steps"] = float(calibration["distance_m"]), steps
    write_json(path, result)
    return {
        "success_rate": result["success_rate"],
        "mean_final_distance": result["mean_final_distance"],
        "file": str(path),
    }


def oracle(ex, checkpoint: Path, name: str) -> dict:
    from lerobot_advcurio.experiments.transfer.oracle import oracle_check
    from lerobot_advcurio.policy.runner import load_policy

    policy, pre, post = load_policy(checkpoint, device=ex.cfg.device)
    for key, value in cem_overrides(ex.p).items():
        setattr(policy.config, key, value)
    p = ex.p
    result = oracle_check(
        policy,
        pre,
        post,
        domain="B",
        replans=p.oracle_replans,
        candidates=min(p.oracle_candidates, p.cem_samples),
        episode_length=max(p.episode_length, policy.config.context_frames + policy.config.horizon),
        progress=ex.cfg.progress,
    )
    write_json(layout.oracle_file(ex.out, name), result)
    return {"rho": result["rho"]["mean"], "file": str(layout.oracle_file(ex.out, name))}


def last_refit(ex, seed: int, arm: str) -> Path:
    """An online arm's last refit checkpoint of ``seed`` (``<dataset root>.refits``, see ``policy.online``)."""
    root = ex.dataset(f"b_{arm}", seed)[1]
    folder = root.with_name(root.name + ".refits")
    refits = sorted(p for p in folder.glob("refit_*") if p.is_dir() and not p.name.endswith(".tmp"))
    if not refits:
        raise RuntimeError(f"the online arm {arm} of seed {seed} has no refit in {folder}")
    return refits[-1]
