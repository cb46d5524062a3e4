"""What the held-out domain-B sets are made of: object masks from MuJoCo's segmentation, scripted interaction,
the annotations stored with a collected set, and the metrics on object pixels and contact windows."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest
import torch
from fixture_paths import ROOT
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.feature_utils import dataset_to_policy_features

from lerobot_advcurio.data import annotations
from lerobot_advcurio.data.collect import SPEC_FILE
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.data.scripted_policy import MODES, InteractionPolicy
from lerobot_advcurio.experiments.transfer.prediction import _annotated_sums
from lerobot_advcurio.sim.env import BinArmEnv

STEPS = 30


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_object_mask_covers_exactly_the_object_pixels(seed):
    env = BinArmEnv("B", image_size=(48, 64))
    try:
        env.reset(seed=seed)
        for _ in range(3):  # the arm moves into the picture too
            env.step(np.array([0.5, -0.3, -0.8, 0.0, 0.0], dtype=np.float32))
        before = env.render()
        away = env.render_with_objects(dict.fromkeys(range(len(env.objects)), (5.0, 5.0)))
        assert np.array_equal(env.render(), before)  # rendering a what-if leaves the episode as it was
        mujoco.mj_forward(env.model, env.data)  # the arm's drawn pose from this qpos, as in the what-if
        mask = env.object_mask()
        frame = env.render()
        changed = np.any(frame != away, axis=-1)  # the pixels the objects account for
        assert mask.dtype == bool and mask.shape == (48, 64) and mask.sum() > 0
        assert np.array_equal(mask, changed)
        assert np.array_equal(env.render(), frame)  # the segmentation pass leaves the camera as it was
        ids = env._camera.render_geom_ids(env.data)
        assert set(np.unique(ids[mask])) <= env._object_geoms
    finally:
        env.close()


def run(env, policy, seeds):
    """Per episode: (frames with a grasp, frames with a finger touching an object, actions)."""
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        policy.reset(seed=seed)
        grasped, contact, actions = 0, 0, []
        for _ in range(STEPS):
            action = policy(obs)
            actions.append(action)
            obs, _, _, _, info = env.step(action)
            grasped += info["grasped"]
            contact += info["gripper_force"] > 0
        out.append((grasped, contact, np.stack(actions)))
    return out


def test_scripted_episodes_grasp_and_push_objects_where_random_ones_rarely_touch_them():
    env = BinArmEnv("B", render_mode=None, episode_length=STEPS)
    seeds = range(200, 208)
    grasp = run(env, InteractionPolicy(env, modes=("grasp_lift",)), seeds)
    push = run(env, InteractionPolicy(env, modes=("push_across", "push_wall")), seeds)
    rand = run(env, RandomPolicy(), seeds)
    assert sum(g > 0 for g, _, _ in grasp) >= 4, [g for g, _, _ in grasp]
    assert sum(g > 0 for g, _, _ in rand) <= 1
    push_contact, rand_contact = sum(c for _, c, _ in push), sum(c for _, c, _ in rand)
    assert push_contact >= 3 * max(rand_contact, 1), (push_contact, rand_contact)
    again = run(env, InteractionPolicy(env, modes=("grasp_lift",)), seeds[:2])
    assert all(np.array_equal(a[2], b[2]) for a, b in zip(grasp[:2], again, strict=True))  # same seed, same episode


def test_scripted_policy_modes_are_checked():
    env = BinArmEnv("B", render_mode=None)
    with pytest.raises(ValueError, match="modes must be some of"):
        InteractionPolicy(env, modes=("dance",))
    assert set(MODES) == {"grasp_lift", "push_across", "push_wall"}


# ---------------------------------------------------------------- collection with held-out annotations

SEED = 7
EPISODE_LENGTH = 14  # the tiny preset's 2 context + 10 future frames fit 3 windows per episode
SCRIPTED = [
    "--domain=B",
    "--policy=scripted",
    "--repo_id=local/test",
    f"--seed={SEED}",
    "--video=false",
    f"--episode_length={EPISODE_LENGTH}",
    "--heldout_annotations=true",
]


def collect_cli(*args, check=True, timeout=300):
    cmd = [sys.executable, "-m", "lerobot_advcurio.cli.collect", "--progress=false", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    if check:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


def load_ds(root, **kw):
    return LeRobotDataset("local/test", root=root, video_backend="pyav", **kw)


def columns(ds) -> dict[str, np.ndarray]:
    table = ds.hf_dataset.with_format("numpy")
    return {k: np.asarray(table[k]) for k in ("index", "episode_index", "frame_index", "action")}


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    """3 scripted domain-B episodes with annotations (PNG frames), collected by the CLI's main in this
    process (a child would spend 4 s importing what this process has; the tests below run it as one)."""
    from lerobot_advcurio.cli.collect import main

    root = tmp_path_factory.mktemp("scripted") / "ds"
    main(["--progress=false", *SCRIPTED, "--episodes=3", f"--root={root}"])
    return root


def replay(seed: int, steps: int):
    """The episode the collector runs for ``seed``, by hand: images, actions, masks, contacts."""
    env = BinArmEnv("B", episode_length=steps)
    try:
        obs, _ = env.reset(seed=seed)
        policy = InteractionPolicy(env)
        policy.reset(seed)
        images, actions, masks, contacts = [], [], [], []
        for _ in range(steps):
            images.append(obs["pixels"]["top"])
            masks.append(env.object_mask())
            contacts.append(env.finger_contact())
            obs, _, _, _, info = env.step(policy(obs))
            actions.append(info["action"])
        return np.stack(images), np.stack(actions), np.stack(masks), np.array(contacts)
    finally:
        env.close()


@pytest.mark.slow
def test_scripted_collection_stores_the_replayed_episodes_masks_and_contacts(scripted):
    ds = load_ds(scripted)
    assert ds.num_episodes == 3 and ds.num_frames == 3 * EPISODE_LENGTH
    features = dataset_to_policy_features(ds.meta.features)
    assert set(features) == {"observation.images.top", "observation.state", "action"}  # no annotation input
    spec = json.loads((scripted / SPEC_FILE).read_text())["spec"]
    assert spec["policy"] == "scripted" and spec["heldout_annotations"] is True
    ann = annotations.load(scripted)
    table = columns(ds)
    assert np.array_equal(ann.index, table["index"])
    assert np.array_equal(ann.episode_index, table["episode_index"])
    assert np.array_equal(ann.frame_index, table["frame_index"])
    assert ann.mask_shape == (48, 64)
    contacts = 0
    for e in range(3):
        images, actions, masks, contact = replay(SEED + e, EPISODE_LENGTH)
        rows = np.flatnonzero(table["episode_index"] == e)
        assert np.array_equal(table["action"][rows], actions)  # the same episode
        stored = np.stack(
            [(ds[int(r)]["observation.images.top"] * 255).round().byte().permute(1, 2, 0).numpy() for r in rows]
        )
        assert np.array_equal(stored, images)  # PNG frames are exact: the masks belong to these images
        assert np.array_equal(ann.masks(table["index"][rows]), masks)
        assert np.array_equal(ann.contacts(table["index"][rows]), contact)
        assert masks.sum(axis=(1, 2)).min() > 0
        contacts += int(contact.sum())
    assert contacts > 0  # the scripts touch objects


@pytest.mark.slow
def test_same_seed_gives_the_same_annotation_bytes(scripted, tmp_path):
    again = tmp_path / "again"
    collect_cli(*SCRIPTED, "--episodes=3", f"--root={again}", "--num_envs=2")  # side by side: same episodes
    assert (again / annotations.ANNOTATIONS_FILE).read_bytes() == (scripted / annotations.ANNOTATIONS_FILE).read_bytes()
    assert np.array_equal(columns(load_ds(again))["action"], columns(load_ds(scripted))["action"])
    other = tmp_path / "other"
    collect_cli(
        *[a if a != f"--seed={SEED}" else f"--seed={SEED + 100}" for a in SCRIPTED], "--episodes=1", f"--root={other}"
    )
    assert not np.array_equal(
        annotations.load(other).packed_masks, annotations.load(scripted).packed_masks[:EPISODE_LENGTH]
    )


@pytest.mark.slow
def test_sigkill_then_resume_and_extend_give_the_uninterrupted_dataset(scripted, tmp_path):
    root, staging = tmp_path / "killed", tmp_path / "killed.partial"
    args = [*SCRIPTED, f"--root={root}"]
    cmd = [sys.executable, "-m", "lerobot_advcurio.cli.collect", "--progress=false", *args, "--episodes=2"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list(staging.glob("ep_*.npz")):
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert len(list(staging.glob("ep_*.npz"))) == 1 and not (root / "meta").exists()
    collect_cli(*args, "--episodes=2", "--resume=true")
    collect_cli(*args, "--episodes=3", "--resume=true")  # extending appends the new frames' rows
    assert (root / annotations.ANNOTATIONS_FILE).read_bytes() == (scripted / annotations.ANNOTATIONS_FILE).read_bytes()
    assert np.array_equal(columns(load_ds(root))["action"], columns(load_ds(scripted))["action"])


@pytest.mark.slow
def test_annotation_flags_are_checked_in_one_line(tmp_path):
    out = collect_cli(*SCRIPTED, "--episodes=1", f"--root={tmp_path / 'a'}", "--autograsp=false", check=False)
    assert out.returncode == 2 and "--policy=scripted leaves the gripper to autograsp" in out.stderr
    assert out.stderr.strip().count("\n") == 0 and not (tmp_path / "a").exists()
    plain = tmp_path / "plain"
    collect_cli(
        "--domain=B", "--episodes=1", "--episode_length=4", "--repo_id=local/test", f"--root={plain}", "--video=false"
    )
    assert annotations.load(plain) is None
    out = collect_cli(
        "--domain=B",
        "--episodes=2",
        "--episode_length=4",
        "--repo_id=local/test",
        f"--root={plain}",
        "--video=false",
        "--resume=true",
        "--heldout_annotations=true",
        check=False,
    )
    assert out.returncode == 2 and "heldout_annotations" in out.stderr and out.stderr.strip().count("\n") == 0
    assert load_ds(plain).num_episodes == 1


@pytest.mark.slow
def test_interaction_recipe_seeds_are_disjoint_from_every_other_recipe_and_the_experiment(tmp_path):
    from lerobot_advcurio.experiments.transfer.presets import B_SEED_BASE, CONTROL_SEED

    root = tmp_path / "interaction"
    out = collect_cli(
        "--config_path=datasets_cfg/domain_b_interaction.json",
        "--episodes=1",
        "--episode_length=4",
        f"--root={root}",
        "--video=false",
    )
    assert json.loads(out.stdout.strip().splitlines()[-1])["repo_id"] == "local/advcurio_b_interaction"
    assert len(annotations.load(root)) == 4

    recipes = {p.stem: json.loads(p.read_text()) for p in (ROOT / "datasets_cfg").glob("*.json")}
    inter = recipes["domain_b_interaction"]
    assert inter["policy"] == "scripted" and inter["domain"] == "B" and inter["heldout_annotations"] is True
    seeds = {name: set(range(r["seed"], r["seed"] + r["episodes"])) for name, r in recipes.items()}
    for name, s in seeds.items():
        if name != "domain_b_interaction":
            assert not s & seeds["domain_b_interaction"], name
    assert not seeds["domain_b_interaction"] & set(range(CONTROL_SEED, CONTROL_SEED + 10_000))
    arms = set(range(B_SEED_BASE, B_SEED_BASE + 1000 * 100))  # the experiment's arms, seeds 0..99
    assert not seeds["domain_b_interaction"] & arms


# ---------------------------------------------------------------- metrics on object pixels and contact windows


def test_annotated_sums_match_a_hand_computation():
    # one window, H = 2 steps, 1 x 2 pixel frames: step 0 shows an object on pixel 0, step 1 none
    target = torch.zeros(1, 2, 3, 1, 2)
    pred = torch.zeros(1, 2, 3, 1, 2)
    pred[0, 0, :, 0, 0] = torch.tensor([0.3, 0.6, 0.9])  # object pixel: MSE (0.09 + 0.36 + 0.81) / 3 = 0.42
    pred[0, 0, :, 0, 1] = 1.0  # background: counts in the full frame only
    pred[0, 1] = 0.5
    masks = torch.tensor([[[[True, False]], [[False, False]]]])
    out = _annotated_sums(pred, target, masks, torch.tensor([True]))
    assert torch.allclose(out["object"], torch.tensor([0.42, 0.0]))
    assert out["object_n"].tolist() == [1, 0]  # step 1 has no object pixel: skipped, not a 0
    assert torch.allclose(out["window_object"], torch.tensor([0.42]))
    assert torch.allclose(out["contact"], torch.tensor([(0.42 + 1.0) / 2, 0.25]))
    none = _annotated_sums(pred, target, torch.zeros_like(masks), torch.tensor([False]))
    assert torch.isnan(none["window_object"]).all() and none["contact"].tolist() == [0.0, 0.0]


class ConstantPredictor(torch.nn.Module):
    """Predicts every future frame as mid grey: its errors are computable from the true frames alone."""

    def __init__(self, horizon: int):
        super().__init__()
        self.horizon = horizon

    def forward(self, context, actions, states):
        return torch.full((context.shape[0], self.horizon, *context.shape[2:]), 0.5)


def evaluate_tiny(root):
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from lerobot_advcurio.experiments.transfer.prediction import evaluate_prediction
    from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig

    cfg = AdvCurioConfig(preset="tiny", device="cpu")
    meta = load_ds(root).meta
    torch.manual_seed(0)
    policy = make_policy(cfg, ds_meta=meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    policy.predictor = ConstantPredictor(cfg.horizon)
    return cfg, evaluate_prediction(policy, pre, "local/test", root, batch_size=4, progress=False)


OLD_KEYS = {
    "windows",
    "horizon",
    "per_step",
    "l2",
    "copy_last_frame_l2",
    "l2_at_h",
    "copy_last_frame_l2_at_h",
    "psnr",
    "ssim",
    "copy_last_frame_psnr",
    "copy_last_frame_ssim",
    "window_l2",
    "d_auc",
    "d_real_logit",
    "d_fake_logit",
}


def test_object_and_contact_l2_equal_a_hand_computation_and_plain_datasets_keep_their_metrics(scripted, tmp_path):
    cfg, got = evaluate_tiny(scripted)
    c, h = cfg.context_frames, cfg.horizon
    ds, ann = load_ds(scripted), annotations.load(scripted)
    frames = torch.stack([ds[i]["observation.images.top"] for i in range(len(ds))])  # (N, 3, 48, 64), exact PNG
    table = columns(ds)
    windows = [i for i in range(len(ds)) if c - 1 <= table["frame_index"][i] < EPISODE_LENGTH - h]
    assert got["windows"] == len(windows) == 3 * (EPISODE_LENGTH - h - c + 1)
    per_step, counts = [], []
    for s in range(h):
        values = []
        for i in windows:
            j = i + 1 + s
            mask = torch.from_numpy(ann.masks([table["index"][j]])[0])
            if mask.any():
                values.append(float((0.5 - frames[j]).square().mean(0)[mask].mean()))
        counts.append(len(values))
        per_step.append(sum(values) / len(values) if values else None)
    assert got["object_windows"] == counts
    assert got["object_windows_skipped"] == [len(windows) - k for k in counts]
    assert got["per_step"]["model_object_l2"] == pytest.approx(per_step, rel=1e-5)
    present = [v for v in per_step if v is not None]
    assert got["object_l2"] == pytest.approx(sum(present) / len(present), rel=1e-5)
    contact_windows = [i for i in windows if ann.contacts(table["index"][i + 1 : i + 1 + h]).any()]
    assert got["contact_windows"] == len(contact_windows) > 0
    assert got["window_contact"] == [i in contact_windows for i in windows]
    full = [float((0.5 - frames[i + 1 : i + 1 + h]).square().mean()) for i in contact_windows]
    assert got["contact_l2"] == pytest.approx(sum(full) / len(full), rel=1e-5)
    assert len(got["window_object_l2"]) == len(windows)
    json.dumps(got, allow_nan=False)  # None, never NaN: metrics.json stays strict JSON

    plain = tmp_path / "plain"
    shutil.copytree(scripted, plain)
    (plain / annotations.ANNOTATIONS_FILE).unlink()
    _, base = evaluate_tiny(plain)
    assert set(base) == OLD_KEYS and set(base["per_step"]) == {
        f"{m}_{k}" for m in ("model", "copy") for k in ("l2", "psnr", "ssim")
    }
    assert {k: got[k] for k in OLD_KEYS if k != "per_step"} == {k: base[k] for k in OLD_KEYS if k != "per_step"}
    assert {k: got["per_step"][k] for k in base["per_step"]} == base["per_step"]


def test_advcurio_evaluate_reports_the_annotated_metrics(scripted, tmp_path, capsys):
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from lerobot_advcurio.cli.evaluate import main
    from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig

    cfg = AdvCurioConfig(preset="tiny", device="cpu")
    meta = load_ds(scripted).meta
    torch.manual_seed(0)
    ckpt = tmp_path / "pretrained_model"
    make_policy(cfg, ds_meta=meta).save_pretrained(ckpt)
    for processor in make_pre_post_processors(cfg, dataset_stats=meta.stats):
        processor.save_pretrained(ckpt)
    out = tmp_path / "metrics.json"
    main(
        [
            f"--policy_path={ckpt}",
            "--dataset.repo_id=local/test",
            f"--dataset.root={scripted}",
            f"--output={out}",
            "--progress=false",
        ]
    )
    printed = capsys.readouterr().out
    assert "object pixels: L2 " in printed and "contact windows: L2 " in printed
    metrics = json.loads(out.read_text())
    assert len(metrics["per_step"]["model_object_l2"]) == cfg.horizon and metrics["contact_windows"] > 0
    assert "window_object_l2" not in json.loads(printed.strip().splitlines()[-1])  # per-window lists: file only
