"""The advcurio policy with stock LeRobot tooling: lerobot-train, from_pretrained, gradients, CEM."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from fixture_paths import ROOT
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors

from lerobot_advcurio.data.collect import CollectionSpec, collect
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig
from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy
from lerobot_advcurio.sim.env import BinArmEnv

BATCH_KEYS = ["observation.images.top", "observation.state", "action", "observation.images.top_is_pad", "action_is_pad"]


def make_dataset(root: Path, domain: str, episodes: int, repo_id: str, seed: int = 0) -> Path:
    spec = CollectionSpec(domain, "random", seed, (48, 64), False, 30, True, repo_id)
    env = BinArmEnv(domain)
    collect(env, RandomPolicy(seed), spec, root, episodes, progress=False)
    env.close()
    return root


@pytest.fixture(scope="module")
def data_a(tmp_path_factory):
    """24 random domain-A episodes (PNG frames): 20 to train on, 4 held out."""
    return make_dataset(tmp_path_factory.mktemp("a") / "ds", "A", 24, "local/a")


@pytest.fixture(scope="module")
def data_a8(tmp_path_factory):
    """8 random domain-A episodes (240 frames): enough for the quick tests, a third of the build."""
    return make_dataset(tmp_path_factory.mktemp("a8") / "ds", "A", 8, "local/a")


def tiny_config(**kw) -> AdvCurioConfig:
    defaults = {"preset": "tiny", "device": "cpu", "scheduled_sampling_k": 50.0}
    return AdvCurioConfig(**{**defaults, **kw})


def setup(root: Path, cfg: AdvCurioConfig, repo_id="local/a"):
    meta = LeRobotDataset(repo_id, root=root, video_backend="pyav").meta
    ds = LeRobotDataset(repo_id, root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta), video_backend="pyav")
    torch.manual_seed(0)
    policy = make_policy(cfg, ds_meta=ds.meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
    return ds, policy, pre, post


def batch_of(items, pre):
    return pre({k: torch.stack([it[k] for it in items]) for k in BATCH_KEYS})


def lerobot_train(*args, timeout=600):
    cmd = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_train",
        "--policy.device=cpu",
        "--trackio.enable=false",
        "--num_workers=0",
        *args,
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out


def test_config_delta_indices_and_optimizer_groups():
    cfg = tiny_config()
    assert cfg.observation_delta_indices == list(range(-1, 11))
    assert cfg.action_delta_indices == list(range(-1, 10))
    with pytest.raises(ValueError, match="valid presets are tiny, small, paper"):
        AdvCurioConfig(preset="huge", device="cpu")
    with pytest.raises(ValueError, match="multiple of action_repeat"):
        AdvCurioConfig(horizon=9, action_repeat=2, device="cpu")


@pytest.mark.slow
def test_optimizer_groups_partition_every_parameter(data_a):
    _, policy, _, _ = setup(data_a, tiny_config(ensemble_size=2, predictor_lr=3e-4, discriminator_lr=1e-4))
    groups = policy.get_optim_params()
    assert [(g["name"], g["lr"], g["betas"]) for g in groups] == [
        ("predictor", 3e-4, (0.9, 0.999)),
        ("discriminator", 1e-4, (0.5, 0.999)),
    ]
    ids = [[id(p) for p in g["params"]] for g in groups]
    # every trainable parameter (both ensemble members and D) in exactly one group
    assert sorted(ids[0] + ids[1]) == sorted(id(p) for p in policy.parameters() if p.requires_grad)
    assert set(ids[1]) == {id(p) for p in policy.discriminator.parameters()}
    assert {id(p) for p in policy.ensemble[1].parameters()} <= set(ids[0])


@pytest.mark.slow
def test_lerobot_train_cli_checkpoints_resumes_and_finetunes(data_a, tmp_path):
    out = tmp_path / "pretrain"
    lerobot_train(
        "--policy.type=advcurio",
        "--policy.preset=tiny",
        "--dataset.repo_id=local/a",
        f"--dataset.root={data_a}",
        "--steps=4",
        "--batch_size=2",
        "--policy.push_to_hub=false",
        f"--output_dir={out}",
        "--save_freq=2",
        "--log_freq=2",
    )
    last = out / "checkpoints" / "last"
    assert (out / "checkpoints" / "000004" / "pretrained_model" / "model.safetensors").is_file()
    groups = json.loads((last / "training_state" / "optimizer_param_groups.json").read_text())
    assert [(g["name"], g["lr"], tuple(g["betas"])) for g in groups] == [
        ("predictor", 1e-3, (0.9, 0.999)),
        ("discriminator", 2e-4, (0.5, 0.999)),
    ]

    lerobot_train(f"--config_path={last}/pretrained_model/train_config.json", "--resume=true", "--steps=6")
    assert json.loads((last / "training_state" / "training_step.json").read_text())["step"] == 6
    groups = json.loads((last / "training_state" / "optimizer_param_groups.json").read_text())
    assert [g["name"] for g in groups] == ["predictor", "discriminator"]
    resumed = AdvCurioPolicy.from_pretrained(last / "pretrained_model")
    assert int(resumed.train_steps) == 6  # the scheduled-sampling clock continued

    data_b = make_dataset(tmp_path / "b", "B", 2, "local/b", seed=50)
    ft = tmp_path / "finetune"
    lerobot_train(
        f"--policy.path={last}/pretrained_model",
        "--dataset.repo_id=local/b",
        f"--dataset.root={data_b}",
        "--steps=2",
        "--batch_size=2",
        "--policy.push_to_hub=false",
        f"--output_dir={ft}",
        "--save_freq=2",
    )
    tuned = AdvCurioPolicy.from_pretrained(ft / "checkpoints" / "last" / "pretrained_model")
    before = dict(resumed.named_parameters())
    assert any(not torch.equal(p, before[k]) for k, p in tuned.named_parameters())
    # the fine-tune normalises with the pretraining data's stats, exactly, not domain B's
    assert_same_pinned_stats(last / "pretrained_model", ft / "checkpoints" / "last" / "pretrained_model")
    b_stats = LeRobotDataset("local/b", root=data_b, video_backend="pyav").meta.stats
    pre_ft, _ = make_pre_post_processors(
        tuned.config, pretrained_path=str(ft / "checkpoints" / "last" / "pretrained_model")
    )
    pinned = next(st for st in pre_ft.steps if type(st).__name__ == "PinnedNormalizerStep")
    assert not torch.allclose(
        pinned._tensor_stats["observation.state"]["mean"].float(),
        torch.as_tensor(b_stats["observation.state"]["mean"]).float(),
    )
    for name in ("stats_state_mean", "stats_action_min", "stats_state_max"):
        assert torch.equal(getattr(tuned, name), getattr(resumed, name))


def assert_same_pinned_stats(pretrained: Path, finetuned: Path) -> None:
    """Both checkpoints' pre/post-processors hold the same (un)normalisation stats tensors."""
    from safetensors.torch import load_file

    for pipeline in ("policy_preprocessor", "policy_postprocessor"):
        config = json.loads((pretrained / f"{pipeline}.json").read_text())
        files = [
            st["state_file"] for st in config["steps"] if st.get("registry_name", "").startswith("advcurio_pinned")
        ]
        assert files, f"no pinned normaliser in {pipeline}"
        for name in files:
            a, b = load_file(pretrained / name), load_file(finetuned / name)
            assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name


def test_from_pretrained_reproduces_outputs_exactly(data_a8, tmp_path):
    ds, policy, pre, _ = setup(data_a8, tiny_config())
    batch = batch_of([ds[i] for i in (3, 40, 95)], pre)
    opt = torch.optim.Adam(policy.get_optim_params())
    for _ in range(2):  # move away from the initialisation
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    policy.eval()
    policy.config.cem_samples, policy.config.cem_elites = 16, 4
    with torch.inference_mode():  # a replan first: its convolution layout must not reach the files
        policy.predict_action_chunk(
            {k: v[:1, -1] for k, v in batch.items() if k.startswith("observation.") and v.ndim > 2}
        )
    layout = policy.config.planning_layout("cpu")  # "mixed" in fp32, "default" where bf16 is native
    assert policy._planning_layout == layout and all(p.is_contiguous() for p in policy.parameters())
    policy.save_pretrained(tmp_path / "saved")
    loaded = AdvCurioPolicy.from_pretrained(tmp_path / "saved")
    loaded.predictor.set_planning_layout(layout)  # bit-exact in the same layout
    x = policy._split(batch)
    with torch.no_grad():
        a = policy.predictor(x["context"], x["actions"], x["states"])
        b = loaded.predictor(x["context"], x["actions"], x["states"])
        frames = torch.cat([x["context"], a], dim=1)
        da, db = policy.discriminator(frames, x["actions"]), loaded.discriminator(frames, x["actions"])
    assert torch.equal(a, b) and torch.equal(da, db)
    assert int(loaded.train_steps) == int(policy.train_steps) == 2


def test_one_backward_gives_each_network_exactly_its_own_gradient(data_a8):
    ds, policy, pre, _ = setup(data_a8, tiny_config(adv_weight=1.0))
    batch = batch_of([ds[i] for i in (5, 50, 100, 200)], pre)
    state = copy.deepcopy(policy.state_dict())

    def grads(which: str):
        policy.load_state_dict(state)  # same spectral-norm vectors for every run
        policy.zero_grad(set_to_none=True)
        losses = policy.compute_losses(batch, generator=torch.Generator().manual_seed(0))
        total = policy.config.discriminator_weight * losses["d_loss"] + losses["predictor_loss"]
        {"total": total, "d": losses["d_loss"], "m": losses["predictor_loss"]}[which].backward()
        return (
            {k: None if p.grad is None else p.grad.clone() for k, p in policy.predictor.named_parameters()},
            {k: None if p.grad is None else p.grad.clone() for k, p in policy.discriminator.named_parameters()},
        )

    total_m, total_d = grads("total")
    only_d_m, only_d_d = grads("d")
    only_m_m, only_m_d = grads("m")
    assert all(g is None for g in only_d_m.values())  # D's loss does not reach the predictor
    assert all(g is None for g in only_m_d.values())  # M's loss does not reach D
    for k, g in total_d.items():
        assert torch.allclose(g, only_d_d[k], atol=1e-7), k
    for k, g in total_m.items():
        assert torch.allclose(g, only_m_m[k], atol=1e-7), k
    assert any(g.abs().sum() > 0 for g in total_d.values()) and any(g.abs().sum() > 0 for g in total_m.values())


@pytest.mark.slow
def test_learning_signal_beats_copy_last_frame_and_d_separates(data_a):
    """250 steps of the policy's own loss (L1 + GAN, SAVP weights) on 20 episodes: held-out L2 at
    least 5 % below copying the last frame, and D ranks real clips above predicted ones.

    H = 6 keeps it well under 3 min on 2 slow cores. Checked with training seeds 0, 1, 2 (held-out
    L2 / copy-last 0.79, 0.92, 0.79; D AUC 0.76, 0.78, 0.79): the margins are not one seed's luck.
    """
    ds, policy, pre, _ = setup(data_a, tiny_config(horizon=6))
    # every second window start: overlapping 8-frame windows, half the frame decoding
    items = [ds[i] for i in range(0, len(ds), 2)]
    train = [it for it in items if int(it["episode_index"]) < 20]
    held_out = [it for it in items if int(it["episode_index"]) >= 20]
    opt = torch.optim.Adam(policy.get_optim_params())
    g = torch.Generator().manual_seed(0)
    policy.train()
    for _ in range(250):
        idx = torch.randint(len(train), (8,), generator=g)
        loss, _ = policy.forward(batch_of([train[i] for i in idx], pre))
        opt.zero_grad()
        loss.backward()
        opt.step()
    policy.eval()
    with torch.no_grad():
        x = policy._split(batch_of(held_out, pre))
        pred = policy.predictor(x["context"], x["actions"], x["states"])
        valid = x["valid"][:, :, None, None, None].float()
        mse = float(((pred - x["future"]) ** 2 * valid).sum() / valid.sum())
        copy_last = x["context"][:, -1:].expand_as(x["future"])
        baseline = float(((copy_last - x["future"]) ** 2 * valid).sum() / valid.sum())
        full = x["valid"].all(dim=1)
        real = policy.discriminator(torch.cat([x["context"], x["future"]], 1)[full], x["actions"][full])
        fake = policy.discriminator(torch.cat([x["context"], pred], 1)[full], x["actions"][full])
    assert mse < 0.95 * baseline, (mse, baseline)
    auc = float((real[:, None] > fake[None, :]).float().mean())  # P(D ranks a real above a predicted)
    assert auc > 0.6, auc


@pytest.mark.slow
def test_select_action_batches_bounds_and_lowers_realism(data_a):
    ds, policy, pre, post = setup(data_a, tiny_config(cem_samples=32, cem_elites=4, cem_iterations=3))
    policy.eval()
    for b in (1, 3):
        policy.reset()
        obs = pre(
            {
                "observation.images.top": torch.stack([ds[i]["observation.images.top"][1] for i in range(b)]),
                "observation.state": torch.stack([ds[i]["observation.state"][1] for i in range(b)]),
            }
        )
        with torch.inference_mode():
            actions = [policy.select_action(obs) for _ in range(3)]
        for a in actions:
            assert a.shape == (b, 5) and torch.all(a.abs() <= 1.0 + 1e-6)
            env_action = post(a)
            low, high = ds.meta.stats["action"]["min"], ds.meta.stats["action"]["max"]
            assert torch.all(env_action >= torch.as_tensor(low) - 1e-5) and torch.all(
                env_action <= torch.as_tensor(high) + 1e-5
            )
        info = policy.last_plan_info
        assert torch.all(info["plan_score"] < info["initial_mean_score"]), info
        assert len(policy._queue) == 1  # replan_interval=2: planned at calls 1 and 3, one action left
        # Independently of the planner's fast scoring paths: D's realism of M's prediction, by the
        # forward passes training uses, is lower for the plan than for random action sequences on average
        # (a planner that maximised realism, or scored something else, fails this).
        context = torch.stack(list(policy._frames), dim=1)
        states = torch.stack(list(policy._states), dim=1)
        past = torch.stack(list(policy._past_actions), dim=1)[:, :1]
        plan = policy.predict_action_chunk(obs)
        gen = torch.Generator().manual_seed(b)
        rand = (torch.rand(b, 16, 5, 5, generator=gen) * 2 - 1).repeat_interleave(2, dim=2)  # 16 each
        cands = torch.cat([plan[:, None], rand], dim=1)  # (b, 17, H, A): plan first
        n = cands.shape[1]
        actions = torch.cat([past.repeat_interleave(n, 0), cands.flatten(0, 1)], dim=1)
        ctx = context.repeat_interleave(n, 0)
        pred = policy.predictor(ctx, actions, states.repeat_interleave(n, 0))  # with autograd: the
        logits = policy.discriminator(torch.cat([ctx, pred], dim=1), actions)  # training-time math
        real = torch.sigmoid(logits.detach()).view(b, n)
        assert torch.all(real[:, 0] < real[:, 1:].mean(dim=1)), real
    policy.reset()
    assert not policy._queue and not policy._frames


def test_chunked_scoring_matches_one_batch(data_a8):
    # fp32 scoring: bf16 kernels may round differently for different batch sizes
    ds, policy, pre, _ = setup(data_a8, tiny_config(cem_samples=24, cem_elites=4, cem_chunk_size=5, cem_bf16=False))
    policy.eval()
    obs = pre(
        {
            "observation.images.top": ds[0]["observation.images.top"][1][None],
            "observation.state": ds[0]["observation.state"][1][None],
        }
    )
    torch.manual_seed(3)
    chunked = policy.predict_action_chunk(obs)
    policy.config.cem_chunk_size = 1000
    policy.reset()
    torch.manual_seed(3)
    whole = policy.predict_action_chunk(obs)
    assert torch.allclose(chunked, whole, atol=1e-6)
    policy.config.cem_chunk_size, policy.config.cem_workers = 5, 3  # three scoring threads
    policy.reset()
    torch.manual_seed(3)
    threads = torch.get_num_threads()
    threaded = policy.predict_action_chunk(obs)
    assert torch.allclose(threaded, whole, atol=1e-6)
    assert torch.get_num_threads() == threads  # the caller's thread count is kept


def test_planning_score_is_d_of_the_predicted_clip(data_a8):
    """Scoring reuses the context frames' D features across candidates: same as D on whole clips."""
    ds, policy, pre, _ = setup(data_a8, tiny_config(cem_bf16=False))
    policy.eval()
    x = policy._split(batch_of([ds[i] for i in range(3)], pre))
    with torch.no_grad():
        pred = policy.predictor(x["context"], x["actions"], x["states"])
        logits = policy.discriminator(torch.cat([x["context"], pred], dim=1), x["actions"])
        # curiosity = D's logit (lower = less realistic), not sigmoid(logit), which saturates to ties
        assert torch.allclose(policy.score(x["context"], x["actions"], x["states"]), logits, atol=1e-5)


def test_planning_precision_follows_the_config_and_the_hardware():
    from lerobot_advcurio.policy.configuration_advcurio import auto_cpu_bf16

    assert tiny_config(cem_bf16=True).planning_bf16("cpu") is True
    assert tiny_config(cem_bf16=False).planning_bf16("cpu") is False
    for preset in ("tiny", "small"):  # None: where the CPU computes bf16 natively
        assert AdvCurioConfig(preset=preset).planning_bf16("cpu") is auto_cpu_bf16()
    assert tiny_config(cem_bf16=True).planning_bf16("meta") is False  # no autocast there
    # convolution layout: "mixed" for fp32 on CPU unless channels_last says otherwise
    assert tiny_config(cem_bf16=False).planning_layout("cpu") == "mixed"
    assert tiny_config(cem_bf16=True).planning_layout("cpu") == "default"
    assert tiny_config(channels_last=True).planning_layout("cpu") == "channels_last"
    assert tiny_config(channels_last=False).planning_layout("cpu") == "default"
    assert tiny_config(channels_last=True).planning_layout("cuda") == "channels_last"
    assert tiny_config(cem_workers=0).cem_config("cpu").workers == torch.get_num_threads()
    assert tiny_config(cem_workers=0).cem_config("cuda").workers == 1
    with pytest.raises(ValueError, match="cem_workers"):
        tiny_config(cem_workers=-1)


def test_bad_inputs_give_clear_errors(data_a8, tmp_path):
    meta = LeRobotDataset("local/a", root=data_a8, video_backend="pyav").meta
    no_image = tiny_config()
    no_image.input_features = {"observation.state": PolicyFeature(FeatureType.STATE, (5,))}
    no_image.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    with pytest.raises(ValueError, match="needs a camera feature"):
        AdvCurioPolicy(no_image)
    odd = tiny_config()
    odd.input_features = {
        "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 45, 64)),
        "observation.state": PolicyFeature(FeatureType.STATE, (5,)),
    }
    odd.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    assert AdvCurioPolicy(odd).config.image_size == (40, 64)  # the camera's size rounded down to multiples of 8
    odd.image_size = (45, 64)
    with pytest.raises(ValueError, match=r"multiples of 8 .* --policy.image_size=\[48,64\]"):
        AdvCurioPolicy(odd)
    # a checkpoint trained on 5-D actions cannot be fine-tuned on 4-D actions
    policy = make_policy(tiny_config(), ds_meta=meta)
    policy.save_pretrained(tmp_path / "ckpt")
    cfg4 = AdvCurioConfig.from_pretrained(tmp_path / "ckpt")
    cfg4.output_features = {"action": PolicyFeature(FeatureType.ACTION, (4,))}
    with pytest.raises(ValueError, match="action dimension mismatch: .* 5-D actions .* 4-D actions"):
        AdvCurioPolicy.from_pretrained(tmp_path / "ckpt", config=cfg4)


def test_a_checkpoint_of_another_action_space_is_one_line_in_a_stock_tool(data_a8, tmp_path, monkeypatch, capsys):
    """Under lerobot-eval (a wrong env for the checkpoint) the mismatch is one line with advice for
    that command, and the tool exits 2 instead of printing a traceback."""
    meta = LeRobotDataset("local/a", root=data_a8, video_backend="pyav").meta
    make_policy(tiny_config(), ds_meta=meta).save_pretrained(tmp_path / "ckpt")
    cfg4 = AdvCurioConfig.from_pretrained(tmp_path / "ckpt")
    cfg4.output_features = {"action": PolicyFeature(FeatureType.ACTION, (4,))}
    monkeypatch.setattr(sys, "argv", ["lerobot-eval", "--policy.path=x"])
    with pytest.raises(SystemExit) as e:
        AdvCurioPolicy.from_pretrained(tmp_path / "ckpt", config=cfg4)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("lerobot-eval: error: action dimension mismatch"), err
    assert "env or robot of 5-D actions" in err and "target_adim" not in err


def test_non_finite_loss_raises_before_any_step(data_a8):
    ds, policy, pre, _ = setup(data_a8, tiny_config())
    batch = batch_of([ds[i] for i in (5, 6)], pre)
    batch["observation.images.top"][0, 3] = float("nan")
    before = {k: v.detach().clone() for k, v in policy.named_parameters()}
    steps = int(policy.train_steps)
    with pytest.raises(FloatingPointError, match="non-finite l1 loss"):
        policy.forward(batch)
    assert all(p.grad is None and torch.equal(p, before[k]) for k, p in policy.named_parameters())
    assert int(policy.train_steps) == steps


def test_ensemble_trains_every_member_and_identical_members_do_not_disagree(data_a8):
    ds, policy, pre, _ = setup(
        data_a8,
        tiny_config(ensemble_size=2, planning_objective="disagreement", cem_samples=8, cem_elites=2, cem_iterations=1),
    )
    batch = batch_of([ds[i] for i in (5, 50)], pre)
    loss, info = policy.forward(batch)
    loss.backward()
    for member in policy.ensemble:
        assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in member.parameters())
    policy.eval()
    obs = pre(
        {
            "observation.images.top": ds[0]["observation.images.top"][1][None],
            "observation.state": ds[0]["observation.state"][1][None],
        }
    )
    with torch.inference_mode():
        plan = policy.predict_action_chunk(obs)
        assert plan.shape == (1, 10, 5) and policy.last_plan_info["plan_score"].item() < 0  # members differ
        policy.extra_predictors[0].load_state_dict(policy.predictor.state_dict())
        policy.reset()
        policy.predict_action_chunk(obs)
    assert policy.last_plan_info["plan_score"].abs().item() == 0.0


def test_random_objective_plans_in_bounds_and_follows_the_torch_seed(data_a8):
    """``planning_objective=random``: i.i.d. uniform scores, no model involved; the torch seed
    (what ``EnvPolicy.reset(seed)`` sets) fixes the plans. One scoring thread: with several,
    the threads draw the random scores from the global generator in a racy order (the xfail below).
    """
    # without the workspace projection, which shortens a held action that meets a wall
    kw = {
        "planning_objective": "random",
        "cem_samples": 16,
        "cem_elites": 4,
        "cem_iterations": 2,
        "cem_workers": 1,
        "action_mode": "none",
    }
    ds, policy, pre, _ = setup(data_a8, tiny_config(**kw))
    torch.manual_seed(1)
    other = make_policy(tiny_config(**kw), ds_meta=ds.meta)  # other weights: must not matter
    assert not all(torch.equal(x, y) for x, y in zip(policy.parameters(), other.parameters(), strict=True))
    obs = pre(
        {
            "observation.images.top": torch.stack([ds[i]["observation.images.top"][1] for i in (0, 60)]),
            "observation.state": torch.stack([ds[i]["observation.state"][1] for i in (0, 60)]),
        }
    )

    def act(p, seed: int) -> torch.Tensor:
        p.eval()
        p.reset()
        torch.manual_seed(seed)
        with torch.inference_mode():
            return torch.stack([p.select_action(obs) for _ in range(4)])  # (4 steps, B, A): two plans

    a = act(policy, 0)
    assert a.shape == (4, 2, 5) and a.dtype == torch.float32
    assert torch.all(a.abs() <= 1.0)  # CEM clamps every candidate to the normalised bounds
    # action_repeat=2 holds each sampled action 2 steps, replan_interval=2 executes 2 per plan
    assert torch.equal(a[0], a[1]) and torch.equal(a[2], a[3])
    assert not torch.equal(a[0], a[2]) and not torch.equal(a[:, 0], a[:, 1])  # new plan, other element
    assert policy.last_plan_info["plan_score"].shape == (2,)
    assert torch.equal(act(policy, 0), a)  # same seed: same actions
    assert torch.equal(act(other, 0), a)  # the objective ignores M and D
    b = act(policy, 1)
    assert not torch.equal(b, a) and torch.all(b.abs() <= 1.0)  # another seed: other plans


def test_env_policy_from_checkpoint_rejects_an_unknown_config_field(data_a8, tmp_path):
    from lerobot_advcurio.policy.runner import EnvPolicy

    meta = LeRobotDataset("local/a", root=data_a8, video_backend="pyav").meta
    cfg = tiny_config()
    torch.manual_seed(0)
    policy = make_policy(cfg, ds_meta=meta)  # untrained: only the loading path matters
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ckpt = tmp_path / "pretrained_model"
    for obj in (policy, pre, post):
        obj.save_pretrained(ckpt)
    with pytest.raises(ValueError, match="advcurio config has no field 'cem_sampels'"):
        EnvPolicy.from_checkpoint(ckpt, cem_sampels=8)  # a typo of cem_samples
    with pytest.raises(ValueError, match="advcurio config has no field 'cem_config'"):
        EnvPolicy.from_checkpoint(ckpt, cem_config=1)  # a method of the config, not a field
    with pytest.raises(ValueError, match=r"elites \(20\) must be in \[1, samples=8\]"):
        EnvPolicy.from_checkpoint(ckpt, cem_samples=8, cem_elites=20)  # known fields, inconsistent values
    actor = EnvPolicy.from_checkpoint(ckpt, task="t", cem_samples=8, cem_elites=2)  # known fields are set
    assert (actor.policy.config.cem_samples, actor.policy.config.cem_elites, actor.task) == (8, 2, "t")


def test_random_objective_is_reproducible_with_scoring_threads(data_a8):
    ds, policy, pre, _ = setup(
        data_a8, tiny_config(planning_objective="random", cem_samples=16, cem_elites=4, cem_iterations=2, cem_workers=4)
    )
    policy.eval()
    obs = pre(
        {
            "observation.images.top": torch.stack([ds[i]["observation.images.top"][1] for i in (0, 60)]),
            "observation.state": torch.stack([ds[i]["observation.state"][1] for i in (0, 60)]),
        }
    )
    plans = set()
    for _ in range(40):  # with 4 scoring threads: 13 different plans in 200 same-seed replans
        policy.reset()
        torch.manual_seed(0)
        with torch.inference_mode():
            plans.add(policy.predict_action_chunk(obs).numpy().tobytes())
    assert len(plans) == 1


def test_instance_noise_reaches_d_in_training_only(data_a8):
    ds, policy, pre, _ = setup(data_a8, tiny_config(d_instance_noise=0.1, scheduled_sampling_k=0.0))
    batch = batch_of([ds[i] for i in (3, 40)], pre)
    state = copy.deepcopy(policy.state_dict())

    def d_loss(noise: float, train: bool) -> float:
        policy.load_state_dict(state)
        policy.config.d_instance_noise = noise
        policy.train(train)
        return float(policy.compute_losses(batch, generator=torch.Generator().manual_seed(0))["d_loss"].detach())

    assert d_loss(0.1, True) != d_loss(0.0, True)
    assert d_loss(0.1, False) == d_loss(0.0, False)


def test_the_environment_decides_what_auto_precision_means_on_a_cpu(monkeypatch):
    """ADVCURIO_CEM_BF16 forces the bf16 (or fp32) planning path on any CPU, so that the suite can run
    both paths wherever it runs; an explicit cem_bf16 still wins."""
    monkeypatch.setenv("ADVCURIO_CEM_BF16", "1")
    assert tiny_config().planning_bf16("cpu") is True
    assert tiny_config(cem_bf16=False).planning_bf16("cpu") is False
    monkeypatch.setenv("ADVCURIO_CEM_BF16", "0")
    assert tiny_config().planning_bf16("cpu") is False
    monkeypatch.setenv("ADVCURIO_CEM_BF16", "maybe")
    with pytest.raises(ValueError, match="ADVCURIO_CEM_BF16"):
        tiny_config().planning_bf16("cpu")


def test_the_semantics_warning_gives_an_example_that_fits_the_data():
    """The warning for names the plugin does not know suggests flags for that data: delta motion for
    numbered 4-D delta actions (no gripper flag), absolute targets with the gripper for a joint arm."""
    from lerobot_advcurio.policy.configuration_advcurio import semantics_example

    numbered = semantics_example([f"state_{i}" for i in range(4)], [f"action_{i}" for i in range(4)])
    assert "--policy.action_mode=delta" in numbered and "motion_per_action='[0.01,0.01,0.01]'" in numbered
    assert "gripper" not in numbered
    joints = ["shoulder_pan.pos", "shoulder_lift.pos", "elbow.pos", "wrist.pos", "roll.pos", "gripper.pos"]
    arm = semantics_example(joints, joints)
    assert "--policy.action_mode=absolute" in arm and "--policy.gripper_index=5" in arm
    assert "motion_per_action" not in arm
