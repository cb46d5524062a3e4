"""The MAX exploration loop with a choice of utility (``adversarial``, ``max``, ``tvax``, ``jdrx``,
``perx``, ``random``), and the exploitation check that follows it.

Per run: ``warmup_steps`` uniformly random actions; then, every ``train_every`` real steps, the
world model (ensemble + discriminator) is refit on all data so far and the exploration policy is
re-planned:

- proactive methods (``adversarial``, ``max``, ``tvax``) train SAC in the *imagined* MDP: rollouts
  of ``horizon`` steps from ``n_actors`` states drawn from the real data, next states from a
  randomly chosen ensemble member, reward = the utility of (s, a) under the current model;
- reactive methods (``jdrx``, ``perx``) train SAC model-free on the real transitions, rewarded
  with the utility of what already happened;
- ``random`` keeps acting uniformly at random.

The policy then acts in the real env. After exploration the final model is the product: for
HalfCheetah a fresh SAC learns each task (running, flipping) in the model and is scored in the
real env (MAX's exploitation protocol); for the ant maze the product is the coverage (cells of
the U maze visited). Wall-clock per phase and FLOPs (``torch.utils.flop_counter``) are recorded.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from lerobot_advcurio.experiments.state.checks import simulated_next_states, utility_check
from lerobot_advcurio.experiments.state.envs import ENVS, TASKS, U_MAZE_CELLS, make_env
from lerobot_advcurio.experiments.state.models import WorldModel
from lerobot_advcurio.experiments.state.objectives import METHODS, PROACTIVE, REACTIVE, imagined_reward, reactive_reward
from lerobot_advcurio.experiments.state.sac import SAC


class ExploreError(ValueError):
    """Bad exploration settings; the message says what to fix."""


@dataclass
class ExploreSettings:
    """One exploration run (the defaults are MAX's scale; the presets of ``experiments.state.experiment``
    shrink it).

    Args:
        env: ``half_cheetah`` or ``ant_maze`` (``envs.ENVS``).
        method: the exploration utility (``objectives.METHODS``): ``adversarial`` (ours), ``max``,
            ``tvax``, ``jdrx``, ``perx`` or ``random``.
        ensemble_size: K, the dynamics ensemble's members.
        seed: seeds the env, the networks and every sample of the run.
        steps: real environment steps of exploration.
        warmup_steps: first steps taken with random actions before any model exists.
        episode_length: real steps before the env is reset.
        train_every: real steps between model refits (and replans) after the warm-up.
        model_iters / model_batch: gradient steps and batch size of each ensemble (and D) refit.
        hidden / layers: width and depth of each ensemble member's MLP.
        disc_hidden / disc_layers: width and depth of the discriminator's MLP.
        adv_weight: weight of the adversarial term in the ensemble's loss (the ensemble is also
            trained to fool D); 0 trains the ensemble on likelihood alone.
        n_actors: imagined trajectories started in parallel from buffered states when planning.
        horizon: steps of each imagined trajectory.
        plan_rounds: rounds of imagined rollouts and SAC updates per replan (proactive methods); for
            the reactive ones, ``plan_rounds * sac_updates`` SAC updates on buffered transitions.
        sac_updates / sac_batch / sac_hidden: SAC updates per round, their batch size, network width.
        task_plan_rounds: rounds a fresh SAC trains on the task reward in the final model
            (exploitation) before its return in the real env is measured.
        eval_steps: real steps of that exploitation evaluation.
        cell_size: side of a maze cell (``ant_maze``); coverage counts the cells the torso visited.
        coverage_every: real steps between two records of the coverage curve.
        check_size: transitions of each utility check (before every refit but the first: the
            newest real transitions, not yet trained on, and the same states with the explorer's
            own action, simulated); 0 turns the checks off. They neither draw random numbers nor
            count towards the run's timings.
    """

    env: str = "half_cheetah"
    method: str = "adversarial"
    ensemble_size: int = 32
    seed: int = 0
    steps: int = 20000
    warmup_steps: int = 256
    episode_length: int = 1000
    train_every: int = 25
    model_iters: int = 100
    model_batch: int = 256
    hidden: int = 512
    layers: int = 4
    disc_hidden: int = 256
    disc_layers: int = 2
    adv_weight: float = 0.01
    n_actors: int = 128
    horizon: int = 50
    plan_rounds: int = 4
    sac_updates: int = 50
    sac_batch: int = 256
    sac_hidden: int = 256
    task_plan_rounds: int = 20
    eval_steps: int = 100
    cell_size: float = 2.5
    coverage_every: int = 100
    check_size: int = 256

    def validate(self) -> None:
        if self.env not in ENVS:
            raise ExploreError(f"unknown env {self.env!r}; valid envs: {', '.join(ENVS)}")
        if self.method not in METHODS:
            raise ExploreError(f"unknown method {self.method!r}; valid methods: {', '.join(METHODS)}")
        if self.ensemble_size < 1:
            raise ExploreError(f"--ensemble_size must be >= 1, got {self.ensemble_size}")
        if self.steps < 1 or self.warmup_steps < 1 or self.warmup_steps > self.steps:
            raise ExploreError(f"need 1 <= --warmup_steps <= --steps, got {self.warmup_steps} and {self.steps}")
        for name in (
            "train_every",
            "model_iters",
            "model_batch",
            "n_actors",
            "horizon",
            "plan_rounds",
            "sac_updates",
            "sac_batch",
            "episode_length",
            "hidden",
            "layers",
            "disc_hidden",
            "disc_layers",
            "sac_hidden",
            "eval_steps",
            "coverage_every",
        ):
            if getattr(self, name) < 1:
                raise ExploreError(f"--{name} must be >= 1, got {getattr(self, name)}")
        if self.seed < 0:
            raise ExploreError(f"--seed must be >= 0, got {self.seed}")
        if self.check_size < 0:
            raise ExploreError(f"--check_size must be >= 0, got {self.check_size}")
        if not self.cell_size > 0:
            raise ExploreError(f"--cell_size must be > 0, got {self.cell_size}")


class Buffer:
    """All real transitions of a run, as float32 tensors."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.s = torch.zeros(capacity, obs_dim)
        self.a = torch.zeros(capacity, act_dim)
        self.s_next = torch.zeros(capacity, obs_dim)
        self.n = 0

    def add(self, s, a, s_next) -> None:
        self.s[self.n] = torch.as_tensor(s, dtype=torch.float32)
        self.a[self.n] = torch.as_tensor(a, dtype=torch.float32)
        self.s_next[self.n] = torch.as_tensor(s_next, dtype=torch.float32)
        self.n += 1

    def data(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.s[: self.n], self.a[: self.n], self.s_next[: self.n]


class Explorer:
    """One run; ``run()`` returns its metrics (JSON-able)."""

    def __init__(self, settings: ExploreSettings, progress: bool = False):
        settings.validate()
        self.cfg = settings
        self.progress = progress
        torch.manual_seed(settings.seed)
        self.rng = np.random.default_rng(settings.seed)
        self.gen = torch.Generator().manual_seed(settings.seed)
        kwargs = {"cell_size": settings.cell_size} if settings.env == "ant_maze" else {}
        self.env = make_env(settings.env, max_episode_steps=settings.episode_length, **kwargs)
        self.obs_dim = self.env.observation_space.shape[0]  # widths come from the env
        self.act_dim = self.env.action_space.shape[0]
        self.low, self.high = self.env.action_space.low, self.env.action_space.high
        self.world = WorldModel(
            self.obs_dim,
            self.act_dim,
            settings.ensemble_size,
            settings.hidden,
            settings.layers,
            settings.disc_hidden,
            settings.disc_layers,
            adv_weight=settings.adv_weight,
        )
        self.sac = self._new_sac()
        self.buffer = Buffer(settings.steps, self.obs_dim, self.act_dim)
        self.timing = {"env": 0.0, "model_fit": 0.0, "planning": 0.0, "exploitation": 0.0}
        self.counts = {"utility_evaluations": 0, "model_iterations": 0, "sac_updates": 0}
        self.checks: list[dict] = []
        self._fitted_n: int | None = None  # buffer size at the last refit
        self._check_env = None
        self._check_seconds = 0.0

    def _new_sac(self) -> SAC:
        return SAC(self.obs_dim, self.act_dim, hidden=self.cfg.sac_hidden)

    def _to_env(self, a: np.ndarray) -> np.ndarray:
        return self.low + (a + 1.0) * 0.5 * (self.high - self.low)

    def _to_unit(self, a: torch.Tensor) -> torch.Tensor:
        low, high = torch.as_tensor(self.low), torch.as_tensor(self.high)
        return 2.0 * (a - low) / (high - low) - 1.0

    # -- the imagined MDP ---------------------------------------------------------------------------
    def _imagine_step(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Next states from a randomly chosen member's mean, clamped to a margin around the data."""
        mu, _ = self.world.ensemble(s, a)
        pick = torch.randint(0, self.world.ensemble_size, (len(s),), generator=self.gen)
        s_next = self.world.ensemble.next_state(s, mu)[pick, torch.arange(len(s))]
        return s_next.clamp(self._lo, self._hi)

    def _set_bounds(self) -> None:
        s, _, s_next = self.buffer.data()
        both = torch.cat([s, s_next])
        lo, hi = both.min(0).values, both.max(0).values
        self._lo, self._hi = lo - (hi - lo), hi + (hi - lo)

    def train_in_model(self, sac: SAC, reward_fn, rounds: int) -> None:
        """SAC on imagined rollouts; rewards are scaled by their std per round (utilities differ in scale)."""
        cfg = self.cfg
        starts, actions, _ = self.buffer.data()
        sac.set_obs_normalization(starts.mean(0), starts.std(0) if len(starts) > 1 else torch.ones(self.obs_dim))
        for _ in range(rounds):
            s = starts[torch.randint(0, len(starts), (cfg.n_actors,), generator=self.gen)]
            traj = []
            with torch.no_grad():
                for _ in range(cfg.horizon):
                    a_unit = sac.act(s)
                    a = self._to_env_t(a_unit)
                    s_next = self._imagine_step(s, a)
                    r = reward_fn(s, a, s_next)
                    traj.append((s, a_unit, r, s_next))
                    s = s_next
            S, A, R, S2 = (torch.cat(x) for x in zip(*traj, strict=True))
            R = R / (R.std() + 1e-6)
            for _ in range(cfg.sac_updates):
                idx = torch.randint(0, len(S), (cfg.sac_batch,), generator=self.gen)
                sac.update(S[idx], A[idx], R[idx], S2[idx])
                self.counts["sac_updates"] += 1

    def _to_env_t(self, a_unit: torch.Tensor) -> torch.Tensor:
        low, high = torch.as_tensor(self.low), torch.as_tensor(self.high)
        return low + (a_unit + 1.0) * 0.5 * (high - low)

    def _utility(self, s, a, s_next):
        self.counts["utility_evaluations"] += len(s)
        return imagined_reward(self.cfg.method, self.world, s, a)

    def plan(self) -> None:
        cfg = self.cfg
        if cfg.method in PROACTIVE:
            self._set_bounds()
            self.train_in_model(self.sac, self._utility, cfg.plan_rounds)
        elif cfg.method in REACTIVE:
            s_all, a_all, s2_all = self.buffer.data()
            self.sac.set_obs_normalization(s_all.mean(0), s_all.std(0) if len(s_all) > 1 else torch.ones(self.obs_dim))
            for _ in range(cfg.plan_rounds * cfg.sac_updates):
                idx = torch.randint(0, len(s_all), (cfg.sac_batch,), generator=self.gen)
                s, a, s2 = s_all[idx], a_all[idx], s2_all[idx]
                with torch.no_grad():
                    r = reactive_reward(cfg.method, self.world, s, a, s2)
                    self.counts["utility_evaluations"] += len(s)
                self.sac.update(s, self._to_unit(a), r / (r.std() + 1e-6), s2)
                self.counts["sac_updates"] += 1

    # -- the run --------------------------------------------------------------------------------
    def run(self) -> dict:
        cfg = self.cfg
        t_start = time.perf_counter()
        d_before = torch.cat([p.detach().flatten().clone() for p in self.world.discriminator.parameters()])
        obs, info = self.env.reset(seed=cfg.seed)
        cells = {info["cell"]} if "cell" in info else set()
        coverage_curve: list[list[int]] = []
        model_metrics: dict = {}
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.steps, desc=f"{cfg.env} {cfg.method} K={cfg.ensemble_size} seed={cfg.seed}")
        episode = 0
        for t in range(cfg.steps):
            if t < cfg.warmup_steps or cfg.method == "random":
                a_unit = self.rng.uniform(-1.0, 1.0, self.act_dim)
            else:
                a_unit = self.sac.act(torch.as_tensor(obs, dtype=torch.float32)).numpy()
            action = self._to_env(a_unit)
            t0 = time.perf_counter()
            obs_next, _, terminated, truncated, info = self.env.step(action)
            self.timing["env"] += time.perf_counter() - t0
            self.buffer.add(obs, action, obs_next)
            if "cell" in info:
                cells.add(info["cell"])
            if (t + 1) % cfg.coverage_every == 0 or t + 1 == cfg.steps:
                coverage_curve.append([t + 1, len(cells - {-1})])
            obs = obs_next
            if terminated or truncated:
                episode += 1
                obs, info = self.env.reset(seed=cfg.seed + 1000 * episode)
            if t + 1 >= cfg.warmup_steps and (t + 1) % cfg.train_every == 0 and t + 1 < cfg.steps:
                self._fit(t + 1)
                model_metrics = self._last_metrics
                if cfg.method != "random":
                    t0 = time.perf_counter()
                    self.plan()
                    self.timing["planning"] += time.perf_counter() - t0
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        self._fit(cfg.steps)  # the final model, on all the data
        model_metrics = self._last_metrics
        d_after = torch.cat([p.detach().flatten() for p in self.world.discriminator.parameters()])
        explore_s = time.perf_counter() - t_start - self._check_seconds  # the checks are not exploration

        result = {
            "settings": dataclasses.asdict(cfg),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "model": model_metrics,
            "discriminator_param_change": float((d_after - d_before).norm()),
            "counts": dict(self.counts),
            "utility_check": self.check_summary(),
        }
        if cfg.env == "ant_maze":
            result["coverage"] = len(cells - {-1})
            result["coverage_fraction"] = result["coverage"] / len(U_MAZE_CELLS)
            result["coverage_curve"] = coverage_curve
        t0 = time.perf_counter()
        result["tasks"] = {name: self.exploit(fn, name) for name, fn in TASKS[cfg.env].items()}
        self.timing["exploitation"] = time.perf_counter() - t0
        result["timing"] = {
            **self.timing,
            "explore_total": explore_s,
            "utility_check": self._check_seconds,
            "total": time.perf_counter() - t_start,
        }
        result["flops"] = self.measure_flops()
        self.env.close()
        if self._check_env is not None:
            self._check_env.close()
        return result

    def _fit(self, step: int) -> None:
        self._check(step)
        t0 = time.perf_counter()
        s, a, s2 = self.buffer.data()
        self._last_metrics = self.world.fit(s, a, s2, self.cfg.model_iters, self.cfg.model_batch, generator=self.gen)
        self.counts["model_iterations"] += self.cfg.model_iters
        self.timing["model_fit"] += time.perf_counter() - t0
        self._fitted_n = self.buffer.n

    # -- the utility check ------------------------------------------------------------------------
    def _check(self, step: int) -> None:
        """Before a refit: the current model on the newest real transitions it was not trained on,
        and on the same states with the explorer's own (deterministic) action, simulated."""
        cfg = self.cfg
        if self._fitted_n is None or cfg.check_size == 0 or self.buffer.n <= self._fitted_n:
            return
        t0 = time.perf_counter()
        s_all, a_all, s2_all = self.buffer.data()
        lo = max(self._fitted_n, self.buffer.n - cfg.check_size)
        s, a, s2 = s_all[lo:], a_all[lo:], s2_all[lo:]
        record = {"step": step, **utility_check(cfg.method, self.world, s, a, s2)}
        if cfg.method != "random":
            if self._check_env is None:
                kwargs = {"cell_size": cfg.cell_size} if cfg.env == "ant_maze" else {}
                self._check_env = make_env(cfg.env, max_episode_steps=cfg.episode_length, **kwargs)
            with torch.no_grad():
                a_own = self._to_env_t(self.sac.act(s, deterministic=True))
            s2_own = simulated_next_states(self._check_env, s.double().numpy(), a_own.double().numpy())
            own = utility_check(cfg.method, self.world, s, a_own, torch.as_tensor(s2_own, dtype=torch.float32))
            record.update(rho_own_action=own["rho"], error_mean_own_action=own["error_mean"])
        self.checks.append(record)
        self._check_seconds += time.perf_counter() - t0

    def check_summary(self) -> dict:
        """The run's checks and their means (None where no check had a defined value)."""

        def mean(key):
            values = [c[key] for c in self.checks if c.get(key) is not None]
            return float(np.mean(values)) if values else None

        aucs = [c["d_auc"] for c in self.checks if c.get("d_auc") is not None]
        return {
            "checks": self.checks,
            "rho_mean": mean("rho"),
            "rho_own_action_mean": mean("rho_own_action"),
            "d_auc_mean": mean("d_auc"),
            "d_auc_first": aucs[0] if aucs else None,
            "d_auc_last": aucs[-1] if aucs else None,
        }

    # -- exploitation -------------------------------------------------------------------------------
    def exploit(self, task_fn, name: str) -> dict:
        """A fresh SAC learns the task in the final model; its return in the real env is the score."""
        self._set_bounds()
        sac = self._new_sac()
        self.train_in_model(sac, task_fn, self.cfg.task_plan_rounds)
        obs, _ = self.env.reset(seed=10_000 + self.cfg.seed)
        total = 0.0
        for _ in range(self.cfg.eval_steps):
            s = torch.as_tensor(obs, dtype=torch.float32)
            a_unit = sac.act(s, deterministic=True).numpy()
            action = self._to_env(a_unit)
            obs, _, terminated, truncated, _ = self.env.step(action)
            total += float(
                task_fn(s, torch.as_tensor(action, dtype=torch.float32), torch.as_tensor(obs, dtype=torch.float32))
            )
            if terminated or truncated:
                break
        return {"return": total, "eval_steps": self.cfg.eval_steps}

    # -- compute ----------------------------------------------------------------------------------
    def measure_flops(self, batch: int = 256) -> dict:
        """FLOPs of one utility evaluation per transition, of one model iteration, and run totals."""
        s, a, s2 = self.buffer.data()
        idx = torch.arange(min(batch, len(s)))
        out = {"utility_per_transition": 0.0}
        if self.cfg.method != "random":
            with FlopCounterMode(display=False) as fc, torch.no_grad():
                if self.cfg.method in PROACTIVE:
                    imagined_reward(self.cfg.method, self.world, s[idx], a[idx])
                else:
                    reactive_reward(self.cfg.method, self.world, s[idx], a[idx], s2[idx])
            out["utility_per_transition"] = fc.get_total_flops() / len(idx)
        k = self.world.ensemble_size
        b = self.cfg.model_batch
        bidx = torch.randint(0, len(s), (k, b), generator=self.gen)
        didx = torch.randint(0, len(s), (b,), generator=self.gen)
        state = {n: t.clone() for n, t in self.world.state_dict().items()}
        with FlopCounterMode(display=False) as fc:
            self.world.train_step((s[bidx], a[bidx], s2[bidx]), (s[didx], a[didx], s2[didx]))
        self.world.load_state_dict(state)
        out["model_iteration"] = float(fc.get_total_flops())
        out["utility_total"] = out["utility_per_transition"] * self.counts["utility_evaluations"]
        out["model_fit_total"] = out["model_iteration"] * self.counts["model_iterations"]
        return out


def explore(settings: ExploreSettings, progress: bool = False) -> dict:
    return Explorer(settings, progress=progress).run()


__all__ = ["Buffer", "ExploreError", "ExploreSettings", "Explorer", "explore"]
