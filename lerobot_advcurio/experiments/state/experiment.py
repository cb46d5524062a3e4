"""The state-based sweep: methods x ensemble sizes x seeds on HalfCheetah (running, flipping) and
the ant U maze (coverage), with a report.

Every run writes ``runs/<env>/<method>_k<K>_s<seed>.json`` when it completes; a rerun with the same
``output_dir`` skips finished runs (and refuses other settings), so a killed sweep resumes. The
last stage aggregates the runs into ``metrics.json``, ``report.md`` and ``figures/``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

from lerobot_advcurio.experiments.results_io import jsonable, mean_se, write_json
from lerobot_advcurio.experiments.runner import die_with_parent
from lerobot_advcurio.experiments.state.envs import ENVS
from lerobot_advcurio.experiments.state.explore import explore
from lerobot_advcurio.experiments.state.layout import StatePreset, run_path
from lerobot_advcurio.experiments.state.objectives import METHODS


class StateExperimentError(ValueError):
    """Bad sweep input; the message says what to fix."""


_TINY_NETS = (
    ("hidden", 16),
    ("layers", 2),
    ("disc_hidden", 16),
    ("sac_hidden", 16),
    ("model_batch", 32),
    ("sac_batch", 32),
    ("n_actors", 8),
    ("horizon", 5),
    ("plan_rounds", 1),
    ("sac_updates", 5),
    ("model_iters", 5),
    ("task_plan_rounds", 2),
    ("eval_steps", 20),
    ("warmup_steps", 40),
    ("train_every", 40),
    ("episode_length", 200),
    ("coverage_every", 20),
)

_SMALL = (
    ("hidden", 128),
    ("layers", 3),
    ("disc_hidden", 128),
    ("sac_hidden", 64),
    ("model_batch", 128),
    ("sac_batch", 128),
    ("n_actors", 64),
    ("horizon", 20),
    ("plan_rounds", 2),
    ("sac_updates", 50),
    ("model_iters", 40),
    ("task_plan_rounds", 80),
    ("eval_steps", 100),
    ("warmup_steps", 100),
    ("train_every", 100),
    ("episode_length", 1000),
    ("coverage_every", 100),
)

STATE_PRESETS: dict[str, StatePreset] = {
    # A test runs this end to end (every method, both envs); the numbers mean nothing.
    "tiny": StatePreset(
        envs=ENVS,
        methods=METHODS,
        ensemble_sizes=(1, 2),
        seeds=(0,),
        steps=(("half_cheetah", 80), ("ant_maze", 80)),
        explore=_TINY_NETS,
    ),
    # The committed sweep on 2 CPU cores (48 min with --workers=2): small nets and budgets, K from 1
    # to 16, one reactive baseline (perx), MAX's 5 trials; cut for time: K = 32 and TVAX (MAX's
    # variance proxy). 120 runs of 45-100 s on one thread.
    "small": StatePreset(
        envs=ENVS,
        methods=("adversarial", "max", "perx", "random"),
        ensemble_sizes=(1, 4, 16),
        seeds=(0, 1, 2, 3, 4),
        steps=(("half_cheetah", 2000), ("ant_maze", 2000)),
        explore=_SMALL,
    ),
    # MAX's scale (ensemble up to 32 of 4 x 512 swish MLPs, 20k HalfCheetah steps, 128 actors x 50
    # steps of imagination, warm-up 256, refit every 25 steps): for a GPU cluster.
    "paper": StatePreset(
        envs=ENVS,
        methods=METHODS,
        ensemble_sizes=(1, 2, 4, 8, 16, 32),
        seeds=(0, 1, 2, 3, 4),
        steps=(("half_cheetah", 20000), ("ant_maze", 12000)),
    ),
}


@dataclass
class StateExperimentConfig:
    """``advcurio-state-experiment`` settings.

    Args:
        preset: ``tiny`` (a test: minutes), ``small`` (2 CPU cores, ~50 min with ``workers=2``; the committed sweep) or
            ``paper`` (MAX's scale).
        output_dir: everything goes here; rerunning with the same folder resumes.
        envs / methods / ensemble_sizes / seeds: override what the preset crosses.
        steps: override the preset's real-env steps (every env).
        progress: tqdm progress bar per run (only with ``workers=1``).
        workers: runs side by side, each in its own process with one torch thread (2 on 2 cores:
            the sweep takes about half the time; every run's wall-clock then counts one core).
    """

    preset: str = "small"
    output_dir: str = "outputs/state_experiment"
    envs: list[str] | None = None
    methods: list[str] | None = None
    ensemble_sizes: list[int] | None = None
    seeds: list[int] | None = None
    steps: int | None = None
    progress: bool = False
    workers: int = 1

    def resolve(self) -> StatePreset:
        if self.preset not in STATE_PRESETS:
            raise StateExperimentError(f"unknown preset {self.preset!r}; valid presets: {', '.join(STATE_PRESETS)}")
        p = STATE_PRESETS[self.preset]
        over: dict = {}
        if self.envs is not None:
            over["envs"] = tuple(self.envs)
        if self.methods is not None:
            over["methods"] = tuple(self.methods)
        if self.ensemble_sizes is not None:
            over["ensemble_sizes"] = tuple(sorted({int(k) for k in self.ensemble_sizes}))
        if self.seeds is not None:
            over["seeds"] = tuple(int(s) for s in self.seeds)
        if self.steps is not None:
            over["steps"] = tuple((e, int(self.steps)) for e in ENVS)
        p = dataclasses.replace(p, **over)
        bad = [e for e in p.envs if e not in ENVS]
        if bad or not p.envs:
            raise StateExperimentError(f"--envs must be from {', '.join(ENVS)}, got {list(p.envs)}")
        bad = [m for m in p.methods if m not in METHODS]
        if bad or not p.methods:
            raise StateExperimentError(f"--methods must be from {', '.join(METHODS)}, got {list(p.methods)}")
        if not p.ensemble_sizes or min(p.ensemble_sizes) < 1:
            raise StateExperimentError(f"--ensemble_sizes must be positive, got {list(p.ensemble_sizes)}")
        if not p.seeds or len(set(p.seeds)) != len(p.seeds) or min(p.seeds) < 0:
            raise StateExperimentError(f"--seeds must be distinct non-negative integers, got {list(p.seeds)}")
        if self.workers < 1:
            raise StateExperimentError(f"--workers must be >= 1, got {self.workers}")
        for env in p.envs:  # fail before the first run, not in the middle of the sweep
            try:
                p.settings(env, p.methods[0], p.ensemble_sizes[0], p.seeds[0]).validate()
            except ValueError as e:
                raise StateExperimentError(str(e)) from None
        return p


def run_sweep(cfg: StateExperimentConfig) -> dict:
    """All runs (skipping finished ones), then the report. Returns ``{"report", "metrics", ...}``."""
    p = cfg.resolve()
    out = Path(cfg.output_dir)
    settings = {"preset": cfg.preset, **jsonable(dataclasses.asdict(p))}
    if out.exists() and not out.is_dir():
        raise StateExperimentError(f"--output_dir {out} is a file, not a folder; choose a folder path")
    spath = out / "settings.json"
    if spath.exists():
        try:
            old = json.loads(spath.read_text())
        except json.JSONDecodeError:
            raise StateExperimentError(
                f"{spath} is not valid JSON (a damaged sweep?); delete it to rerun with these settings, or use "
                "another --output_dir"
            ) from None
        if old != settings:
            diff = {k: (old.get(k), v) for k, v in settings.items() if old.get(k) != v}
            raise StateExperimentError(
                f"{out} holds a sweep with other settings (theirs, yours): {diff}; use another --output_dir"
            )
    else:
        write_json(spath, settings)
    t0 = time.perf_counter()
    # seed-major: an interrupted sweep still holds complete seeds
    jobs = [
        (env, method, k, seed) for seed in p.seeds for env in p.envs for k in p.ensemble_sizes for method in p.methods
    ]
    todo = []
    for i, (env, method, k, seed) in enumerate(jobs, 1):
        if run_path(out, env, method, k, seed).exists():
            print(f"[{i}/{len(jobs)}] {env} {method} K={k} seed={seed}: done earlier, skipped", flush=True)
        else:
            todo.append((env, method, k, seed))
    done = len(jobs) - len(todo)

    def report(job, line):
        nonlocal done
        done += 1
        env, method, k, seed = job
        print(f"[{done}/{len(jobs)}] {env} {method} K={k} seed={seed}: {line}", flush=True)

    if cfg.workers == 1:
        for job in todo:
            report(job, _run_one(p.settings(*job), run_path(out, *job), cfg.progress))
    else:
        _run_side_by_side(p, out, todo, cfg.workers, report)
    from lerobot_advcurio.experiments.state.report import write_report

    return write_report(out, p, cfg.preset, sweep_seconds=time.perf_counter() - t0)


def _run_one(settings, path: Path, progress: bool = False) -> str:
    """One run, its result written to ``path``; returns the progress line's summary."""
    result = explore(settings, progress=progress)
    write_json(path, result)
    return f"{_summary(result)} ({result['timing']['total']:.0f} s)"


def _worker_start(parent: int) -> None:
    """A sweep worker: one torch thread, and gone as soon as the sweep is (killed or not)."""
    import os
    import threading

    import torch

    torch.set_num_threads(1)
    # the kernel's SIGKILL on the sweep's death: a polling thread alone was seen to outlive a killed
    # sweep by over 15 s on busy cores
    die_with_parent(parent)

    def watch():  # where the kernel cannot do it (not Linux)
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)  # the sweep died: its runs are redone when it is resumed

    threading.Thread(target=watch, daemon=True).start()


def _run_side_by_side(p: StatePreset, out: Path, todo: list, workers: int, report) -> None:
    """The runs in ``workers`` spawned processes of one torch thread each, in ``todo``'s order."""
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor, as_completed

    before = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = "1"  # read by the children's torch at import
    try:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            max_workers=workers, mp_context=ctx, initializer=_worker_start, initargs=(os.getpid(),)
        ) as pool:
            futures = {pool.submit(_run_one, p.settings(*job), run_path(out, *job)): job for job in todo}
            for future in as_completed(futures):
                report(futures[future], future.result())
    finally:
        if before is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = before


def _summary(r: dict) -> str:
    if "coverage" in r:
        return f"coverage {r['coverage']}/7"
    return ", ".join(f"{name} {v['return']:.1f}" for name, v in r["tasks"].items())


__all__ = [
    "STATE_PRESETS",
    "StateExperimentConfig",
    "StateExperimentError",
    "StatePreset",
    "mean_se",
    "run_path",
    "run_sweep",
]
