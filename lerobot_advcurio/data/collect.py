"""Roll out any policy in the bin-arm sim and write a LeRobotDataset (v3.0).

A policy is any callable ``observation -> action`` (the env's observation dict, a (5,) action);
if it has ``reset(seed=...)``, it is called at the start of each episode with that episode's seed.

Collection is crash-safe and resumable in two phases:

1. **Stage**: each finished episode is written atomically to ``<root>.partial/ep_XXXXXX.npz``
   (episode ``i`` uses seed ``seed + i``, so a resumed run reproduces the same episodes).
2. **Build**: when every requested episode is staged, the LeRobotDataset is written into a
   sibling build folder (starting from a copy of ``root`` when extending one), finalised, and
   swapped into place; then the staging folder is removed.

A killed run therefore leaves either the previous complete dataset or none at ``root``, never a
truncated one; ``resume=True`` continues from the staged episodes.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..sim.domains import get_domain

STATE_NAMES = ["ee_x", "ee_y", "ee_z", "yaw", "gripper_aperture"]
ACTION_NAMES = ["dx", "dy", "dz", "dyaw", "grip"]
IMAGE_KEY = "observation.images.top"
# LeRobot's AV1 encoding of narrower frames dies in the encoder (SIGFPE, no message): widths of 8-24
# pixels crashed here, 25 and up worked; 32 leaves a margin.
MIN_VIDEO_WIDTH = 32
# The CollectionSpec of a finished dataset, next to LeRobot's own metadata.
SPEC_FILE = "meta/advcurio_collection.json"


def video_width_problem(width: int) -> str | None:
    """Why frames ``width`` pixels wide cannot be stored as video (None: they can)."""
    if width >= MIN_VIDEO_WIDTH:
        return None
    return (f"video encoding needs frames at least {MIN_VIDEO_WIDTH} pixels wide, got width {width}; use a wider "
            "--image_size or --video=false (PNG frames)")


def checkpoint_id(path: str | Path) -> str:
    """A saved policy by its content (``sha256:`` of its weights and config), never by a local path:
    collection settings are recorded in the dataset, and a hub push publishes them."""
    import hashlib

    path = Path(path)
    digest = hashlib.sha256()
    for name in ("config.json", "model.safetensors"):
        f = path / name
        if f.is_file():
            with open(f, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    digest.update(block)
    return f"sha256:{digest.hexdigest()[:16]}"


class CollectionError(ValueError):
    """Bad collection input or an inconsistent resume; the message says what to fix."""


@dataclass(frozen=True)
class CollectionSpec:
    """What is collected; a resumed run must match the interrupted one on every field."""

    domain: str
    policy: str
    seed: int
    image_size: tuple[int, int]
    video: bool
    episode_length: int
    autograsp: bool
    repo_id: str
    online_update_every: int = 0  # online refit of the collecting policy every so many episodes (0: none)
    online_update_steps: int = 0
    online_pretrain_share: float = 0.0

    def validate(self) -> None:
        try:
            get_domain(self.domain)
        except ValueError as e:
            raise CollectionError(str(e)) from None
        h, w = self.image_size
        if h < 8 or w < 8:
            raise CollectionError(f"image_size must be at least 8x8, got {h}x{w}")
        if self.video and (problem := video_width_problem(w)):
            raise CollectionError(problem)
        if self.episode_length < 2:
            raise CollectionError(f"episode_length must be >= 2, got {self.episode_length}")
        if "/" not in self.repo_id:
            raise CollectionError(f"repo_id must look like 'user/name', got {self.repo_id!r}")


def dataset_features(
    image_size: tuple[int, int], video: bool, state_dim: int = 5, action_dim: int = 5, interaction: bool = True
) -> dict:
    """The dataset schema: camera, state, action and (``interaction``, sim data) the applied action and
    the gripper force / grasp flags.

    ``action`` is what the policy commanded (clipped to [-1, 1], the gripper as applied);
    ``applied_action`` is the motion the workspace let through. The extras have no ``observation.``
    prefix, so policies do not take them as inputs. 5-D states and actions get the sim's names;
    other sizes (converted data) get numbered names.
    """
    h, w = image_size
    features = {
        IMAGE_KEY: {
            "dtype": "video" if video else "image",
            "shape": (h, w, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.state": {
            "dtype": "float32", "shape": (state_dim,),
            "names": STATE_NAMES if state_dim == len(STATE_NAMES) else [f"state_{i}" for i in range(state_dim)],
        },
        "action": {
            "dtype": "float32", "shape": (action_dim,),
            "names": ACTION_NAMES if action_dim == len(ACTION_NAMES) else [f"action_{i}" for i in range(action_dim)],
        },
    }
    if interaction:
        features["applied_action"] = {"dtype": "float32", "shape": (action_dim,), "names": features["action"]["names"]}
        features["gripper_force"] = {"dtype": "float32", "shape": (1,), "names": ["newton"]}
        features["grasped"] = {"dtype": "bool", "shape": (1,), "names": ["grasped"]}
    return features


def rollout_episode(env, policy: Callable, seed: int, steps: int) -> dict[str, np.ndarray]:
    """One episode: ``steps`` frames, frame t = (observation_t, the action commanded at t and the motion
    applied, force and grasp at t).

    The observation after the last action is not stored (LeRobot pairs every frame with an action).
    """
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset(seed=seed)
    images, states, actions, applied, forces, grasps = [], [], [], [], [], []
    for _ in range(steps):
        action = policy(obs)
        images.append(obs["pixels"]["top"])
        states.append(obs["agent_pos"])
        forces.append(info["gripper_force"])
        grasps.append(info["grasped"])
        obs, _, terminated, truncated, info = env.step(action)
        actions.append(info["action"])
        applied.append(info["applied_action"])
        if terminated:
            break
    return {
        "images": np.stack(images).astype(np.uint8),
        "state": np.stack(states).astype(np.float32),
        "action": np.stack(actions).astype(np.float32),
        "applied_action": np.stack(applied).astype(np.float32),
        "gripper_force": np.asarray(forces, dtype=np.float32)[:, None],
        "grasped": np.asarray(grasps, dtype=bool)[:, None],
    }


def is_dataset(path: Path) -> bool:
    return (path / "meta" / "info.json").is_file()


def _siblings(root: Path) -> tuple[Path, Path, Path]:
    return (
        root.with_name(root.name + ".partial"),
        root.with_name(root.name + ".building"),
        root.with_name(root.name + ".old"),
    )


def _write_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _read_manifest(staging: Path) -> dict | None:
    """The staging folder's manifest, or None if it is missing or unreadable."""
    try:
        manifest = json.loads((staging / "manifest.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return manifest if isinstance(manifest, dict) and {"spec", "start_episode"} <= set(manifest) else None


def _spec_diff(recorded: dict, spec: CollectionSpec) -> dict:
    """``{field: (recorded, requested)}`` for the fields where ``spec`` differs from a recorded one
    (a field a record predates counts as its default)."""
    defaults = {f.name: f.default for f in fields(CollectionSpec) if f.default is not MISSING}
    return {k: (recorded.get(k, defaults.get(k)), v) for k, v in _jsonable(spec).items()
            if recorded.get(k, defaults.get(k)) != v}


def _check_existing(root: Path, spec: CollectionSpec) -> int:
    """Episodes already in the dataset at ``root`` (which must match ``spec``)."""
    recorded = root / SPEC_FILE
    if recorded.is_file():  # written by every collection since this file exists; older ones: features only
        diff = _spec_diff(json.loads(recorded.read_text())["spec"], spec)
        if diff:
            raise CollectionError(
                f"cannot resume: the dataset at {root} was collected with other settings (dataset, "
                f"requested): {diff}; pass the same flags or choose another --root"
            )
    info = json.loads((root / "meta" / "info.json").read_text())
    expected = dataset_features(spec.image_size, spec.video)
    have = info.get("features", {})
    for key, ft in expected.items():
        got = have.get(key)
        if got is None or got["dtype"] != ft["dtype"] or tuple(got["shape"]) != tuple(ft["shape"]):
            raise CollectionError(
                f"dataset at {root} has feature {key}={got} but this collection writes {ft}; "
                "choose another --root or matching --image_size/--video"
            )
    robot = get_domain(spec.domain).robot_type
    if info.get("robot_type") != robot:
        raise CollectionError(
            f"dataset at {root} is from robot {info.get('robot_type')!r}, not {robot!r} (domain "
            f"{spec.domain}); choose another --root"
        )
    return int(info["total_episodes"])


def _jsonable(spec: CollectionSpec) -> dict:
    return json.loads(json.dumps(asdict(spec)))


def prepare(root: Path, spec: CollectionSpec, episodes: int, resume: bool) -> int:
    """Check inputs and on-disk state before anything is written; return episodes already done."""
    root = Path(root).resolve()  # "." or "x/.." have no name to put the staging siblings next to
    spec.validate()
    if episodes < 1:
        raise CollectionError(f"--episodes must be >= 1, got {episodes}")
    staging, building, old = _siblings(root)
    if old.exists():  # a previous run died while swapping the new dataset in
        if is_dataset(root):
            shutil.rmtree(old)
        else:
            os.replace(old, root)
    if root.exists() and not root.is_dir():
        raise CollectionError(f"--root {root} is a file, not a folder; choose a folder path")
    blocking = next((p for p in root.parents if p.exists()), None)
    if blocking is not None and not blocking.is_dir():
        raise CollectionError(f"--root {root} is inside {blocking}, which is a file; choose a folder path")
    done = 0
    if root.exists() and is_dataset(root):
        if not resume:
            raise CollectionError(
                f"a dataset already exists at {root}; pass --resume=true to continue it or choose another --root"
            )
        done = _check_existing(root, spec)
    elif root.exists() and any(root.iterdir()):
        raise CollectionError(
            f"--root {root} exists and is not a LeRobot dataset (no meta/info.json); "
            "choose an empty or new folder"
        )
    if staging.exists():
        if not resume:
            raise CollectionError(
                f"an interrupted collection is staged at {staging}; pass --resume=true to continue it "
                "or delete that folder"
            )
        manifest = _read_manifest(staging)
        if manifest is None:  # died between creating the staging folder and writing its manifest
            if any(staging.glob("ep_*.npz")):
                raise CollectionError(
                    f"the staging folder {staging} holds episodes but no readable manifest.json; delete that "
                    "folder to collect them again"
                )
            shutil.rmtree(staging)
        elif manifest["start_episode"] < done:  # died after the swap: these episodes are in root already
            shutil.rmtree(staging)
        elif _spec_diff(manifest["spec"], spec):
            diff = _spec_diff(manifest["spec"], spec)
            raise CollectionError(
                f"cannot resume: the staged collection at {staging} was made with other settings "
                f"(staged, requested): {diff}"
            )
    return done


def collect(
    env,
    policy: Callable,
    spec: CollectionSpec,
    root: str | Path,
    episodes: int,
    resume: bool = False,
    progress: bool = True,
    refit=None,
) -> dict:
    """Collect ``episodes`` episodes into the LeRobotDataset at ``root``; returns a summary dict.

    ``refit`` (e.g. ``policy.online.OnlineRefit``) updates the policy during collection: its
    ``prepare(i, staging)`` runs before episode ``i`` and once after the last, and brings the
    policy to the state it had when episode ``i`` was (or would have been) collected.
    """
    root = Path(root).resolve()
    done = prepare(root, spec, episodes, resume)
    if done >= episodes:
        return {"root": str(root), "episodes": done, "new_episodes": 0, "up_to_date": True}
    if refit is not None and done > 0:
        raise CollectionError(
            f"online refit trains on the episodes from the first one, but {root} already holds {done}; "
            "collect into a new --root"
        )

    staging, building, _ = _siblings(root)
    staging.mkdir(parents=True, exist_ok=True)
    manifest = staging / "manifest.json"
    if not manifest.exists():
        tmp = manifest.with_name(manifest.name + ".tmp")
        tmp.write_text(json.dumps({"spec": _jsonable(spec), "start_episode": done}, indent=2))
        os.replace(tmp, manifest)  # atomic: a staging folder's manifest is whole or absent
    start = json.loads(manifest.read_text())["start_episode"]
    if start != done:
        raise CollectionError(
            f"staged episodes at {staging} continue a dataset of {start} episodes, but {root} has {done}; "
            "delete the staging folder"
        )

    todo = [i for i in range(done, episodes) if not (staging / f"ep_{i:06d}.npz").exists()]
    bar = tqdm(total=episodes - done, initial=episodes - done - len(todo), desc=f"collect {spec.domain}",
               unit="ep", disable=not progress)
    if refit is not None:
        refit.bind(root)
    for i in todo:
        if refit is not None:
            refit.prepare(i, staging)
        arrays = rollout_episode(env, policy, seed=spec.seed + i, steps=spec.episode_length)
        _write_atomic(staging / f"ep_{i:06d}.npz", arrays)
        bar.update(1)
    bar.close()
    if refit is not None:
        refit.prepare(episodes, staging)  # the refit after the last episodes, if one is due

    stats = _build(root, staging, building, spec, done, episodes, progress)
    shutil.rmtree(staging)
    if refit is not None:
        stats.update(refit.summary())
    return {"root": str(root), "episodes": episodes, "new_episodes": episodes - done, "up_to_date": False,
            **stats}


def _build(root: Path, staging: Path, building: Path, spec: CollectionSpec, done: int, episodes: int,
           progress: bool) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from .lerobot_io import quiet_writers, swap_into_place, video_backend

    quiet_writers()
    if building.exists():
        shutil.rmtree(building)
    domain = get_domain(spec.domain)
    if done > 0:
        shutil.copytree(root, building)
        ds = LeRobotDataset.resume(spec.repo_id, root=building, video_backend=video_backend())
    else:
        ds = LeRobotDataset.create(
            spec.repo_id,
            fps=_env_fps(),
            features=dataset_features(spec.image_size, spec.video),
            root=building,
            robot_type=domain.robot_type,
            use_videos=spec.video,
            video_backend=video_backend(),
        )
    frames = grasped = 0
    force_sum = 0.0
    for i in tqdm(range(done, episodes), desc="write dataset", unit="ep", disable=not progress):
        with np.load(staging / f"ep_{i:06d}.npz") as ep:
            arrays = {k: ep[k] for k in ep.files}
        for t in range(len(arrays["action"])):
            ds.add_frame(
                {
                    IMAGE_KEY: arrays["images"][t],
                    "observation.state": arrays["state"][t],
                    "action": arrays["action"][t],
                    "applied_action": arrays["applied_action"][t],
                    "gripper_force": arrays["gripper_force"][t],
                    "grasped": arrays["grasped"][t],
                    "task": domain.task,
                }
            )
        ds.save_episode()
        frames += len(arrays["action"])
        grasped += int(arrays["grasped"].sum())
        force_sum += float(arrays["gripper_force"].sum())
    ds.finalize()
    # how the dataset was made, so that a later --resume can refuse other settings
    (building / SPEC_FILE).write_text(json.dumps({"spec": _jsonable(spec)}, indent=2))
    swap_into_place(building, root)
    return {
        "frames": frames,
        "grasp_fraction": grasped / max(frames, 1),
        "mean_gripper_force": force_sum / max(frames, 1),
    }


def _env_fps() -> int:
    from ..sim.env import FPS

    return FPS
