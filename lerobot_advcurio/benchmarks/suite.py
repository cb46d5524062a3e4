"""What ``advcurio-benchmark`` runs: the speed goals of the project, measured in one run on this machine.

Examples::

    advcurio-benchmark                       # everything
    advcurio-benchmark --only=env --output=outputs/bench.json

Sections (``--only`` takes a comma list):

- ``env``: sim steps per second with 48x64 pixels in one process, resets included (goal >= 300),
  and the split into physics and rendering.
- ``collect``: random collection of 100 episodes x 30 steps including the LeRobotDataset writing
  and video encoding (goal <= 30 s on 2 cores).
- ``train``: one advcurio training step (forward + backward + Adam), L1 only vs L1 + GAN (goal:
  ratio <= 1.35 in time and in memory). Memory = bytes of activations saved for backward (exact
  and device independent); on CUDA also the allocator's peak. And the step's achieved rate: GFLOP
  per step (FlopCounterMode), seconds per step, GFLOP/s, this run's fp32 matmul GFLOP/s and their
  ratio (goals: ``tiny`` >= 0.30, ``small`` >= 0.60). Where the device computes bf16 natively, also
  the same L1 + GAN step under bf16 autocast (what LeRobot's ``--accelerator.mixed_precision=bf16``
  runs), timed in turns with the fp32 one: ``bf16_speedup``, no goal.
- ``planning``: one replan (CEM, 200 samples x 3 iterations, H = 10, 48x64) for a bare predictor
  rollout of the same candidates, curiosity (goals <= 1 s tiny, <= 5 s small on 2 cores;
  curiosity/rollout <= 1.2) and disagreement with K = 1, 2, 4, 8 (goal >= 0.8 K x rollout), with
  FLOPs per replan (torch's FlopCounterMode: convolutions and matmuls) and the achieved GFLOP/s
  against a measured matmul, in fp32 and with bf16 autocast, plus how often bf16 and fp32 scoring
  pick the same elites. Candidates are scored in ``cem_workers`` threads (default: one per core
  this process claimed on CPU), the bare rollout in the same threads and convolution layout (``conv_layout``:
  fp32 on CPU plans in the ``mixed`` layout). On a GPU the same runs use CUDA.
- ``collect_curious``: curious collection with an untrained policy of each preset at the default
  CEM budget, as ``advcurio-collect --policy=curious`` runs it (staging and video dataset included),
  in episodes per hour with ``--curious_num_envs`` envs side by side vs one env (goal >= 1.5x), the
  share of the collection's wall time spent planning (goal >= 0.9), and whether both wrote the
  same dataset (they must: side by side changes when episodes run, not what they hold). The two
  collections run in turn, ``--curious_repeats`` rounds; the speed-up is the paired ratio. With
  it, how the time of one candidate's scoring falls with the batch it is scored in (64 vs 256
  candidates in one forward pass, one thread): what batching episodes can gain at most.
- ``experiment``: the ``tiny`` experiment (``advcurio-experiment --preset=tiny``) in this process,
  each stage's wall time against its pure compute measured in the same run: training steps
  (lerobot-train's ``update_policy``; online refits), replans (``AdvCurioPolicy.plan``), evaluation rollouts
  (the predictor and discriminator forward passes) and sim steps. Per stage kind: the overhead
  share (goal <= 0.15) and, for fine-tunes, the seconds a stage adds to its training steps
  (goal <= 2 s); and the whole run's wall time (``--experiment_subprocess`` adds the same run
  with a ``lerobot-train`` process per training stage, for comparison).
- ``contended``: ``tiny`` training steps/s (batch 4) of two trainings started together, each its own
  process started as lerobot-train starts, against one alone (goal: each >= 0.4x; fair share is
  0.5x; ``benchmarks.contention``).
- ``rollout``: frames ``lerobot-rollout`` records / frames commanded on the sim robot at 10 fps
  for 10 s with ``tiny``, synchronous inference against ``--inference.type=rtc`` (goal 1.0;
  ``benchmarks.rollout``).

Variants that a goal compares (L1 vs L1 + GAN; bare rollout, curiosity, disagreement) are timed in
turn, round by round (``--repeats`` rounds): times are each variant's best round, ratios the median
of the per-round ratios, so that the machine's speed drifting between runs stays out of them.
"""

from __future__ import annotations

import os
import platform
import shutil
import statistics
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_advcurio.benchmarks.models import _policy, _sim_stats, _synthetic_batch
from lerobot_advcurio.sim.spec import IMAGE_SIZE
from lerobot_advcurio.threads import claim, single_thread_worker

SECTIONS = ("env", "collect", "train", "planning", "collect_curious", "experiment", "contended", "rollout")


@dataclass
class BenchmarkConfig:
    """What `advcurio-benchmark` times (the sections) and how often; goals are ratios within one run.

    Args:
    only: comma-separated sections to run (``env``, ``collect``, ``train``, ``planning``,
        ``collect_curious``, ``experiment``, ``contended``, ``rollout``); empty = all.
    output: write the results as JSON to this file as well as printing them.
    env_episodes: episodes of 30 steps for the env section.
    collect_episodes: episodes for the collect section (the goal is stated for 100).
    domain: sim domain to measure.
    presets: model presets for the train and planning sections.
    train_batch_size: batch size of the train section.
    repeats: timings are the best of this many runs.
    device: ``auto`` (cuda if present), ``cpu`` or ``cuda``.
    ensemble_sizes: K values of the disagreement objective.
    disagreement_presets: presets for which disagreement is measured (K=8 small is slow on CPU).
    precisions: planning variants to time: a comma list of ``fp32``, ``bf16``, ``bf16_channels_last``
        (CPU only), or ``auto``: all of them where the device computes bf16 natively (a CUDA GPU
        with bf16, a CPU with AVX512-BF16 / AMX), else fp32 only (emulated bf16 is many times
        slower and never the default there).
    curious_episodes: episodes per curious collection run (collect_curious).
    curious_episode_length: steps per episode of those runs.
    curious_num_envs: envs side by side, compared with one env (collect_curious).
    curious_repeats: rounds of the collect_curious comparison (each runs both collections).
    experiment_subprocess: also run the tiny experiment with ``--subprocess_training`` (experiment).
    """

    only: str = ""
    output: str | None = None
    env_episodes: int = 20
    collect_episodes: int = 100
    domain: str = "A"
    presets: str = "tiny,small"
    train_batch_size: int = 8
    repeats: int = 5
    device: str = "auto"
    ensemble_sizes: str = "1,2,4,8"
    disagreement_presets: str = "tiny"
    precisions: str = "auto"
    curious_episodes: int = 4
    curious_episode_length: int = 6
    curious_num_envs: int = 4
    curious_repeats: int = 2
    experiment_subprocess: bool = False


def bench_env(cfg: BenchmarkConfig) -> dict:
    from lerobot_advcurio.sim.env import BinArmEnv

    env = BinArmEnv(domain=cfg.domain, image_size=IMAGE_SIZE)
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
    from lerobot_advcurio.data.collect import CollectionSpec, collect
    from lerobot_advcurio.data.random_policy import RandomPolicy
    from lerobot_advcurio.sim.env import BinArmEnv

    tmp = Path(tempfile.mkdtemp(prefix="advcurio-bench-"))
    try:
        spec = CollectionSpec(
            domain=cfg.domain,
            policy="random",
            seed=0,
            image_size=IMAGE_SIZE,
            video=True,
            episode_length=30,
            autograsp=True,
            repo_id="local/advcurio_benchmark",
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


def _device(cfg: BenchmarkConfig):
    import torch

    if cfg.device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(cfg.device)


def _interleaved_times(fns: dict, repeats: int) -> dict[str, list[float]]:
    """Seconds of each of ``fns`` over ``repeats`` rounds, every round running each fn once in
    turn. Ratios of the same round are paired: this machine's speed drifts by tens of percent
    within minutes, so timing one variant after the other would put the drift into the ratio."""
    import torch

    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            if torch.cuda.is_available():
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            fn()
            if torch.cuda.is_available():
                torch.cuda.synchronize()
            times[name].append(time.perf_counter() - t0)
    return times


def _paired_ratio(times: list[float], base: list[float]) -> float:
    """Median over rounds of ``times[i] / base[i]`` (see :func:`_interleaved_times`)."""
    return statistics.median(t / b for t, b in zip(times, base, strict=True))


def bench_train(cfg: BenchmarkConfig) -> dict:
    import torch

    device = _device(cfg)
    out: dict = {"device": str(device), "batch_size": cfg.train_batch_size, "torch_threads": torch.get_num_threads()}
    rates = _matmul_gflops(device)
    matmul = rates["float32"]
    out["matmul_gflops_fp32"] = matmul
    if "bfloat16" in rates:
        out["matmul_gflops_bf16"] = rates["bfloat16"]
    for preset in [p.strip() for p in cfg.presets.split(",") if p.strip()]:
        row, steps = {}, {}
        for name, overrides in (("l1_only", {"adv_weight": 0.0, "discriminator_weight": 0.0}), ("l1_gan", {})):
            torch.manual_seed(0)
            policy = _policy(preset, device, **overrides).train()
            opt = torch.optim.Adam(policy.get_optim_params())
            batch = _synthetic_batch(policy, cfg.train_batch_size, device)
            saved = [0]

            def pack(t, saved=saved):
                saved[0] += t.numel() * t.element_size()
                return t

            def step(policy=policy, opt=opt, batch=batch):
                loss, _ = policy.forward(batch)
                opt.zero_grad()
                loss.backward()
                opt.step()

            step()  # warm-up
            if name == "l1_gan" and _native_bf16(device):
                # the same policy's step as LeRobot's --accelerator.mixed_precision=bf16 runs it
                # (the forward under bf16 autocast)
                def step_bf16(policy=policy, opt=opt, batch=batch, device=device):
                    with torch.autocast(device.type, dtype=torch.bfloat16):
                        loss, _ = policy.forward(batch)
                    opt.zero_grad()
                    loss.backward()
                    opt.step()

                step_bf16()
                steps["l1_gan_bf16"] = step_bf16
            with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
                loss, _ = policy.forward(batch)
            del loss
            row[f"{name}_saved_activation_mb"] = saved[0] / 2**20
            row[f"{name}_gflop_per_step"] = _train_step_flops(policy, batch) / 1e9
            steps[name] = step
        times = _interleaved_times(steps, cfg.repeats)
        for name, t in times.items():
            row[f"{name}_step_s"] = min(t)
            if name == "l1_gan_bf16":
                continue
            if device.type == "cuda":  # one more step on its own for the allocator's peak
                torch.cuda.reset_peak_memory_stats()
                steps[name]()
                row[f"{name}_cuda_peak_mb"] = torch.cuda.max_memory_allocated() / 2**20
        # the achieved rate of a training step (forward, backward, Adam) against this run's fp32 matmul
        row["gflops_per_s"] = row["l1_gan_gflop_per_step"] / row["l1_gan_step_s"]
        row["of_matmul"] = row["gflops_per_s"] / matmul
        row["goal_of_matmul"] = TRAIN_RATE_GOALS.get(preset)
        row["time_ratio"] = _paired_ratio(times["l1_gan"], times["l1_only"])
        if "l1_gan_bf16" in times:  # fp32 step time / bf16 step time, paired by round
            row["bf16_speedup"] = 1.0 / _paired_ratio(times["l1_gan_bf16"], times["l1_gan"])
        row["memory_ratio"] = row["l1_gan_saved_activation_mb"] / row["l1_only_saved_activation_mb"]
        row["goal_ratio"] = 1.35
        out[preset] = row
    return out


# achieved GFLOP/s of a training step as a share of the same run's fp32 matmul rate (issue: training
# at the machine's speed); presets without an entry are measured without a goal
TRAIN_RATE_GOALS = {"tiny": 0.30, "small": 0.60}


def _train_step_flops(policy, batch) -> float:
    """FLOPs of one training step's forward and backward (torch's FlopCounterMode: convolutions and
    matmuls; Adam's elementwise update is not counted)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        loss, _ = policy.forward(batch)
        loss.backward()
    policy.zero_grad(set_to_none=True)
    return float(counter.get_total_flops())


def _native_bf16(device) -> bool:
    """Whether ``device`` computes bf16 natively (a GPU with bf16; a CPU with AVX512-BF16 or AMX)."""
    import torch

    from lerobot_advcurio.policy.configuration_advcurio import native_cpu_bf16

    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    return device.type == "cpu" and native_cpu_bf16()


def _matmul_gflops(device) -> dict:
    import torch

    from lerobot_advcurio.policy.configuration_advcurio import native_cpu_bf16

    res = {}
    # bf16 only where it is native: emulated, a 2048^3 bf16 matmul takes tens of seconds a round
    native = device.type == "cuda" or native_cpu_bf16()
    for dtype in (torch.float32, torch.bfloat16) if native else (torch.float32,):
        n = 2048
        a = torch.randn(n, n, device=device, dtype=dtype)
        b = torch.randn(n, n, device=device, dtype=dtype)
        a @ b
        secs = min(_interleaved_times({"matmul": lambda a=a, b=b: a @ b}, 5)["matmul"])
        res[str(dtype).replace("torch.", "")] = 2 * n**3 / secs / 1e9
    return res


def _replan_timer(policy, device):
    import torch

    obs = {
        "observation.images.top": torch.rand(1, 3, 48, 64, device=device),
        "observation.state": torch.randn(1, 5, device=device),
    }
    policy.reset()
    policy._observe(obs)

    def replan():
        with torch.inference_mode():
            policy.predict_action_chunk(obs)

    return replan, obs


def _replan_flops(policy, obs) -> float:
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    # FlopCounterMode cannot see through spectral norm under inference_mode: count with no_grad.
    # It is a dispatch mode of the calling thread: count with the scoring in this thread.
    workers, policy.config.cem_workers = policy.config.cem_workers, 1
    try:
        with torch.no_grad(), FlopCounterMode(display=False) as counter:
            policy.predict_action_chunk(obs)
    finally:
        policy.config.cem_workers = workers
    return counter.get_total_flops()


def _elite_agreement(preset: str, device, n: int = 200, elites: int = 10) -> float:
    """Fraction of the fp32 top-``elites`` candidates that bf16 autocast scoring also picks."""
    import torch

    torch.manual_seed(0)
    policy = _policy(preset, device).eval()
    c = policy.config
    context = torch.rand(1, c.context_frames, 3, 48, 64, device=device).expand(n, -1, -1, -1, -1)
    states = torch.randn(1, c.context_frames, 5, device=device).expand(n, -1, -1)
    acts = torch.rand(n, c.context_frames - 1 + c.horizon, 5, device=device) * 2 - 1
    picks = []
    for bf16 in (False, True):
        policy.config.cem_bf16 = bf16
        with torch.inference_mode():
            scores = policy.score(context, acts, states)
        picks.append(set(scores.topk(elites, largest=False).indices.tolist()))
    return len(picks[0] & picks[1]) / elites


def bench_planning(cfg: BenchmarkConfig) -> dict:
    """Replan latency per objective; disagreement with K ensemble members (tiny preset)."""
    import torch

    from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig

    device = _device(cfg)
    out: dict = {
        "device": str(device),
        "threads": torch.get_num_threads(),
        "matmul_gflops": _matmul_gflops(device),
        "cem": "200 samples x 3 iterations, 10 elites, H=10, 48x64, chunk 64, context encoded once",
        "workers": AdvCurioConfig(device=str(device)).cem_workers_for(device),
        "default_precision": {
            preset: "bf16" if AdvCurioConfig(preset=preset, device=str(device)).planning_bf16(device) else "fp32"
            for preset in ("tiny", "small", "paper")
        },
    }
    # fp32 and bf16 autocast in the layout planning picks (channels_last=None: "mixed" for fp32 on
    # CPU); on CPU also every conv channels-last + bf16 (rollout and curiosity only).
    modes = _precisions(cfg, device)
    for preset in [p.strip() for p in cfg.presets.split(",") if p.strip()]:
        row: dict = {}
        for mode in modes:
            res: dict = {}
            bf16, channels_last = mode.startswith("bf16"), mode.endswith("channels_last")
            runs = [("rollout", {}), ("curiosity", {})]
            if preset in cfg.disagreement_presets.split(",") and not channels_last:
                runs += [(f"disagreement_k{k}", {"ensemble_size": k}) for k in _ints(cfg.ensemble_sizes)]
            timers: dict = {}
            for name, extra in runs:
                objective = "curiosity" if name == "rollout" else name.split("_")[0]
                k = extra.get("ensemble_size", 1)
                if objective == "disagreement" and k == 1:  # one member: the variance is 0 by definition
                    res[name] = {"note": "K=1 is a bare rollout"}
                    continue
                torch.manual_seed(0)
                policy = _policy(
                    preset,
                    device,
                    cem_bf16=bf16,
                    channels_last=True if channels_last else None,
                    planning_objective="disagreement" if (objective == "disagreement" and k > 1) else "curiosity",
                    **extra,
                ).eval()
                if name == "rollout":
                    timers[name] = _bare_rollout(policy, device, bf16)
                    res[name] = {"conv_layout": policy.config.planning_layout(device)}
                    continue
                replan, obs = _replan_timer(policy, device)
                replan()
                res[name] = {"gflop_per_replan": _replan_flops(policy, obs) / 1e9}
                timers[name] = replan
            # all variants timed in turn, round by round: the ratios to the bare rollout are paired
            times = _interleaved_times(timers, cfg.repeats)
            for name, r in res.items():
                t = times.get(name, times["rollout"])  # K=1 disagreement: the bare rollout
                r["replan_s"] = min(t)
                r["over_rollout"] = _paired_ratio(t, times["rollout"])
                if "gflop_per_replan" in r:
                    r["achieved_gflops"] = r["gflop_per_replan"] / r["replan_s"]
            row[mode] = res
        if "bf16" in modes:
            row["bf16_elite_agreement"] = _elite_agreement(preset, device)
        row["goals"] = {
            "curiosity_replan_s": {"tiny": 1.0, "small": 5.0}.get(preset),
            "curiosity_over_rollout_max": 1.2,
            "disagreement_k_over_rollout_min": "0.8 * K",
        }
        out[preset] = row
    return out


def _precisions(cfg: BenchmarkConfig, device) -> tuple[str, ...]:
    """The planning variants ``--precisions`` asks for on ``device``."""
    import torch

    from lerobot_advcurio.policy.configuration_advcurio import native_cpu_bf16

    valid = ("fp32", "bf16", "bf16_channels_last") if device.type == "cpu" else ("fp32", "bf16")
    if cfg.precisions.strip() == "auto":
        native = torch.cuda.is_bf16_supported() if device.type == "cuda" else native_cpu_bf16()
        return valid if native else ("fp32",)
    modes = tuple(m.strip() for m in cfg.precisions.split(",") if m.strip())
    unknown = [m for m in modes if m not in valid]
    if unknown or not modes:
        raise ValueError(
            f"--precisions={cfg.precisions!r}: valid on {device.type} are auto or a comma list of {', '.join(valid)}"
        )
    return modes


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def _bare_rollout(policy, device, bf16: bool):
    """The predictor alone on as many candidates as one replan (samples x iterations), from one
    context encoded once, in the same chunks and worker threads as planning."""
    import torch

    from lerobot_advcurio.planning.cem import map_chunks

    c = policy.config
    policy.predictor.set_planning_layout(c.planning_layout(device))  # the layout planning uses
    n = c.cem_samples * c.cem_iterations
    context = torch.rand(1, c.context_frames, 3, 48, 64, device=device)
    past = torch.rand(1, c.context_frames - 1, 5, device=device) * 2 - 1
    states = torch.randn(1, c.context_frames, 5, device=device)
    future = torch.rand(n, c.horizon, 5, device=device) * 2 - 1
    index = torch.zeros(n, dtype=torch.long, device=device)

    def autocast():
        return torch.autocast(device.type, torch.bfloat16, enabled=bf16)

    def rollout():
        with torch.inference_mode():
            with autocast():
                encoding = policy.predictor.encode_context(context, past, states)

            def chunk(sl):
                with autocast():  # thread-local: entered in each worker
                    return policy.predictor.rollout(encoding, future[sl], index[sl])

            map_chunks(chunk, n, c.cem_chunk_size, c.cem_workers_for(device))

    rollout()
    return rollout


def _curious_actor(preset: str, device, task: str):
    """An untrained advcurio policy of ``preset`` with its processors, as ``advcurio-collect`` runs one."""
    import torch
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_advcurio.policy.runner import EnvPolicy

    torch.manual_seed(0)
    policy = _policy(preset, device).eval()
    pre, post = make_pre_post_processors(policy.config, dataset_stats=_sim_stats())
    return EnvPolicy(policy, pre, post, task=task)


def _scoring_scaling(policy, device, sizes=(64, 256), repeats: int = 3) -> dict:
    """Milliseconds per candidate when ``sizes`` candidates are scored in one forward pass, in one
    thread (as one CEM worker scores them): what a larger batch saves per candidate."""
    import torch

    c = policy.config
    g = torch.Generator().manual_seed(0)
    state_dim = c.robot_state_feature.shape[0]
    ctx = torch.rand(1, c.context_frames, 3, 48, 64, generator=g).to(device)
    states = torch.randn(1, c.context_frames, state_dim, generator=g).to(device)
    past = (torch.rand(1, c.context_frames - 1, c.action_dim, generator=g) * 2 - 1).to(device)

    def measure() -> dict:
        with torch.inference_mode():
            enc = policy.encode_context(ctx, past, states)
            out = {}
            for n in sizes:
                cand = (torch.rand(n, c.horizon, c.action_dim, generator=g) * 2 - 1).to(device)
                index = torch.zeros(n, dtype=torch.long, device=device)
                policy.score_candidates(enc, ctx, past, cand, index)  # warm-up
                times = _interleaved_times(
                    {"score": lambda cand=cand, index=index: policy.score_candidates(enc, ctx, past, cand, index)},
                    repeats,
                )["score"]
                out[str(n)] = min(times) / n * 1e3
        return out

    # in one single-threaded worker thread, as a CEM worker scores (the process-wide count stays)
    with ThreadPoolExecutor(1, initializer=single_thread_worker) as pool:
        return pool.submit(measure).result()


def bench_collect_curious(cfg: BenchmarkConfig) -> dict:
    """Curious collection, ``curious_num_envs`` envs side by side vs one, each run timed whole
    (reset, planning, sim, staging, dataset writing) and its time inside ``AdvCurioPolicy.plan``."""
    from lerobot_advcurio.data.collect import CollectionSpec, collect
    from lerobot_advcurio.sim.domains import get_domain
    from lerobot_advcurio.sim.env import BinArmEnv

    device = _device(cfg)
    n_envs = cfg.curious_num_envs
    out: dict = {
        "device": str(device),
        "episodes": cfg.curious_episodes,
        "episode_length": cfg.curious_episode_length,
        "num_envs": n_envs,
        "goal_speedup": 1.5,
        "goal_planning_share": 0.9,
    }
    tmp = Path(tempfile.mkdtemp(prefix="advcurio-bench-curious-"))
    try:
        for preset in [name.strip() for name in cfg.presets.split(",") if name.strip()]:
            actor = _curious_actor(preset, device, get_domain(cfg.domain).task)
            c = actor.policy.config
            planning = [0.0]
            plan = actor.policy.plan

            def timed(*args, plan=plan, **kwargs):
                t0 = time.perf_counter()
                try:
                    return plan(*args, **kwargs)
                finally:
                    planning[0] += time.perf_counter() - t0  # noqa: B023  (used within this iteration)

            actor.policy.plan = timed  # select_action and select_actions both plan through it
            spec = CollectionSpec(
                domain=cfg.domain,
                policy=f"curious:{preset}",
                seed=0,
                image_size=IMAGE_SIZE,
                video=True,
                episode_length=cfg.curious_episode_length,
                autograsp=True,
                repo_id="local/advcurio_benchmark_curious",
            )
            row: dict = {
                "cem": f"{c.cem_samples} samples x {c.cem_iterations} iterations, chunk {c.cem_chunk_size}, "
                f"{c.cem_workers_for(device)} workers, replan every {c.replan_interval} steps"
            }
            roots: dict = {}
            shares: dict = {1: [], n_envs: []}

            def run_with(
                envs_n: int, preset=preset, spec=spec, roots=roots, shares=shares, planning=planning, actor=actor
            ):
                envs = [
                    BinArmEnv(domain=cfg.domain, image_size=IMAGE_SIZE, episode_length=cfg.curious_episode_length)
                    for _ in range(envs_n)
                ]
                if envs_n in roots:
                    shutil.rmtree(roots[envs_n])
                roots[envs_n] = tmp / f"{preset}_{envs_n}"
                planning[0] = 0.0
                start = time.perf_counter()
                try:
                    collect(envs, actor, spec, roots[envs_n], cfg.curious_episodes, progress=False)
                finally:
                    for env in envs:
                        env.close()
                shares[envs_n].append(planning[0] / (time.perf_counter() - start))

            # one env and n envs in turn, round by round: the ratio is paired (see _interleaved_times)
            times = _interleaved_times({1: lambda: run_with(1), n_envs: lambda: run_with(n_envs)}, cfg.curious_repeats)
            for envs_n in (1, n_envs):
                best = min(range(len(times[envs_n])), key=times[envs_n].__getitem__)
                row[f"envs_{envs_n}"] = {
                    "seconds": times[envs_n][best],
                    "episodes_per_hour": cfg.curious_episodes * 3600 / times[envs_n][best],
                    "planning_share": shares[envs_n][best],
                    "rounds_seconds": times[envs_n],
                }
            row["speedup"] = _paired_ratio(times[1], times[n_envs])  # one env's time over n envs'
            row["same_data"] = _dataset_files(roots[1]) == _dataset_files(roots[n_envs])
            row["scoring_ms_per_candidate"] = _scoring_scaling(actor.policy, device)
            row["batching_gain_at_most"] = (
                row["scoring_ms_per_candidate"]["64"] / row["scoring_ms_per_candidate"]["256"]
            )
            del actor.policy.plan
            out[preset] = row
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


class _ComputeMeter:
    """Seconds spent inside metered functions, per experiment stage and kind of compute.

    Only the outermost metered call counts (a predictor forward inside a training step is the
    step's), and time goes to the stage that is running (:meth:`stage`)."""

    def __init__(self):
        self.current: str | None = None
        self.depth = 0
        self.seconds: dict[str, dict[str, float]] = {}

    def wrap(self, fn, kind: str):
        import functools

        meter = self

        @functools.wraps(fn)
        def metered(*args, **kwargs):
            if meter.depth or meter.current is None:
                return fn(*args, **kwargs)
            meter.depth += 1
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                meter.depth -= 1
                per = meter.seconds.setdefault(meter.current, {})
                per[kind] = per.get(kind, 0.0) + time.perf_counter() - start

        return metered


def _run_tiny_experiment(out: Path, subprocess_training: bool, meter: _ComputeMeter | None = None) -> dict:
    """The tiny experiment into ``out``: its wall time and, with ``meter``, each stage's (with its kind
    from the plan)."""
    from lerobot_advcurio.experiments.transfer.experiment import Experiment, ExperimentConfig

    exp = Experiment(
        ExperimentConfig(preset="tiny", output_dir=str(out), progress=False, subprocess_training=subprocess_training)
    )
    walls: dict[str, float] = {}
    kinds: dict[str, str] = {}
    run_stage = exp.runner.run_stage

    def timed_stage(stage):
        if meter is not None:
            meter.current = stage.name
        try:
            result = run_stage(stage)
        finally:
            if meter is not None:
                meter.current = None
        walls[stage.name], kinds[stage.name] = result["seconds"], stage.kind
        return result

    exp.runner.run_stage = timed_stage
    start = time.perf_counter()
    exp.run()
    return {"seconds": time.perf_counter() - start, "stages": walls, "kinds": kinds}


def bench_experiment(cfg: BenchmarkConfig) -> dict:
    """The tiny experiment, per stage kind: wall time against pure compute (see the module docstring)."""
    import contextlib
    import io

    import lerobot.scripts.lerobot_train as lerobot_train

    from lerobot_advcurio.models.discriminator import TrajectoryDiscriminator
    from lerobot_advcurio.models.predictor import FlowPredictor
    from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy
    from lerobot_advcurio.policy.online import OnlineRefit
    from lerobot_advcurio.sim.env import BinArmEnv

    meter = _ComputeMeter()
    patches = [
        (lerobot_train, "update_policy", "train_steps"),
        (AdvCurioPolicy, "plan", "replans"),
        (OnlineRefit, "_refit", "refits"),
        (FlowPredictor, "__call__", "rollouts"),
        (TrajectoryDiscriminator, "__call__", "rollouts"),
        (BinArmEnv, "step", "sim"),
        (BinArmEnv, "reset", "sim"),
    ]
    saved = [(owner, name, owner.__dict__.get(name)) for owner, name, _ in patches]  # None: inherited
    tmp = Path(tempfile.mkdtemp(prefix="advcurio-bench-experiment-"))
    out: dict = {"preset": "tiny", "goal_overhead_share": 0.15, "goal_finetune_added_s": 2.0}
    try:
        for owner, name, kind in patches:
            setattr(owner, name, meter.wrap(getattr(owner, name), kind))
        with contextlib.redirect_stdout(io.StringIO()):
            run = _run_tiny_experiment(tmp / "in_process", False, meter)
    finally:
        for owner, name, fn in saved:
            if fn is None:
                delattr(owner, name)
            else:
                setattr(owner, name, fn)
    out["seconds"] = run["seconds"]
    kinds: dict = {}
    for name, wall in run["stages"].items():
        compute = meter.seconds.get(name, {})
        row = kinds.setdefault(run["kinds"][name], {"stages": 0, "wall_s": 0.0, "compute_s": {}, "added_s": []})
        row["stages"] += 1
        row["wall_s"] += wall
        for kind, seconds in compute.items():
            row["compute_s"][kind] = row["compute_s"].get(kind, 0.0) + seconds
        row["added_s"].append(wall - sum(compute.values()))
    for row in kinds.values():
        total = sum(row["compute_s"].values())
        row["overhead_share"] = 1 - total / row["wall_s"] if row["wall_s"] > 0 else 0.0
        row["added_s_max"] = max(row.pop("added_s"))
    out["stage_kinds"] = kinds
    out["outside_stages_s"] = run["seconds"] - sum(run["stages"].values())
    if cfg.experiment_subprocess:
        shutil.rmtree(tmp / "in_process", ignore_errors=True)
        with contextlib.redirect_stdout(io.StringIO()):
            out["subprocess_training_seconds"] = _run_tiny_experiment(tmp / "subprocess", True)["seconds"]
    shutil.rmtree(tmp, ignore_errors=True)
    return out


def bench_contended(cfg: BenchmarkConfig) -> dict:
    from lerobot_advcurio.benchmarks.contention import measure

    return measure(steps=30, preset="tiny", batch_size=4)


def bench_rollout(cfg: BenchmarkConfig) -> dict:
    from lerobot_advcurio.benchmarks.rollout import measure

    return measure(fps=10, seconds=10.0)


def _dataset_files(root: Path) -> dict:
    """Every file under ``root``: its bytes, or a parquet file's table without its schema metadata
    (which holds the ``datasets`` library's random fingerprint)."""
    import pyarrow.parquet as pq

    return {
        str(p.relative_to(root)): pq.read_table(p).replace_schema_metadata(None)
        if p.suffix == ".parquet"
        else p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def run(cfg: BenchmarkConfig) -> dict:
    chosen = [s.strip() for s in cfg.only.split(",") if s.strip()] or list(SECTIONS)
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown benchmark section(s) {unknown}: valid are {', '.join(SECTIONS)}")
    for name in (
        "env_episodes",
        "collect_episodes",
        "train_batch_size",
        "repeats",
        "curious_episodes",
        "curious_repeats",
    ):
        if getattr(cfg, name) < 1:
            raise ValueError(f"--{name} must be >= 1, got {getattr(cfg, name)}")
    if "planning" in chosen:
        _precisions(cfg, _device(cfg))  # a bad --precisions fails before any section runs
    if "collect_curious" in chosen and (cfg.curious_episode_length < 2 or cfg.curious_num_envs < 2):
        raise ValueError(
            f"--curious_episode_length and --curious_num_envs (compared with one env) must be >= 2, "
            f"got {cfg.curious_episode_length} and {cfg.curious_num_envs}"
        )
    results: dict = {"machine": _machine()}
    runners = {
        "env": bench_env,
        "collect": bench_collect,
        "train": bench_train,
        "planning": bench_planning,
        "collect_curious": bench_collect_curious,
        "experiment": bench_experiment,
        "contended": bench_contended,
        "rollout": bench_rollout,
    }
    for name in chosen:
        t0 = time.perf_counter()
        results[name] = runners[name](cfg)
        print(f"[{name}] done in {time.perf_counter() - t0:.0f} s", flush=True)
    return results


def _cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _machine() -> dict:
    """What the timings depend on: CPU model and SIMD level (bf16 / AMX or not), torch version.
    Timings from machines that differ here are not comparable (the goals were set on 2 cores
    with AVX-512 + AMX)."""
    import torch

    from lerobot_advcurio.policy.configuration_advcurio import native_cpu_bf16

    return {
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "cpu_model": _cpu_model(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "native_cpu_bf16": native_cpu_bf16(),
        "torch_threads": claim().as_dict(),
        "torch": torch.__version__,
        "python": platform.python_version(),
    }
