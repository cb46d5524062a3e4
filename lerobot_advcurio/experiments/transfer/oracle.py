"""The oracle check: does D's realism fall where M's true error rises, on the candidates it ranks?

The paper's method rests on that assumption; the sim can test it directly, because it can save
and restore its whole state. For each replan, from a held-out domain-B context (a random-policy
prefix of a fresh episode):

1. the curiosity planner runs as in collection and keeps its first iteration's candidates (drawn
   from the initial, random-like distribution) with their scores (D's logits);
2. ``candidates`` of them, spread evenly over D's ranking, are executed from the saved state, and
   M's true error on each is measured: the mean squared pixel error of its open-loop prediction
   over the horizon, frames in [0, 1];
3. Spearman's rho between D's unrealism (minus the logit) and that error is one sample.

Also measured: the true error of the chosen plan against one random first-iteration candidate
(what a random policy would have executed), and the same rho with each candidate's commanded
motion partialled out (``rho_given_motion``): larger motions may simply be both harder to predict
and less realistic-looking, and the assumption is about competence beyond that. ``rho > 0`` means
the assumption holds.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tqdm.auto import tqdm

from lerobot_advcurio.experiments.transfer.seeds import ORACLE_SEED
from lerobot_advcurio.planning.cem import tie_rate


def _frame(observation: dict) -> torch.Tensor:
    return torch.from_numpy(observation["pixels"]["top"]).permute(2, 0, 1).float().div(255.0)


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 0 .. n - 1, tied values sharing their average rank."""
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x))
    _, inverse = np.unique(x, return_inverse=True)
    return (np.bincount(inverse, ranks) / np.bincount(inverse))[inverse]


def spearman(x, y) -> float:
    """Spearman's rank correlation (average ranks for ties); nan if either side is constant."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(np.corrcoef(_ranks(x), _ranks(y))[0, 1])


def partial_spearman(x, y, z) -> float:
    """Spearman's rho of ``x`` and ``y`` with ``z`` partialled out (Pearson's partial correlation of
    the ranks); nan where it is undefined (a constant side, or ``z`` ranking like ``x`` or ``y``)."""
    x, y, z = (np.asarray(v, dtype=np.float64) for v in (x, y, z))
    if min(np.ptp(x), np.ptp(y), np.ptp(z)) == 0:
        return float("nan")
    rx, ry, rz = _ranks(x), _ranks(y), _ranks(z)
    c = np.corrcoef(np.stack([rx, ry, rz]))
    rxy, rxz, ryz = c[0, 1], c[0, 2], c[1, 2]
    denom = math.sqrt(max(0.0, (1 - rxz**2) * (1 - ryz**2)))
    return float((rxy - rxz * ryz) / denom) if denom > 1e-12 else float("nan")


def motion_magnitude(actions: np.ndarray) -> np.ndarray:
    """(N, H, A) candidates -> (N,) commanded motion: the summed L2 norm over the horizon of each
    step's action in action units, the last dimension left out where there are several (the sim's,
    and RoboNet's, gripper)."""
    a = np.asarray(actions, dtype=np.float64)
    motion = a[..., :-1] if a.shape[-1] > 1 else a
    return np.linalg.norm(motion, axis=-1).sum(axis=-1)


def _mean_ci(values: list[float]) -> dict:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    if len(v) == 0:
        return {"mean": float("nan"), "se": float("nan"), "ci95": [float("nan")] * 2, "n": 0}
    se = float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else float("nan")
    mean = float(v.mean())
    return {"mean": mean, "se": se, "ci95": [mean - 1.96 * se, mean + 1.96 * se], "n": int(len(v))}


@torch.no_grad()
def oracle_check(
    policy,
    preprocessor,
    postprocessor,
    domain: str = "B",
    replans: int = 32,
    candidates: int = 16,
    seed: int = ORACLE_SEED,
    episode_length: int = 30,
    keep_frames: bool = False,
    progress: bool = True,
) -> dict:
    """Run the oracle check (see the module docstring) and return its summary and per-replan records.

    Replan ``r`` starts episode ``seed + r`` and a random prefix of a length drawn from that
    seed, so the same seed gives the same contexts. ``keep_frames`` also returns the executed
    candidates' true frames (for tests).
    """
    from lerobot_advcurio.data.random_policy import RandomPolicy
    from lerobot_advcurio.sim.env import BinArmEnv

    cfg = policy.config
    c, h = cfg.context_frames, cfg.horizon
    if replans < 1 or candidates < 2:
        raise ValueError(f"the oracle check needs replans >= 1 and candidates >= 2, got {replans} and {candidates}")
    if candidates > cfg.cem_samples:
        raise ValueError(f"candidates ({candidates}) must be at most the planner's cem_samples ({cfg.cem_samples})")
    if episode_length < c + h:
        raise ValueError(f"episode_length must be >= context + horizon = {c + h}, got {episode_length}")
    policy.eval()
    device = next(policy.parameters()).device
    env = BinArmEnv(domain=domain, image_size=cfg.image_size, episode_length=episode_length + h)
    records = []
    try:
        for r in tqdm(range(replans), desc="oracle", unit="replan", disable=not progress):
            rng = np.random.default_rng([seed + r, 3])
            prefix_len = int(rng.integers(c - 1, episode_length - h + 1))
            obs, info = env.reset(seed=seed + r)
            actor = RandomPolicy(seed=seed + r)
            frames, states, actions, prefix = [_frame(obs)], [obs["agent_pos"]], [], []
            for _ in range(prefix_len):
                a = actor(obs)
                prefix.append(a)
                obs, _, _, _, info = env.step(a)
                frames.append(_frame(obs))
                states.append(obs["agent_pos"])
                actions.append(info["action"])
            while len(frames) < c:  # a start of episode: repeat the first frame, as the policy does
                frames.insert(0, frames[0])
                states.insert(0, states[0])
                actions.insert(0, np.zeros(cfg.action_dim, dtype=np.float32))
            batch = preprocessor(
                {
                    cfg.image_key: torch.stack(frames[-c:])[None],
                    "observation.state": torch.from_numpy(np.stack(states[-c:]))[None],
                    "action": torch.from_numpy(
                        np.stack(
                            actions[len(actions) - (c - 1) :] if c > 1 else np.zeros((0, cfg.action_dim), np.float32)
                        )
                    )[None],
                }
            )
            context = batch[cfg.image_key].to(device)
            state = batch["observation.state"].to(device)
            past = batch["action"].to(device).reshape(1, c - 1, cfg.action_dim)
            torch.manual_seed(seed + r)
            plan = policy.plan(context, state, past)
            info_plan = policy.last_plan_info
            pool, scores = info_plan["first_candidates"][0], info_plan["first_scores"][0]
            order = torch.argsort(scores)
            picks = order[torch.linspace(0, len(order) - 1, candidates).round().long()]
            random_pick = int(rng.integers(len(pool)))
            to_run = torch.cat([pool[picks], plan, pool[random_pick : random_pick + 1]])
            encoding = policy.predictor.encode_context(context, past, state)
            index = torch.zeros(len(to_run), dtype=torch.long, device=device)
            predicted = policy.predictor.rollout(encoding, to_run.to(context.dtype), index).float().cpu()
            raw = postprocessor(to_run.cpu()).numpy()  # robot units
            saved = env.get_state()
            errors, true_frames = [], []
            for k in range(len(to_run)):
                env.set_state(saved)
                future = []
                for t in range(h):
                    obs, *_ = env.step(raw[k, t])
                    future.append(_frame(obs))
                future = torch.stack(future)
                errors.append(float((predicted[k] - future).square().mean()))
                if keep_frames:
                    true_frames.append(future)
            errors_arr = np.asarray(errors)
            picked_scores = scores[picks].double().cpu().numpy()
            motion = motion_magnitude(to_run[:candidates].cpu().numpy())
            record = {
                "seed": seed + r,
                "prefix_actions": np.stack(prefix).tolist() if prefix else [],
                "scores": picked_scores.tolist(),
                "true_l2": errors_arr[:candidates].tolist(),
                "rho": spearman(-picked_scores, errors_arr[:candidates]),
                # beyond "more motion, more error": rho with the commanded motion partialled out
                "motion": motion.tolist(),
                "rho_given_motion": partial_spearman(-picked_scores, errors_arr[:candidates], motion),
                "rho_motion_error": spearman(motion, errors_arr[:candidates]),
                "rho_motion_unrealism": spearman(motion, -picked_scores),
                "plan_l2": float(errors_arr[candidates]),
                "random_l2": float(errors_arr[candidates + 1]),
                "tie_rate": float(info_plan["tie_rate"][0]),
                # the same candidates ranked by D's realism sigmoid(logit) instead (the old ranking)
                "sigmoid_tie_rate": float(tie_rate(torch.sigmoid(scores.double()).float()[None])[0]),
                "executed_actions": raw.tolist(),
            }
            if keep_frames:
                record["true_frames"] = true_frames
            records.append(record)
    finally:
        env.close()
    gaps = [rec["plan_l2"] - rec["random_l2"] for rec in records]
    return {
        "replans": replans,
        "candidates": candidates,
        "domain": domain,
        "seed": seed,
        "rho": _mean_ci([rec["rho"] for rec in records]),
        "rho_given_motion": _mean_ci([rec["rho_given_motion"] for rec in records]),
        "rho_motion_error": _mean_ci([rec["rho_motion_error"] for rec in records]),
        "rho_motion_unrealism": _mean_ci([rec["rho_motion_unrealism"] for rec in records]),
        "plan_l2": _mean_ci([rec["plan_l2"] for rec in records]),
        "random_candidate_l2": _mean_ci([rec["random_l2"] for rec in records]),
        "plan_minus_random_l2": _mean_ci(gaps),
        "tie_rate": _mean_ci([rec["tie_rate"] for rec in records]),
        "sigmoid_tie_rate": _mean_ci([rec["sigmoid_tie_rate"] for rec in records]),
        "records": records,
    }
