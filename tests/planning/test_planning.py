"""CEM planner (pure torch): convergence, bounds, chunking."""

import threading

import pytest
import torch

from lerobot_advcurio.planning import CEMConfig, cem_plan


def quadratic(target):
    def objective(candidates, index):
        return ((candidates - target[index]) ** 2).sum(dim=(1, 2))

    return objective


@pytest.mark.parametrize("execute", ["best", "mean"])
def test_cem_converges_to_the_minimum_of_a_quadratic(execute):
    torch.manual_seed(0)
    target = torch.tensor([[[0.3, -0.5]] * 4, [[-0.7, 0.1]] * 4])  # (B=2, H=4, A=2)
    cfg = CEMConfig(samples=300, iterations=8, elites=20, init_std=0.5, min_std=0.01, execute=execute)
    plan, info = cem_plan(quadratic(target), batch_size=2, horizon=4, action_dim=2, config=cfg)
    assert torch.allclose(plan, target, atol=0.05)
    assert torch.all(info["plan_score"] < info["initial_mean_score"])


def test_bounds_are_never_exceeded_even_when_the_optimum_lies_outside():
    torch.manual_seed(0)
    seen = []
    target = torch.full((1, 6, 3), 5.0)

    def objective(candidates, index):
        seen.append(candidates.clone())
        return ((candidates - target[index]) ** 2).sum(dim=(1, 2))

    cfg = CEMConfig(samples=64, iterations=4, elites=8, init_std=2.0, repeat=2, execute="mean")
    plan, _ = cem_plan(objective, batch_size=1, horizon=6, action_dim=3, config=cfg, low=-0.5, high=0.25)
    everything = torch.cat(seen)
    assert everything.min() >= -0.5 and everything.max() <= 0.25
    assert plan.max() <= 0.25 and plan.min() > 0.15  # pushed from the centre (-0.125) to the bound
    # action_repeat: each block of 2 steps holds one action
    assert torch.equal(everything[:, 0::2], everything[:, 1::2])


def test_execute_best_returns_the_best_candidate_of_the_last_iteration():
    torch.manual_seed(0)
    target = torch.full((2, 4, 2), 0.4)
    seen = []

    def objective(candidates, index):
        scores = ((candidates - target[index]) ** 2).sum(dim=(1, 2))
        seen.append((candidates.clone(), scores.clone()))
        return scores

    cfg = CEMConfig(samples=40, iterations=2, elites=5, init_std=1.0, execute="best")
    plan, info = cem_plan(objective, batch_size=2, horizon=4, action_dim=2, config=cfg)
    last, scores = seen[-1]  # the last iteration, both batch elements in one flat batch
    for b in range(2):
        i = scores[b * 40 : (b + 1) * 40].argmin()
        assert torch.equal(plan[b], last[b * 40 + i])
        assert info["plan_score"][b] == scores[b * 40 + i]
    assert len(seen) == 2  # no extra pass to score the plan


def test_chunked_scoring_gives_the_same_plan_as_one_batch():
    target = torch.randn(3, 4, 2, generator=torch.Generator().manual_seed(1)).clamp(-1, 1)
    plans = []
    for chunk in (7, 10_000):
        torch.manual_seed(5)
        cfg = CEMConfig(samples=50, iterations=3, elites=5, chunk_size=chunk)
        plans.append(cem_plan(quadratic(target), batch_size=3, horizon=4, action_dim=2, config=cfg)[0])
    assert torch.equal(plans[0], plans[1])


def test_worker_threads_give_the_same_plan_and_keep_the_grad_mode():
    target = torch.randn(3, 4, 2, generator=torch.Generator().manual_seed(1)).clamp(-1, 1)
    seen_inference = []

    worker_threads = []

    def objective(candidates, index):
        seen_inference.append(torch.is_inference_mode_enabled())
        if threading.current_thread() is not threading.main_thread():
            worker_threads.append(torch.get_num_threads())
        return quadratic(target)(candidates, index)

    plans = []
    threads = torch.get_num_threads()
    for workers in (1, 3):
        torch.manual_seed(5)
        cfg = CEMConfig(samples=50, iterations=3, elites=5, chunk_size=7, workers=workers)
        with torch.inference_mode():
            plans.append(cem_plan(objective, batch_size=3, horizon=4, action_dim=2, config=cfg)[0])
    assert torch.equal(plans[0], plans[1])
    assert all(seen_inference)  # workers run under the caller's inference mode
    assert worker_threads and set(worker_threads) == {1}  # each scoring thread is single-threaded ...
    assert torch.get_num_threads() == threads  # ... and the process-wide count never changed


def test_map_chunks_keeps_order_and_covers_every_index():
    from lerobot_advcurio.planning.cem import map_chunks

    for workers in (1, 2, 5):
        parts = map_chunks(lambda s: torch.arange(s.start, s.stop), 23, 4, workers)
        assert torch.equal(torch.cat(parts), torch.arange(23))
        assert max(len(p) for p in parts) <= 4
    # nested use (an objective that itself maps chunks) runs inline instead of deadlocking the pool
    nested = map_chunks(lambda s: torch.cat(map_chunks(lambda t: torch.arange(t.start, t.stop), 3, 1, 2)), 4, 1, 2)
    assert all(torch.equal(x, torch.arange(3)) for x in nested)


def test_disagreement_is_zero_for_identical_members_and_negative_otherwise():
    from lerobot_advcurio.planning import disagreement

    member = torch.rand(5, 4, 3, 8, 8)
    same = torch.stack([member, member, member])
    assert torch.equal(disagreement(same), torch.zeros(5))
    different = torch.stack([member, member.flip(0), member])
    scores = disagreement(different)
    assert torch.all(scores <= 0) and scores.min() < 0


def test_goal_distance_is_minimal_at_the_goal():
    from lerobot_advcurio.planning import goal_distance

    goal = torch.rand(2, 3, 8, 8)
    at_goal = goal[:, None].expand(2, 4, 3, 8, 8)
    elsewhere = torch.rand(2, 4, 3, 8, 8)
    assert torch.equal(goal_distance(at_goal, goal), torch.zeros(2))
    assert torch.all(goal_distance(elsewhere, goal) > 0)


def test_correlated_noise_option_correlates_consecutive_blocks():
    torch.manual_seed(0)
    seen = []

    def objective(candidates, index):
        seen.append(candidates.clone())
        return candidates.sum(dim=(1, 2)) * 0

    for rho in (0.0, 0.9):
        seen.clear()
        cem_plan(
            objective,
            batch_size=1,
            horizon=8,
            action_dim=1,
            config=CEMConfig(samples=4000, iterations=1, elites=10, init_std=0.2, noise_correlation=rho),
        )
        x = seen[0][:, :, 0]  # (N, H): actions well inside the bounds, so not clipped
        corr = torch.corrcoef(torch.stack([x[:, 3], x[:, 4]]))[0, 1]
        assert abs(corr - rho) < 0.05, (rho, corr)


def test_disagreement_equals_the_ensemble_variance():
    from lerobot_advcurio.planning import disagreement

    x = torch.rand(4, 3, 2, 3, 8, 8, generator=torch.Generator().manual_seed(0))
    expected = -x.var(dim=0, unbiased=False).mean(dim=(1, 2, 3, 4))
    assert torch.allclose(disagreement(x), expected, atol=1e-6)
