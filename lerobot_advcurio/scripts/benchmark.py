"""``advcurio-benchmark``: speed goals of the project, measured in one run on this machine.

Examples::

    advcurio-benchmark                       # everything
    advcurio-benchmark --only=env --output=outputs/bench.json

Sections (``--only`` takes a comma list):

- ``env``: sim steps per second with 48x64 pixels in one process, resets included (goal >= 300),
  and the split into physics and rendering.
- ``collect``: random collection of 100 episodes x 30 steps including the LeRobotDataset writing
  and video encoding (goal <= 30 s on 2 cores).
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import draccus
import numpy as np

SECTIONS = ("env", "collect")


@dataclass
class BenchmarkConfig:
    """Args:
    only: comma-separated sections to run (``env``, ``collect``); empty = all.
    output: write the results as JSON to this file as well as printing them.
    env_episodes: episodes of 30 steps for the env section.
    collect_episodes: episodes for the collect section (the goal is stated for 100).
    domain: sim domain to measure.
    """

    only: str = ""
    output: str | None = None
    env_episodes: int = 20
    collect_episodes: int = 100
    domain: str = "A"


def bench_env(cfg: BenchmarkConfig) -> dict:
    from ..sim.env import BinArmEnv

    env = BinArmEnv(domain=cfg.domain, image_size=(48, 64))
    env.reset(seed=0)  # warm up the GL context
    rng = np.random.default_rng(0)
    steps = 0
    reset_time = render_time = 0.0
    start = time.perf_counter()
    for ep in range(cfg.env_episodes):
        t0 = time.perf_counter()
        env.reset(seed=ep)
        reset_time += time.perf_counter() - t0
        for _ in range(env.episode_length):
            env.step(rng.uniform(-1, 1, size=5))
            steps += 1
    total = time.perf_counter() - start
    t0 = time.perf_counter()
    for _ in range(200):
        env.render()
    render_time = (time.perf_counter() - t0) / 200
    env.close()
    return {
        "steps": steps,
        "steps_per_s": steps / total,
        "steps_per_s_without_resets": steps / (total - reset_time),
        "reset_ms": 1000 * reset_time / cfg.env_episodes,
        "render_ms": 1000 * render_time,
        "goal_steps_per_s": 300,
    }


def bench_collect(cfg: BenchmarkConfig) -> dict:
    from ..data.collect import CollectionSpec, collect
    from ..data.random_policy import RandomPolicy
    from ..sim.env import BinArmEnv

    tmp = Path(tempfile.mkdtemp(prefix="advcurio-bench-"))
    try:
        spec = CollectionSpec(
            domain=cfg.domain, policy="random", seed=0, image_size=(48, 64), video=True,
            episode_length=30, autograsp=True, repo_id="local/advcurio_benchmark",
        )
        start = time.perf_counter()
        env = BinArmEnv(domain=cfg.domain)
        summary = collect(env, RandomPolicy(0), spec, tmp / "ds", cfg.collect_episodes, progress=False)
        env.close()
        total = time.perf_counter() - start
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {
        "episodes": cfg.collect_episodes,
        "frames": summary["frames"],
        "seconds": total,
        "seconds_per_100_episodes": total * 100 / cfg.collect_episodes,
        "goal_seconds_per_100_episodes": 30,
    }


def run(cfg: BenchmarkConfig) -> dict:
    chosen = [s.strip() for s in cfg.only.split(",") if s.strip()] or list(SECTIONS)
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown benchmark section(s) {unknown}: valid are {', '.join(SECTIONS)}")
    results: dict = {
        "machine": {
            "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
        }
    }
    runners = {"env": bench_env, "collect": bench_collect}
    for name in chosen:
        results[name] = runners[name](cfg)
        print(f"[{name}] " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                       for k, v in results[name].items()), flush=True)
    return results


def main(argv: list[str] | None = None) -> None:
    cfg = draccus.parse(BenchmarkConfig, args=sys.argv[1:] if argv is None else argv)
    try:
        results = run(cfg)
    except ValueError as e:
        print(f"advcurio-benchmark: error: {e}", file=sys.stderr)
        sys.exit(2)
    text = json.dumps(results, indent=2)
    if cfg.output:
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.output).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
