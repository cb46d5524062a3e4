"""Batched, bounded cross-entropy method over action sequences.

The objective is minimised. Every candidate of every batch element is scored in one flat batch
(split into ``chunk_size`` pieces only to bound memory, which does not change the result).
Actions are sampled in blocks held for ``repeat`` steps (visual_foresight: 5 actions x repeat 3).
``noise_correlation`` > 0 draws temporally correlated noise (AR(1) over the blocks, unit marginal
variance), visual_foresight's option for smoother, more exploratory sequences.
``execute="best"`` returns the best-scoring candidate of the last iteration (what
visual_foresight executes); ``"mean"`` returns the last refitted mean of the elites, which is
smoother but shrinks the actions towards the initial mean when few iterations are run.
``workers`` > 1 scores the candidates in that many threads, each on its own share and itself
single-threaded (on a CPU, whole rollouts per core scale better than splitting every small
operation across the cores); the scores are the same. The workers never change torch's
process-wide thread count (``lerobot_advcurio.threads``).
``cem_plan_each`` plans several independent problems (e.g. the contexts of episodes run side by
side) in one call, each exactly as it would be planned alone, with the chunks of all of them
scored together in the worker threads.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_advcurio.threads import can_pin_worker_threads, single_thread_worker

# objective(candidates (N, H, A), batch_index (N,)) -> scores (N,); lower is better
Objective = Callable[[Tensor, Tensor], Tensor]
# feasible(samples (N, H, a), batch_index (N,)) -> the candidates the robot will execute (N, H, A)
Feasible = Callable[[Tensor, Tensor], Tensor]


@dataclass(frozen=True)
class CEMConfig:
    samples: int = 200
    iterations: int = 3
    elites: int = 10
    # the random-collection spread in [-1, 1] action units: visual_foresight starts CEM from the
    # random-collection distribution, so curiosity chooses among random-like candidates
    init_std: float = 1.0
    min_std: float = 0.05
    repeat: int = 1
    chunk_size: int = 256
    noise_correlation: float = 0.0
    execute: str = "best"
    workers: int = 1

    def __post_init__(self):
        if self.execute not in ("best", "mean"):
            raise ValueError(f"execute must be 'best' or 'mean', got {self.execute!r}")
        if not 0.0 <= self.noise_correlation < 1.0:
            raise ValueError(f"noise_correlation must be in [0, 1), got {self.noise_correlation}")
        if not 1 <= self.elites <= self.samples:
            raise ValueError(f"elites ({self.elites}) must be in [1, samples={self.samples}]")
        if self.iterations < 1 or self.repeat < 1 or self.chunk_size < 1 or self.workers < 1:
            raise ValueError("iterations, repeat, chunk_size and workers must be >= 1")


_THREAD_PREFIX = "advcurio-cem"
_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()


def _pool(workers: int) -> ThreadPoolExecutor:
    with _POOLS_LOCK:
        if workers not in _POOLS:
            # each scoring thread runs single-threaded from its start; torch's process-wide count is
            # never changed here (oneDNN and the other processes on the cores rely on it staying put)
            _POOLS[workers] = ThreadPoolExecutor(
                workers, thread_name_prefix=_THREAD_PREFIX, initializer=single_thread_worker
            )
        return _POOLS[workers]


def usable_workers(workers: int) -> int:
    """``workers``, or 1 where a worker thread cannot be made single-threaded (then each of them would
    start a team of torch's threads and the cores would be oversubscribed)."""
    if workers > 1 and torch.get_num_threads() > 1 and not can_pin_worker_threads():
        return 1
    return workers


def map_chunks(fn: Callable[[slice], Tensor], n: int, chunk_size: int, workers: int = 1) -> list[Tensor]:
    """``[fn(s) for s in slices of range(n) of at most chunk_size]``, in order.

    With ``workers`` > 1 the range is cut into ``workers`` equal shares, each chunked and run in
    its own single-threaded worker thread, under the caller's grad / inference mode.
    ``fn`` must be safe to call concurrently (a model in eval mode is).
    """
    return map_jobs([(fn, n)], chunk_size, workers)[0]


def map_jobs(
    jobs: Sequence[tuple[Callable[[slice], Tensor], int]], chunk_size: int, workers: int = 1
) -> list[list[Tensor]]:
    """:func:`map_chunks` of several ``(fn, n)`` jobs at once, one list of outputs per job.

    Every job is cut exactly as ``map_chunks(fn, n, chunk_size, workers)`` alone cuts it, and each
    of its pieces runs in the same kind of thread (a pool thread with one intra-op torch thread,
    or the caller's thread where that job gets one worker), so each job's outputs do not depend on
    the other jobs; the shares of all jobs run in one pool of ``workers`` threads.
    """

    def chunks(start: int, stop: int) -> list[slice]:
        return [slice(i, min(i + chunk_size, stop)) for i in range(start, stop, chunk_size)]

    nested = threading.current_thread().name.startswith(_THREAD_PREFIX)
    workers = usable_workers(workers)
    # per job: its own worker count (as map_chunks would give it) and share bounds
    plans = []
    for _, n in jobs:
        w = 1 if nested else max(1, min(workers, n))  # nested: no pool inside a scoring thread (deadlock)
        plans.append((w, [round(i * n / w) for i in range(w + 1)]))
    inference, grad = torch.is_inference_mode_enabled(), torch.is_grad_enabled()

    def share(task: tuple[int, int]) -> list[Tensor]:
        j, w = task
        fn, bounds = jobs[j][0], plans[j][1]
        with torch.inference_mode(inference), torch.set_grad_enabled(grad):
            return [fn(s) for s in chunks(bounds[w], bounds[w + 1])]

    pooled = [(j, w) for j, (count, _) in enumerate(plans) if count > 1 for w in range(count)]
    futures = [_pool(workers).submit(share, task) for task in pooled]
    try:
        out: list[list[Tensor]] = [[] for _ in jobs]
        for j, (count, _) in enumerate(plans):  # one-worker jobs in this thread, as map_chunks runs them
            if count == 1:
                out[j] = [jobs[j][0](s) for s in chunks(0, jobs[j][1])]
        for (j, _), future in zip(pooled, futures, strict=True):  # in order: shares are consecutive
            out[j].extend(future.result())
        return out
    finally:
        for future in futures:
            future.cancel()


def score_chunked(objective: Objective, candidates: Tensor, index: Tensor, chunk_size: int, workers: int = 1) -> Tensor:
    """Score (N, H, A) candidates in pieces of ``chunk_size`` (in ``workers`` threads)."""
    scores = map_chunks(lambda s: objective(candidates[s], index[s]), candidates.shape[0], chunk_size, workers)
    return torch.cat(scores).float()


def cem_plan(
    objective: Objective,
    batch_size: int,
    horizon: int,
    action_dim: int,
    config: CEMConfig,
    low: float | Tensor = -1.0,
    high: float | Tensor = 1.0,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
    generator: torch.Generator | None = None,
    feasible: Feasible | None = None,
) -> tuple[Tensor, dict[str, Tensor]]:
    """Return the plan (B, H, A) and diagnostics.

    The sampling distribution lives over ``action_dim`` dims within [low, high]. With
    ``feasible``, every sample is turned into what the robot will execute before it is scored
    (e.g. motion clipped to the workspace, the gripper set by a rule: then ``A`` may exceed
    ``action_dim``); the distribution is refitted on the samples, and the returned plan is the
    feasible form of the chosen sample.

    ``info``: ``initial_mean_score`` (B,) mean score of the first iteration's candidates,
    ``plan_score`` (B,) score of the returned plan, ``best_score`` (B,) best candidate seen,
    ``tie_rate`` (B,) share of the first iteration's candidates whose score equals another's,
    ``first_candidates`` (B, n, H, A) and ``first_scores`` (B, n): the first iteration's
    (feasible) candidates, drawn from the initial distribution, and their scores.
    """
    search = _search(batch_size, horizon, action_dim, config, low, high, device, dtype, generator, feasible)
    try:
        request = next(search)
        while True:
            request = search.send(score_chunked(objective, *request, config.chunk_size, config.workers))
    except StopIteration as done:
        return done.value


@dataclass(frozen=True)
class Problem:
    """One planning problem of :func:`cem_plan_each`: its objective, feasible map and generator."""

    objective: Objective
    feasible: Feasible | None = None
    generator: torch.Generator | None = None


def cem_plan_each(
    problems: Sequence[Problem],
    horizon: int,
    action_dim: int,
    config: CEMConfig,
    low: float | Tensor = -1.0,
    high: float | Tensor = 1.0,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> tuple[Tensor, dict[str, Tensor]]:
    """Plan several independent problems in one call: the plans (B, H, A) and diagnostics as
    :func:`cem_plan` gives them, row ``b`` from ``problems[b]``.

    Each problem is planned exactly as ``cem_plan(p.objective, batch_size=1, ...,
    generator=p.generator, feasible=p.feasible)`` alone plans it: the same samples (from its own
    generator), the same chunks of its own candidates only, scored in the same kind of thread
    (:func:`map_jobs`). Only when they run changes: every iteration, the chunks of all problems
    are scored together in ``config.workers`` threads. So each plan is bit for bit the one it
    would get alone, whatever else is planned with it (floats of a batched convolution can depend
    on its batch; a problem's candidates never share a chunk with another's).
    """
    searches = [
        _search(1, horizon, action_dim, config, low, high, device, dtype, p.generator, p.feasible) for p in problems
    ]
    requests: list = [next(search) for search in searches]
    results: list = [None] * len(problems)
    while any(r is None for r in results):
        live = [k for k, r in enumerate(results) if r is None]
        jobs = [
            ((lambda sl, f=problems[k].objective, r=requests[k]: f(r[0][sl], r[1][sl])), requests[k][0].shape[0])
            for k in live
        ]
        for k, outputs in zip(live, map_jobs(jobs, config.chunk_size, config.workers), strict=True):
            try:
                requests[k] = searches[k].send(torch.cat(outputs).float())
            except StopIteration as done:
                results[k] = done.value
    plans = torch.cat([plan for plan, _ in results])
    info = {key: torch.cat([part[key] for _, part in results]) for key in results[0][1]}
    return plans, info


def _search(batch_size, horizon, action_dim, config, low, high, device, dtype, generator, feasible):
    """:func:`cem_plan` as a generator: yields ``(candidates, index)`` to score, is sent their
    scores (N,) and returns ``(plan, info)``."""
    if horizon % config.repeat:
        raise ValueError(f"horizon ({horizon}) must be a multiple of repeat ({config.repeat})")
    blocks = horizon // config.repeat
    low_t = torch.as_tensor(low, device=device, dtype=dtype)
    high_t = torch.as_tensor(high, device=device, dtype=dtype)
    mean = ((low_t + high_t) / 2).expand(batch_size, blocks, action_dim).clone()
    std = torch.full_like(mean, config.init_std) * ((high_t - low_t) / 2)
    n = config.samples
    index = torch.arange(batch_size, device=device).repeat_interleave(n)
    info: dict[str, Tensor] = {}
    best = torch.full((batch_size,), float("inf"), device=device)

    def expand(blocks_: Tensor) -> Tensor:
        return blocks_.repeat_interleave(config.repeat, dim=-2)

    def executed(samples_: Tensor, index_: Tensor) -> Tensor:
        """(b, m, blocks, a) samples -> (b * m, H, A) candidates as the robot will execute them."""
        flat_ = expand(samples_).reshape(-1, horizon, action_dim)
        return flat_ if feasible is None else feasible(flat_, index_)

    for it in range(config.iterations):
        noise = torch.randn(batch_size, n, blocks, action_dim, device=device, dtype=dtype, generator=generator)
        if config.noise_correlation > 0:
            rho = config.noise_correlation
            for t in range(1, blocks):  # AR(1): corr(noise_t, noise_t-1) = rho, variance stays 1
                noise[:, :, t] = rho * noise[:, :, t - 1] + (1 - rho**2) ** 0.5 * noise[:, :, t]
        samples = mean[:, None] + std[:, None] * noise
        if it > 0:
            samples[:, 0] = mean  # keep the current mean in the race
        samples = torch.maximum(torch.minimum(samples, high_t), low_t)
        flat = executed(samples, index)
        scores = (yield flat, index).view(batch_size, n)
        if it == 0:
            info["initial_mean_score"] = scores.mean(dim=1)
            info["tie_rate"] = tie_rate(scores)
            info["first_candidates"] = flat.view(batch_size, n, *flat.shape[1:])
            info["first_scores"] = scores
        best = torch.minimum(best, scores.min(dim=1).values)
        elite_idx = scores.topk(config.elites, dim=1, largest=False).indices
        elites = torch.gather(samples, 1, elite_idx[:, :, None, None].expand(-1, -1, blocks, action_dim))
        if it == config.iterations - 1 and config.execute == "best":
            plan = (
                flat.view(batch_size, n, *flat.shape[1:])
                .gather(1, elite_idx[:, :1, None, None].expand(-1, -1, *flat.shape[1:]))
                .squeeze(1)
            )
            info["plan_score"] = torch.gather(scores, 1, elite_idx[:, :1]).squeeze(1)
            break
        mean = elites.mean(dim=1)
        std = elites.std(dim=1, unbiased=False).clamp_min(config.min_std) if config.elites > 1 else std
    else:
        plan = executed(mean[:, None], torch.arange(batch_size, device=device))
        info["plan_score"] = yield plan, torch.arange(batch_size, device=device)
    info["best_score"] = torch.minimum(best, info["plan_score"])
    return plan, info


def tie_rate(scores: Tensor) -> Tensor:
    """Per row of (B, n) scores, the share of candidates whose score equals another candidate's."""
    ordered = scores.sort(dim=1).values
    equal = ordered[:, 1:] == ordered[:, :-1]
    tied = torch.zeros_like(ordered, dtype=torch.bool)
    tied[:, 1:] |= equal
    tied[:, :-1] |= equal
    return tied.float().mean(dim=1)
