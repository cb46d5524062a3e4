"""Planning on a moving robot: frames ``lerobot-rollout`` records against frames commanded.

The sim robot (``--robot.type=advcurio_sim``) is driven at ``fps`` for ``seconds`` of wall clock by
an untrained ``tiny`` policy (planning costs what a trained one's does), once with LeRobot's
synchronous inference (the control loop waits for every replan) and once with its RTC engine
(``--inference.type=rtc``: CEM in a background thread). Each run's dataset length over
``fps * seconds`` is the share of control ticks that recorded a frame; goal 1.0.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GOAL_RATIO = 1.0


def _save_policy(folder: Path) -> Path:
    from lerobot_advcurio.benchmarks.models import _policy, _sim_stats
    from lerobot_advcurio.policy.processor_advcurio import make_advcurio_pre_post_processors

    # the tiny preset's own CEM budget (16 x 2, 4 elites), not the planning rows' 200 x 3
    policy = _policy("tiny", "cpu", cem_samples=16, cem_iterations=2, cem_elites=4)
    policy.save_pretrained(folder)
    for processor in make_advcurio_pre_post_processors(policy.config, _sim_stats()):
        processor.save_pretrained(folder)
    return folder


def _rollout(policy: Path, root: Path, inference: str, fps: int, seconds: float) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    command = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_rollout",
        "--strategy.type=episodic",
        "--robot.type=advcurio_sim",
        "--robot.domain=B",
        f"--policy.path={policy}",
        "--policy.device=cpu",
        f"--inference.type={inference}",
        f"--fps={fps}",
        f"--dataset.fps={fps}",
        "--task=explore the bin",
        "--dataset.repo_id=local/rollout_bench",
        f"--dataset.root={root}",
        "--dataset.num_episodes=1",
        f"--dataset.episode_time_s={seconds}",
        "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false",
        "--return_to_initial_position=false",
        "--play_sounds=false",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    t0 = time.perf_counter()
    out = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"lerobot-rollout --inference.type={inference} failed: {out.stderr[-1500:]}")
    frames = int(LeRobotDataset("local/rollout_bench", root=root, video_backend="pyav").meta.episodes["length"][0])
    commanded = int(round(fps * seconds))
    return {"frames": frames, "commanded": commanded, "ratio": frames / commanded, "wall_s": wall}


def measure(fps: int = 10, seconds: float = 10.0) -> dict:
    """Frames recorded / commanded for synchronous and RTC inference (see the module doc)."""
    with tempfile.TemporaryDirectory(prefix="advcurio-rollout-") as tmp:
        policy = _save_policy(Path(tmp) / "policy")
        result = {"fps": fps, "seconds": seconds, "preset": "tiny", "goal_ratio": GOAL_RATIO}
        for inference in ("sync", "rtc"):
            result[inference] = _rollout(policy, Path(tmp) / inference, inference, fps, seconds)
        result["rtc_goal_met"] = result["rtc"]["ratio"] >= GOAL_RATIO - 1e-9
    return result
