"""The state-based pipeline (MAX comparison): utilities, models, envs, exploration loop, sweep CLI.

Several tests pin the paper code's defects as absent: the utility scores with the discriminator
that is being trained; input widths come from the env; D's logits reach a with-logits loss once,
with no sigmoid; real and predicted next states reach D identically scaled; threshold metrics are
fractions in [0, 1].
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from fixture_paths import ROOT

from lerobot_advcurio.experiments.state import models as models_mod
from lerobot_advcurio.experiments.state.envs import U_MAZE_CELLS, AntMazeEnv, make_env, maze_cell, u_maze_xml
from lerobot_advcurio.experiments.state.explore import Explorer, ExploreSettings
from lerobot_advcurio.experiments.state.models import DynamicsEnsemble, WorldModel, discriminator_metrics
from lerobot_advcurio.experiments.state.objectives import (
    adversarial_utility,
    imagined_reward,
    jensen_renyi_divergence,
    prediction_error,
    reactive_reward,
    trajectory_variance,
)
from lerobot_advcurio.experiments.state.sac import SAC

TINY = {
    "steps": 60,
    "warmup_steps": 20,
    "train_every": 20,
    "model_iters": 5,
    "model_batch": 16,
    "hidden": 16,
    "layers": 2,
    "disc_hidden": 16,
    "n_actors": 4,
    "horizon": 4,
    "plan_rounds": 1,
    "sac_updates": 3,
    "sac_batch": 16,
    "sac_hidden": 16,
    "task_plan_rounds": 1,
    "eval_steps": 5,
    "episode_length": 100,
    "coverage_every": 10,
}


# -- utilities -----------------------------------------------------------------------------------


def _numerical_jrd_1d(mu: np.ndarray, var: np.ndarray) -> float:
    """-log of the integral of p^2 on a fine grid, for the mixture and for each member."""
    x = np.linspace(-30, 30, 600_001)
    dx = x[1] - x[0]
    pdf = np.exp(-0.5 * (x[None] - mu[:, None]) ** 2 / var[:, None]) / np.sqrt(2 * np.pi * var[:, None])
    h_mix = -np.log((pdf.mean(0) ** 2).sum() * dx)
    h_members = -np.log((pdf**2).sum(1) * dx)
    return float(h_mix - h_members.mean())


def test_jrd_matches_numerical_integration_1d():
    mu = np.array([0.0, 1.5, -2.0])
    var = np.array([0.5, 1.0, 2.0])
    got = jensen_renyi_divergence(torch.tensor(mu).view(3, 1, 1), torch.tensor(var).view(3, 1, 1))
    assert got.shape == (1,)
    assert float(got[0]) == pytest.approx(_numerical_jrd_1d(mu, var), abs=1e-6)


def test_jrd_matches_monte_carlo_2d():
    torch.manual_seed(0)
    mu = torch.tensor([[0.0, 0.0], [1.0, -0.5], [0.3, 2.0], [-1.0, 0.5]], dtype=torch.float64)
    var = torch.tensor([[0.3, 0.6], [1.0, 0.4], [0.5, 0.5], [0.8, 1.2]], dtype=torch.float64)
    k = len(mu)
    comps = torch.distributions.Independent(torch.distributions.Normal(mu, var.sqrt()), 1)
    n = 400_000
    idx = torch.randint(0, k, (n,))
    x = comps.sample((n,))[torch.arange(n), idx]  # x ~ mixture
    p_mix = comps.log_prob(x[:, None, :]).exp().mean(1)
    h_mix = -math.log(float(p_mix.mean()))  # integral p^2 = E_p[p]
    h_members = [0.5 * 2 * math.log(4 * math.pi) + 0.5 * float(var[i].log().sum()) for i in range(k)]
    expected = h_mix - sum(h_members) / k
    got = float(jensen_renyi_divergence(mu.view(k, 1, 2), var.view(k, 1, 2))[0])
    assert got == pytest.approx(expected, abs=0.01)


def test_jrd_zero_for_identical_members_and_positive_otherwise():
    mu = torch.randn(1, 5, 3).expand(8, 5, 3)
    var = (torch.rand(1, 5, 3) + 0.1).expand(8, 5, 3)
    assert torch.allclose(jensen_renyi_divergence(mu, var), torch.zeros(5), atol=1e-5)
    # K = 1: exactly zero, not rounding noise (the explorers scale rewards to unit std, which would
    # turn ~1e-6 noise into an O(1) random reward: MAX K = 1 must be SAC on a zero reward)
    gen = torch.Generator().manual_seed(0)
    mu1, var1 = 3 * torch.randn(1, 512, 17, generator=gen), torch.rand(1, 512, 17, generator=gen) + 0.01
    assert torch.equal(jensen_renyi_divergence(mu1, var1), torch.zeros(512))
    spread = jensen_renyi_divergence(torch.randn(8, 5, 3), var)
    assert (spread > 0).all()


def test_tvax_perx_adversarial():
    mu = torch.randn(4, 6, 3)
    assert torch.allclose(trajectory_variance(mu), mu.var(0, unbiased=False).sum(-1))
    assert torch.equal(trajectory_variance(mu[:1]), torch.zeros(6))
    target = torch.randn(6, 3)
    assert torch.allclose(prediction_error(mu, target), ((mu.mean(0) - target) ** 2).sum(-1))
    logits = torch.tensor([-5.0, 0.0, 5.0])
    u = adversarial_utility(logits)
    assert torch.allclose(u, -torch.log(torch.sigmoid(logits)))  # -log D(s, a, s_hat)
    assert u[0] > u[1] > u[2]  # least realistic first


# -- models --------------------------------------------------------------------------------------


def test_ensemble_members_are_independent_and_batched():
    ens = DynamicsEnsemble(5, 2, ensemble_size=3, hidden=8, layers=2)
    s, a = torch.randn(7, 5), torch.randn(7, 2)
    mu, var = ens(s, a)
    assert mu.shape == var.shape == (3, 7, 5)
    assert (var > 0).all()
    logvar = var.log()
    assert (logvar <= ens.max_logvar + 1e-5).all() and (logvar >= ens.min_logvar - 1e-5).all()
    with torch.no_grad():
        ens.hidden[0].weight[1] += 1.0  # change member 1 only
    mu2, _ = ens(s, a)
    assert torch.equal(mu2[0], mu[0]) and torch.equal(mu2[2], mu[2]) and not torch.allclose(mu2[1], mu[1])


def test_world_model_learns_a_linear_system():
    torch.manual_seed(0)
    s = torch.randn(512, 3)
    a = torch.randn(512, 1)
    s_next = s + 0.5 * a + 0.1 * s.roll(1, -1)
    world = WorldModel(3, 1, ensemble_size=2, hidden=32, layers=2, disc_hidden=16)
    first = world.fit(s, a, s_next, iterations=1, batch_size=64)
    last = world.fit(s, a, s_next, iterations=300, batch_size=64)
    assert last["nll"] < first["nll"] - 0.5
    err = (world.mean_prediction(s, a) - s_next).abs().mean() / (s_next - s).abs().mean()
    assert err < 0.3


@pytest.mark.parametrize("env, obs_dim, act_dim", [("half_cheetah", 17, 6), ("ant_maze", 29, 8)])
def test_input_widths_derive_from_the_env(env, obs_dim, act_dim):
    ex = Explorer(ExploreSettings(env=env, method="adversarial", ensemble_size=2, **TINY))
    assert (ex.obs_dim, ex.act_dim) == (obs_dim, act_dim)
    assert ex.world.ensemble.hidden[0].in_features == obs_dim + act_dim
    assert ex.world.ensemble.head.weight.shape[-1] == 2 * obs_dim
    assert ex.world.discriminator.in_features == 2 * obs_dim + act_dim
    ex.env.close()


def _batches(world: WorldModel, n: int = 16, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    d, k = world.ensemble.obs_dim, world.ensemble_size
    s, a = torch.randn(n, d, generator=g), torch.randn(n, world.ensemble.act_dim, generator=g)
    s2 = s + 0.1 * torch.randn(n, d, generator=g)
    world.ensemble.fit_normalizers(s, a, s2)
    return (s.expand(k, n, d), a.expand(k, n, a.shape[-1]), s2.expand(k, n, d)), (s, a, s2)


def test_logits_go_to_a_with_logits_loss_exactly_once(monkeypatch):
    world = WorldModel(4, 2, ensemble_size=2, hidden=8, layers=1, disc_hidden=8, adv_weight=0.0)
    member, disc = _batches(world)
    with torch.no_grad():
        world.discriminator.net[-1].bias.fill_(5.0)  # logits far outside [0, 1]
    s, a, s2 = disc
    expected_real = world.disc_logits(s, a, s2).detach()
    assert (expected_real > 1).any()
    calls = []
    real_bce = F.binary_cross_entropy_with_logits

    def spy(logits, target, *args, **kw):
        calls.append((logits.detach().clone(), target.detach().clone()))
        return real_bce(logits, target, *args, **kw)

    def forbidden(*_a, **_k):
        raise AssertionError("a sigmoid / probability loss was applied to D's logits")

    monkeypatch.setattr(models_mod.F, "binary_cross_entropy_with_logits", spy)
    monkeypatch.setattr(models_mod.F, "binary_cross_entropy", forbidden)
    monkeypatch.setattr(torch, "sigmoid", forbidden)
    monkeypatch.setattr(models_mod.F, "sigmoid", forbidden, raising=False)
    world.train_step(member, disc)
    assert len(calls) == 2  # real and fake, each once
    (real_logits, real_t), (fake_logits, fake_t) = calls
    assert torch.allclose(real_logits, expected_real) and torch.equal(real_t, torch.ones_like(real_t))
    assert torch.equal(fake_t, torch.zeros_like(fake_t))


def test_real_and_predicted_states_reach_d_identically_scaled(monkeypatch):
    world = WorldModel(4, 2, ensemble_size=3, hidden=8, layers=1, disc_hidden=8, adv_weight=0.5)
    member, disc = _batches(world)
    s, a, s2 = disc
    # scale the state normaliser far from identity: any asymmetric scaling would show
    world.ensemble.state_norm.mean.fill_(3.0)
    world.ensemble.state_norm.std.fill_(7.0)
    monkeypatch.setattr(world, "mean_prediction", lambda s_, a_: s2.clone().requires_grad_(True))
    seen = []
    orig = world.disc_logits

    def spy(*args, **kw):
        out = orig(*args, **kw)
        seen.append(out.detach())
        return out

    monkeypatch.setattr(world, "disc_logits", spy)
    world.train_step(member, disc)
    real, fake, adv = seen  # a perfect prediction must look exactly like the real next state
    assert torch.equal(real, fake) and torch.equal(real, adv)
    x_real = world.disc_input(s, a, s2)
    assert torch.allclose(x_real[:, 6:], (s2 - 3.0) / 7.0)


def test_gradients_separate_between_model_and_discriminator():
    base = WorldModel(4, 2, ensemble_size=2, hidden=8, layers=1, disc_hidden=8, lr=0.0, disc_lr=0.0)
    member, disc = _batches(base)
    grads = {}
    for w in (0.0, 0.5):
        world = copy.deepcopy(base)
        world.adv_weight = w
        world.train_step(member, disc)  # lr 0: the step leaves the grads to inspect
        grads[w] = (
            [p.grad.clone() for p in world.discriminator.parameters()],
            [p.grad.clone() for p in world.ensemble.hidden.parameters()],
        )
    assert all(torch.allclose(x, y) for x, y in zip(grads[0.0][0], grads[0.5][0], strict=True))  # D: only its own loss
    assert not all(torch.allclose(x, y) for x, y in zip(grads[0.0][1], grads[0.5][1], strict=True))  # M feels D


def test_threshold_metrics_are_fractions():
    real = torch.tensor([1.0, -1.0, 2.0])  # 2 of 3 correct
    fake = torch.tensor([-1.0, -2.0, 0.5, -0.1, 3.0, -4.0, -5.0])  # 5 of 7 correct
    m = discriminator_metrics(real, fake)
    assert m["d_accuracy"] == pytest.approx(7 / 10)  # correct / all decisions
    assert m["d_real_accuracy"] == pytest.approx(2 / 3)
    assert m["d_fake_accuracy"] == pytest.approx(5 / 7)
    assert m["d_fooled_fraction"] == pytest.approx(2 / 7)
    world = WorldModel(4, 2, ensemble_size=2, hidden=8, layers=1, disc_hidden=8, d_gate=0.0)
    member, disc = _batches(world)
    for _ in range(3):
        got = world.train_step(member, disc)
    for key in ("d_accuracy", "d_real_accuracy", "d_fake_accuracy", "d_fooled_fraction", "d_skipped_fraction"):
        assert 0.0 <= got[key] <= 1.0, key


def test_adversarial_utility_scores_with_the_discriminator_being_trained():
    ex = Explorer(ExploreSettings(env="half_cheetah", method="adversarial", ensemble_size=2, **TINY))
    world = ex.world
    s, a = torch.randn(8, ex.obs_dim), torch.rand(8, ex.act_dim) * 2 - 1
    before = imagined_reward("adversarial", world, s, a)
    result = ex.run()
    assert result["discriminator_param_change"] > 0  # D was trained during exploration
    assert ex.world.discriminator is world.discriminator  # ... and it is the one the utility uses
    with torch.no_grad():
        after = imagined_reward("adversarial", world, s, a)
        expected = F.softplus(-world.disc_logits(s, a, world.mean_prediction(s, a)))
        assert torch.allclose(after, expected)
        assert not torch.allclose(before, after)
        world.discriminator.net[-1].bias += 1.0  # a change of D changes the utility
        assert not torch.allclose(imagined_reward("adversarial", world, s, a), after)


def test_reactive_rewards():
    world = WorldModel(4, 2, ensemble_size=3, hidden=8, layers=1, disc_hidden=8)
    _, (s, a, s2) = _batches(world)
    with torch.no_grad():
        mu, var = world.ensemble(s, a)
        assert torch.allclose(reactive_reward("jdrx", world, s, a, s2), jensen_renyi_divergence(mu, var))
        assert torch.allclose(
            reactive_reward("perx", world, s, a, s2), prediction_error(mu, world.ensemble.delta_norm(s2 - s))
        )


def test_sac_learns_a_bandit():
    torch.manual_seed(0)
    sac = SAC(2, 1, hidden=32, gamma=0.0, lr=3e-3)
    s = torch.randn(256, 2)
    for _ in range(300):
        a, _ = sac.sample(s)
        a = a.detach()
        sac.update(s, a, -((a - 0.5) ** 2).squeeze(-1), s)
    assert abs(float(sac.act(s, deterministic=True).mean()) - 0.5) < 0.2


# -- envs ----------------------------------------------------------------------------------------


def test_half_cheetah_env_and_action_noise():
    env = make_env("half_cheetah", max_episode_steps=5)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (17,) and env.action_space.shape == (6,)
    for _ in range(5):
        obs, r, term, trunc, _ = env.step(np.zeros(6))
    assert trunc and not term and np.isfinite(r)
    noisy = env.action(np.zeros(6))
    assert 0 < np.abs(noisy).max() < 0.2  # N(0, 0.02) on the executed action
    env2 = make_env("half_cheetah")
    env2.reset(seed=3)
    env3 = make_env("half_cheetah")
    env3.reset(seed=3)
    assert np.array_equal(env2.step(np.ones(6) * 0.3)[0], env3.step(np.ones(6) * 0.3)[0])  # seeded


def test_ant_u_maze_cells_and_walls():
    size = 2.5
    for i, (c, r) in enumerate(U_MAZE_CELLS):
        assert maze_cell(c * size, r * size, size) == i
    assert maze_cell(1 * size, 0.0, size) == -1 and maze_cell(size, size, size) == -1  # the inner wall
    assert len(U_MAZE_CELLS) == 7
    assert u_maze_xml(size).count('name="wall_') == 5
    env = AntMazeEnv(cell_size=size, max_episode_steps=10)
    obs, info = env.reset(seed=0)
    assert obs.shape == (29,) and env.action_space.shape == (8,) and info["cell"] == 0
    names = {env.model.geom(i).name for i in range(env.model.ngeom)}
    assert {"wall_inner", "wall_south", "wall_north", "wall_east", "wall_west"} <= names


# -- exploration runs and CLIs ---------------------------------------------------------------------


@pytest.mark.parametrize("method", ["max", "tvax", "jdrx", "perx", "random"])
def test_explore_runs_every_method(method):
    r = Explorer(ExploreSettings(env="ant_maze", method=method, ensemble_size=2, **TINY)).run()
    assert 1 <= r["coverage"] <= 7 and 0 < r["coverage_fraction"] <= 1
    assert r["coverage_curve"][-1][0] == TINY["steps"]
    assert r["flops"]["model_iteration"] > 0
    assert (r["flops"]["utility_per_transition"] > 0) == (method != "random")


def test_utility_flops_grow_with_k_and_adversarial_is_cheap():
    flops = {}
    for method in ("max", "adversarial"):
        for k in (1, 8):
            ex = Explorer(ExploreSettings(env="half_cheetah", method=method, ensemble_size=k, **TINY))
            for _ in range(30):
                ex.buffer.add(np.zeros(17), np.zeros(6), np.zeros(17))
            flops[method, k] = ex.measure_flops()["utility_per_transition"]
            ex.env.close()
    assert flops["max", 8] > 6 * flops["max", 1]
    assert flops["adversarial", 8] > flops["adversarial", 1]  # D on the mean of K predictions
    assert flops["adversarial", 1] < flops["max", 8]


def test_state_explore_cli(tmp_path, capsys):
    from lerobot_advcurio.cli.state_explore import main

    out = tmp_path / "run.json"
    args = [f"--{k}={v}" for k, v in TINY.items()]
    main(
        [
            "--env=half_cheetah",
            "--method=adversarial",
            "--ensemble_size=1",
            "--seed=1",
            "--progress=false",
            f"--output={out}",
            *args,
        ]
    )
    r = json.loads(out.read_text())
    assert set(r["tasks"]) == {"running", "flipping"} and r["settings"]["seed"] == 1
    with pytest.raises(SystemExit) as e:
        main(["--method=nope", "--progress=false", *args])
    assert e.value.code == 2
    assert "unknown method 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "flag,message",
    [
        ("--coverage_every=0", "--coverage_every must be >= 1, got 0"),
        ("--hidden=0", "--hidden must be >= 1, got 0"),
        ("--eval_steps=-1", "--eval_steps must be >= 1, got -1"),
        ("--seed=-1", "--seed must be >= 0, got -1"),
        ("--cell_size=0", "--cell_size must be > 0, got 0"),
        ("--steps=abc", "bad flag value"),
        ("--output={tmp}", "is a folder; give a file path"),
    ],
)
def test_state_cli_bad_input_is_one_line_before_any_run(tmp_path, capsys, flag, message):
    from lerobot_advcurio.cli.state_explore import main

    with pytest.raises(SystemExit) as e:
        main(["--env=ant_maze", "--progress=false", flag.format(tmp=tmp_path)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("advcurio-state-explore: error: ") and message in err and "\n" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_state_experiment_output_dir_that_is_a_file_or_holds_damaged_settings(tmp_path, capsys):
    from lerobot_advcurio.cli.state_experiment import main

    file = tmp_path / "out"
    file.write_text("x")
    damaged = tmp_path / "sweep"
    damaged.mkdir()
    (damaged / "settings.json").write_text("{not json")
    for out, message in ((file, "is a file, not a folder"), (damaged, "is not valid JSON")):
        with pytest.raises(SystemExit) as e:
            main(["--preset=tiny", f"--output_dir={out}"])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("advcurio-state-experiment: error: ") and message in err and "\n" not in err, err
    assert file.read_text() == "x" and (damaged / "settings.json").read_text() == "{not json"
    assert sorted(p.name for p in damaged.iterdir()) == ["settings.json"]


@pytest.mark.slow
def test_state_experiment_tiny_preset_end_to_end(tmp_path, capsys):
    from lerobot_advcurio.cli.state_experiment import main

    out = tmp_path / "sweep"
    main(["--preset=tiny", f"--output_dir={out}"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["runs"] == 2 * 6 * 2  # envs x methods x K x seeds
    assert (out / "figures" / "half_cheetah_tasks.png").stat().st_size > 0
    assert (out / "figures" / "ant_coverage_vs_ensemble.png").stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "The paper's claim" in report and "Compute per method and K" in report
    # a one-seed sweep says what it is before any table, bolds no verdict, and explains each method
    assert report.index("**A toy sweep: one seed") < report.index("## half_cheetah")
    assert "**yes**" not in report and "**no**" not in report
    assert all(f"- `{method}`: " in report for method in metrics["methods"])
    assert "Time: 0.00 h" not in report
    assert set(metrics["compute"]["half_cheetah"]["max"]) == {"1", "2"}
    assert set(metrics["scores"]["half_cheetah"]) == {"running", "flipping"}
    from lerobot_advcurio.experiments.state.results_block import README_END, README_START, readme_block, update_readme

    block = readme_block(metrics)  # the README's rendering: every method and both claim columns
    for method in metrics["methods"]:
        assert f"| half_cheetah running | {method} |" in block and f"| ant_maze coverage | {method} |" in block
    assert block.count("| half_cheetah/") == 2 and "| ant_maze/coverage |" in block
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{README_START}\nold\n{README_END}\nrest\n")
    update_readme(readme, out / "metrics.json")
    assert readme.read_text() == f"intro\n{README_START}\n{block}\n{README_END}\nrest\n"
    capsys.readouterr()
    main(["--preset=tiny", f"--output_dir={out}"])  # resume: nothing to redo
    assert capsys.readouterr().out.count("done earlier") == 24
    with pytest.raises(SystemExit) as e:
        main(["--preset=tiny", f"--output_dir={out}", "--seeds=[5]"])
    assert e.value.code == 2


def test_readme_state_block_is_the_rendering_of_the_committed_sweep():
    from lerobot_advcurio.experiments.results_io import read_block
    from lerobot_advcurio.experiments.state.results_block import README_END, README_START, readme_block

    root = ROOT
    metrics = json.loads((root / "docs/results/state_small/metrics.json").read_text())
    crossed = len(metrics["envs"]) * len(metrics["methods"]) * len(metrics["ensemble_sizes"]) * len(metrics["seeds"])
    assert metrics["runs"] == crossed and len(metrics["seeds"]) >= 3
    assert read_block(root / "docs" / "results.md", README_START, README_END) == readme_block(metrics).strip()


@pytest.mark.parametrize("env, method", [("half_cheetah", "adversarial"), ("ant_maze", "jdrx")])
def test_same_seed_gives_the_same_run_and_another_seed_another(env, method):
    """``--seed`` "seeds the env, the networks and the sampling" (advcurio-state-explore): a run is a
    function of its settings. HalfCheetah + adversarial covers the seeded action noise, SAC's sampling,
    the imagined rollouts and the model's bootstrap batches; the ant maze + jdrx the reactive SAC
    updates and the coverage curve. One torch thread for speed (tiny models, see the fixture)."""

    def run(seed: int):
        ex = Explorer(ExploreSettings(env=env, method=method, ensemble_size=2, seed=seed, **TINY))
        result = ex.run()
        result.pop("timing")  # wall clock
        return result, ex.buffer.data()

    first, data = run(3)
    again, data_again = run(3)
    assert all(torch.equal(x, y) for x, y in zip(data, data_again, strict=True))  # the same real transitions, exactly
    assert again == first  # every metric exactly: model losses, returns / coverage curve, D's change, FLOPs
    assert math.isfinite(first["model"]["nll"]) and first["discriminator_param_change"] > 0  # D was trained
    other, data_other = run(4)
    assert all(not torch.equal(x, y) for x, y in zip(data, data_other, strict=True))
    assert other["model"]["nll"] != first["model"]["nll"]
    assert other["discriminator_param_change"] != first["discriminator_param_change"]
    assert all(other["tasks"][k]["return"] != first["tasks"][k]["return"] for k in first["tasks"])
    if env == "ant_maze":
        assert len(first["coverage_curve"]) == TINY["steps"] // TINY["coverage_every"]


# -- the utility check and D's health ----------------------------------------------------------------


def test_spearman_of_a_utility_equal_to_the_error_is_1():
    from lerobot_advcurio.experiments.state.checks import spearman

    error = np.random.default_rng(0).random(50)
    assert spearman(error, error) == pytest.approx(1.0)
    assert spearman(error**2 + 3, error) == pytest.approx(1.0)  # any increasing function: ranks only
    assert spearman(-error, error) == pytest.approx(-1.0)
    assert spearman(np.zeros(50), error) is None  # a constant utility (MAX at K = 1) ranks nothing
    assert spearman([1, 2, 2, 3], [1, 2, 3, 4]) == pytest.approx(0.9486833)  # ties share their mean rank
    assert spearman([1, 2], [2, 1]) is None


def test_auc_of_d_on_a_separable_toy_case_is_1():
    """A discriminator trained on next states that differ from the real ones by a clear offset
    ranks every real transition above every fake one: AUC 1; chance-level scores give 0.5."""
    from lerobot_advcurio.experiments.state.checks import auc
    from lerobot_advcurio.experiments.state.models import Discriminator

    g = torch.Generator().manual_seed(0)
    s, a = torch.randn(256, 3, generator=g), torch.randn(256, 2, generator=g)
    real = torch.cat([s, a, s + 0.1 * a.sum(-1, keepdim=True)], -1)
    fake = torch.cat([s, a, s + 2.0], -1)
    torch.manual_seed(0)
    d = Discriminator(3, 2, hidden=32, layers=2)
    opt = torch.optim.Adam(d.parameters(), lr=1e-2)
    for _ in range(200):
        loss = F.binary_cross_entropy_with_logits(d(real), torch.ones(256)) + F.binary_cross_entropy_with_logits(
            d(fake), torch.zeros(256)
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        assert auc(d(real).numpy(), d(fake).numpy()) == 1.0
        assert auc(d(fake).numpy(), d(real).numpy()) == 0.0
    assert auc(np.ones(10), np.ones(10)) == 0.5
    assert auc([], [1.0]) is None


@pytest.mark.parametrize("env_name", ["half_cheetah", "ant_maze"])
def test_simulated_next_states_are_what_the_env_does_from_that_state(env_name):
    """The check's simulator: set to a buffered state and given an action, it ends where the env
    itself went (HalfCheetah without its action noise; its x position is not in the state and does
    not change the dynamics)."""
    from lerobot_advcurio.experiments.state.checks import simulated_next_states

    env = make_env(env_name).unwrapped  # no action noise: the transitions are deterministic
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(1)
    states, actions, nexts = [], [], []
    for _ in range(12):
        action = rng.uniform(env.action_space.low, env.action_space.high)
        nxt, *_ = env.step(action)
        states.append(obs), actions.append(action), nexts.append(nxt)
        obs = nxt
    sim = make_env(env_name)
    got = simulated_next_states(sim, np.array(states), np.array(actions))
    np.testing.assert_allclose(got, np.array(nexts), atol=1e-8)
    with pytest.raises(ValueError, match="not a MuJoCo state"):
        simulated_next_states(sim, np.zeros((1, 3)), np.zeros((1, env.action_space.shape[0])))


def test_runs_check_their_utility_without_changing_the_run():
    """Before each refit but the first the run records rho (PERX's utility is the error itself:
    rho = 1), D's AUC and the own-action rho; the checks draw no random numbers, so the run is the
    same with and without them, and their time is kept out of the exploration's."""

    def run(method, check_size):
        settings = ExploreSettings(env="half_cheetah", method=method, ensemble_size=2, check_size=check_size, **TINY)
        r = Explorer(settings).run()
        timing = r.pop("timing")
        return r, timing

    perx, timing = run("perx", 16)
    checks = perx["utility_check"]["checks"]
    assert [c["step"] for c in checks] == [40, 60]  # refits at 40 and the final one; none before the first model
    assert all(c["rho"] == pytest.approx(1.0) and c["rho_own_action"] == pytest.approx(1.0) for c in checks)
    assert all(0.0 <= c["d_auc"] <= 1.0 and c["n"] == 16 for c in checks)
    assert timing["utility_check"] > 0 and timing["explore_total"] < timing["total"] - timing["utility_check"] + 1e-9
    adv, _ = run("adversarial", 16)
    assert all(c["rho"] is not None and -1 <= c["rho"] <= 1 for c in adv["utility_check"]["checks"])
    unchecked, _ = run("adversarial", 0)
    assert unchecked["utility_check"]["checks"] == []
    for r in (adv, unchecked):
        r.pop("utility_check"), r["settings"].pop("check_size")
    assert adv == unchecked
    random_run, _ = run("random", 16)
    assert all(c["rho"] is None and c["d_auc"] is not None for c in random_run["utility_check"]["checks"])


def test_verdicts_need_two_standard_errors():
    from lerobot_advcurio.experiments.state.report import claim_verdict, sign_verdict

    assert sign_verdict(1.0, 0.4) == "positive" and sign_verdict(-1.0, 0.4) == "negative"
    assert sign_verdict(1.0, 0.6) == "inconclusive" and sign_verdict(None, None) == "inconclusive"

    def claim(mean, se):
        return {"small_k": {"mean": mean, "se": se}, "large_k": {"mean": mean, "se": se}}

    assert claim_verdict(claim(3.0, 1.0), "small_k") == "**yes**"  # adversarial ahead beyond 2 SE
    assert claim_verdict(claim(3.0, 1.0), "large_k") == "**no**"  # MAX was to be ahead
    assert claim_verdict(claim(-3.0, 1.0), "large_k") == "**yes**"
    assert claim_verdict(claim(1.5, 1.0), "small_k") == "inconclusive"


@pytest.mark.slow
def test_state_sweep_runs_side_by_side_and_resumes(tmp_path, capsys):
    from lerobot_advcurio.cli.state_experiment import main

    out = tmp_path / "sweep"
    flags = [
        "--preset=tiny",
        f"--output_dir={out}",
        "--envs=[ant_maze]",
        "--methods=[adversarial,max]",
        "--ensemble_sizes=[2]",
    ]
    main([*flags, "--workers=2"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["runs"] == 2
    row = metrics["utility_check"]["ant_maze"]["adversarial"]["2"]
    assert row["rho"]["n"] == 1 and row["rho_verdict"] in ("positive", "negative", "inconclusive")
    assert "Does the utility track the model's error?" in (out / "report.md").read_text()
    capsys.readouterr()
    main([*flags, "--workers=2"])
    assert capsys.readouterr().out.count("done earlier") == 2


@pytest.mark.slow
def test_a_killed_side_by_side_sweep_leaves_no_worker_running(tmp_path):
    """The workers watch the sweep: SIGKILL the sweep and its runs stop with it (no orphan keeps
    a core busy or writes into the output folder afterwards)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "lerobot_advcurio.cli.state_experiment", "--preset=tiny", "--steps=4000"]
    proc = subprocess.Popen(
        [*cmd, "--workers=2", f"--output_dir={out}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )

    def children() -> list[int]:
        path = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
        return [int(p) for p in path.read_text().split()] if path.exists() else []

    deadline = time.time() + 120
    workers: list[int] = []
    while time.time() < deadline and len(workers) < 2:  # the two workers (and the resource tracker)
        workers = [p for p in children() if "spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes().decode()]
        time.sleep(0.2)
    assert len(workers) == 2, "the sweep never started its two workers"
    time.sleep(3.0)  # the workers are inside their first runs
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 15
    while time.time() < deadline and any(Path(f"/proc/{p}").exists() for p in workers):
        time.sleep(0.2)
    alive = [
        p
        for p in workers
        if Path(f"/proc/{p}").exists() and "spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes().decode()
    ]
    for p in alive:
        os.kill(p, signal.SIGKILL)
    assert not alive, "sweep workers outlived the killed sweep"


def test_the_claim_averages_within_each_seed_before_the_spread():
    """Adversarial's K = 1 and K = 4 runs of a seed can be the same run (K does not enter its
    utility): the claim's SE comes from per-seed averages over K, not from K runs taken as
    independent samples (which shrank the SE by about sqrt(2) and turned an inconclusive
    difference into a "no")."""
    import statistics

    from lerobot_advcurio.experiments.state.report import check_claim

    seeds = [0, 1, 2, 3, 4]
    adv = [10.0, 12.0, 9.0, 11.0, 14.0]  # identical for K = 1 and K = 4
    mx = {1: [11.0, 11.5, 10.0, 12.5, 13.0], 4: [10.5, 12.5, 10.5, 11.0, 14.5]}

    def stat(values):
        return {
            "mean": statistics.mean(values),
            "se": statistics.stdev(values) / len(values) ** 0.5,
            "n": len(values),
            "values": values,
            "seeds": seeds,
        }

    table = {"adversarial": {"1": stat(adv), "4": stat(adv)}, "max": {"1": stat(mx[1]), "4": stat(mx[4])}}

    class P:
        methods = ("adversarial", "max")
        ensemble_sizes = (1, 4)

    small = check_claim({"env": {"metric": table}}, P())["env/metric"]["small_k"]
    per_seed = [a - (m1 + m4) / 2 for a, m1, m4 in zip(adv, mx[1], mx[4], strict=True)]
    assert small["per_seed"] == pytest.approx(per_seed)
    assert small["mean"] == pytest.approx(statistics.mean(per_seed))
    assert small["se"] == pytest.approx(statistics.stdev(per_seed) / 5**0.5)
