"""Roll out any policy in the bin-arm sim and write a LeRobotDataset (v3.0).

A policy is any callable ``observation -> action`` (the env's observation dict, a (5,) action);
if it has ``reset(seed=...)``, it is called at the start of each episode with that episode's seed (after the
env's reset, which takes ``reset_options(seed)``'s dict as its options where the policy has one).

Collection is crash-safe and resumable in two phases:

1. **Stage**: each finished episode is written atomically to ``<root>.partial/ep_XXXXXX.npz``
   (episode ``i`` uses seed ``seed + i``, so a resumed run reproduces the same episodes).
2. **Build**: when every requested episode is staged, the LeRobotDataset is written into a
   build folder (starting from a copy of ``root`` when extending one), finalised, and swapped into
   place; then the staging folder is removed.

The staging, build and parking folders are marked as the tool's own (``folders``): a folder at
one of those paths that the tool did not make is refused, never deleted. ``root`` may be a mount
point; then those folders live inside it and the swap moves its entries.

A killed run therefore leaves either the previous complete dataset or none at ``root``, never a
truncated one; ``resume=True`` continues from the staged episodes.

With ``CollectionSpec.heldout_annotations`` each frame is also annotated with its object mask and
finger contact (``data.annotations``: a side file in ``meta/``, not a LeRobot feature, so no policy
reads it); they are staged with the episode and written when the dataset is built.
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from lerobot_advcurio.data import lerobot_io
from lerobot_advcurio.data.folders import (
    FolderError,
    Layout,
    check_owned,
    layout,
    make_owned,
    own_entries,
    recover,
    remove_owned,
)
from lerobot_advcurio.sim.domains import get_domain
from lerobot_advcurio.sim.spec import ACTION_NAMES, FPS, STATE_NAMES

IMAGE_KEY = "observation.images.top"
# LeRobot's AV1 encoding of narrower frames dies in the encoder (SIGFPE, no message): widths of 8-24
# pixels crashed here, 25 and up worked; 32 leaves a margin.
MIN_VIDEO_WIDTH = 32
# Frames are rendered offscreen (or resized) and held per episode: 30 of 1024 x 1024 are 94 MB.
MAX_IMAGE_SIDE = 1024
# The CollectionSpec of a finished dataset, next to LeRobot's own metadata.
SPEC_FILE = "meta/advcurio_collection.json"


def image_size_problem(h: int, w: int) -> str | None:
    """Why ``h`` x ``w`` frames cannot be collected for the predictor (None: they can): 8 to
    ``MAX_IMAGE_SIDE`` pixels per side, both multiples of 8 (the predictor halves a frame three times)."""
    example = "e.g. --image_size=48,64 (RoboNet's size)"
    if h < 8 or w < 8:
        return f"image_size must be at least 8x8, got {h}x{w}; {example}"
    if h > MAX_IMAGE_SIDE or w > MAX_IMAGE_SIDE:
        return f"image_size must be at most {MAX_IMAGE_SIDE} pixels per side, got {h}x{w}; {example}"
    if h % 8 or w % 8:
        near = f"{max(8, round(h / 8) * 8)},{max(8, round(w / 8) * 8)}"
        return (
            f"image_size {h}x{w} cannot be used by the predictor: both sides must be multiples of 8 "
            f"(it halves a frame three times); e.g. --image_size={near}"
        )
    return None


def video_width_problem(width: int) -> str | None:
    """Why frames ``width`` pixels wide cannot be stored as video (None: they can)."""
    if width >= MIN_VIDEO_WIDTH:
        return None
    return (
        f"video encoding needs frames at least {MIN_VIDEO_WIDTH} pixels wide, got width {width}; use a wider "
        "--image_size or --video=false (PNG frames)"
    )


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
    heldout_annotations: bool = False  # per-frame object masks + finger contact (``data.annotations``)
    task: str | None = None  # the task text every frame records (None: the domain's)

    def validate(self) -> None:
        try:
            get_domain(self.domain)
        except ValueError as e:
            raise CollectionError(str(e)) from None
        if self.seed < 0:  # numpy and gymnasium seed with non-negative integers only
            raise CollectionError(f"--seed must be >= 0, got {self.seed}")
        h, w = self.image_size
        if problem := image_size_problem(h, w):
            raise CollectionError(problem)
        if self.video and (problem := video_width_problem(w)):
            raise CollectionError(problem)
        if self.episode_length < 2:
            raise CollectionError(f"episode_length must be >= 2, got {self.episode_length}")
        if "/" not in self.repo_id:
            raise CollectionError(f"repo_id must look like 'user/name', got {self.repo_id!r}")


def dataset_features(
    image_size: tuple[int, int],
    video: bool,
    state_dim: int = 5,
    action_dim: int = 5,
    interaction: bool = True,
    objects: int = 0,
) -> dict:
    """The dataset schema: camera, state, action and (``interaction``, sim data) the applied action and
    the gripper force / grasp flags; with ``objects`` > 0 also ``object_positions``, the xyz of up
    to that many objects per frame (zeros after the episode's last object), from which the
    exploration metrics measure how far the arm moved things.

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
            "dtype": "float32",
            "shape": (state_dim,),
            "names": STATE_NAMES if state_dim == len(STATE_NAMES) else [f"state_{i}" for i in range(state_dim)],
        },
        "action": {
            "dtype": "float32",
            "shape": (action_dim,),
            "names": ACTION_NAMES if action_dim == len(ACTION_NAMES) else [f"action_{i}" for i in range(action_dim)],
        },
    }
    if interaction:
        features["applied_action"] = {"dtype": "float32", "shape": (action_dim,), "names": features["action"]["names"]}
        features["gripper_force"] = {"dtype": "float32", "shape": (1,), "names": ["newton"]}
        features["grasped"] = {"dtype": "bool", "shape": (1,), "names": ["grasped"]}
    if objects:
        features["object_positions"] = {
            "dtype": "float32",
            "shape": (3 * objects,),
            "names": [f"obj{i}_{c}" for i in range(objects) for c in "xyz"],
        }
    return features


def max_objects(domain: str) -> int:
    """The most objects an episode of ``domain`` holds (the width of ``object_positions``)."""
    return int(get_domain(domain).objects.count[1])


def _sim(env):
    """The bin-arm sim under ``env`` (itself, or what a wrapper wraps): it knows the objects."""
    for candidate in (env, getattr(env, "unwrapped", None), getattr(env, "env", None)):
        if hasattr(candidate, "object_positions") and isinstance(getattr(candidate, "domain", None), str):
            return candidate
    raise TypeError(
        f"{type(env).__name__} is not a bin-arm sim (no object_positions() and domain): the collector "
        "records where the objects are"
    )


def _object_positions(env, width: int) -> np.ndarray:
    """The env's object xyz, flattened and zero-padded to ``width`` objects."""
    out = np.zeros(3 * width, dtype=np.float32)
    xyz = np.asarray(_sim(env).object_positions(), dtype=np.float32).reshape(-1)[: 3 * width]
    out[: len(xyz)] = xyz
    return out


def rollout_episode(env, policy: Callable, seed: int, steps: int, annotations: bool = False) -> dict[str, np.ndarray]:
    """One episode: ``steps`` frames, frame t = (observation_t, the action commanded at t and the motion
    applied, force and grasp at t; with ``annotations`` also the object mask and finger contact of
    the state observation_t shows); it ends early where the env terminates.

    The observation after the last action is not stored (LeRobot pairs every frame with an action).
    """
    out: dict[str, np.ndarray] = {}
    rollout_side_by_side(
        [env], policy, [(0, seed)], steps, on_done=lambda _, arrays: out.update(arrays), annotations=annotations
    )
    return out


def _slot_policy(policy: Callable, slots: int):
    """``policy`` acting in ``slots`` envs side by side: ``reset(slot, seed)`` and
    ``{slot: observation} -> {slot: action}``.

    A policy with ``batched(slots)`` makes its own (e.g. ``policy.runner.EnvPolicy``: one replan
    for all envs); any other is used as is for one env and copied (``copy.deepcopy``) per env for
    more, each copy reset with its episode's seed.
    """
    if hasattr(policy, "batched"):
        return policy.batched(slots)
    return _Copies([policy] if slots == 1 else [copy.deepcopy(policy) for _ in range(slots)])


class _Copies:
    def __init__(self, policies: list[Callable]):
        self.policies = policies

    def reset_options(self, slot: int, seed: int) -> dict | None:
        make = getattr(self.policies[slot], "reset_options", None)
        return make(seed) if make is not None else None

    def reset(self, slot: int, seed: int) -> None:
        if hasattr(self.policies[slot], "reset"):
            self.policies[slot].reset(seed=seed)

    def __call__(self, observations: dict) -> dict:
        return {k: self.policies[k](obs) for k, obs in observations.items()}


class _Episode:
    """One episode under way in an env: its frames so far (as :func:`rollout_episode` keeps them)."""

    def __init__(self, index: int, obs, info):
        self.index, self.obs, self.info = index, obs, info
        self.images, self.states, self.actions, self.applied, self.forces, self.grasps = [], [], [], [], [], []
        self.masks, self.contacts, self.objects = [], [], []

    def arrays(self) -> dict[str, np.ndarray]:
        from lerobot_advcurio.data.annotations import episode_arrays

        extra = episode_arrays(self.masks, self.contacts) if self.masks else {}
        return {
            **extra,
            "images": np.stack(self.images).astype(np.uint8),
            "state": np.stack(self.states).astype(np.float32),
            "action": np.stack(self.actions).astype(np.float32),
            "applied_action": np.stack(self.applied).astype(np.float32),
            "gripper_force": np.asarray(self.forces, dtype=np.float32)[:, None],
            "grasped": np.asarray(self.grasps, dtype=bool)[:, None],
            "object_positions": np.stack(self.objects).astype(np.float32),
        }


def rollout_side_by_side(
    envs: list,
    policy: Callable,
    episodes: list[tuple[int, int]],
    steps: int,
    on_start: Callable[[int], None] | None = None,
    on_done: Callable[[int, dict[str, np.ndarray]], None] | None = None,
    on_step: Callable[[int], None] | None = None,
    may_start: Callable[[int, list[int]], bool] | None = None,
    annotations: bool = False,
) -> None:
    """Roll out ``episodes`` (``(index, seed)`` pairs, started in this order) in ``envs`` side by
    side: each episode is :func:`rollout_episode`'s, whatever env it runs in and whatever runs
    next to it (the policy acts per slot, see :func:`_slot_policy`).

    An env takes the next episode as soon as its own ends (``steps`` frames or terminated);
    ``may_start(index, running indices)`` False holds the episode back until more have ended.
    ``on_start(index)`` runs before an episode's reset, ``on_done(index, arrays)`` when it ends,
    ``on_step(n)`` after every step of the n running envs. ``annotations``: each frame also gets
    ``env.object_mask()`` and ``env.finger_contact()``, taken when its observation is stored, i.e.
    in the state that observation shows (the policy only reads the env between the two).
    """
    actor = _slot_policy(policy, len(envs))
    width = max(max_objects(_sim(env).domain) for env in envs)
    pending = list(episodes)
    slots: list[_Episode | None] = [None] * len(envs)
    while True:
        for k, env in enumerate(envs):
            running = [ep.index for ep in slots if ep is not None]
            if slots[k] is None and pending and (may_start is None or not running or may_start(pending[0][0], running)):
                index, seed = pending.pop(0)
                if on_start is not None:
                    on_start(index)
                options = actor.reset_options(k, seed) if hasattr(actor, "reset_options") else None
                obs, info = env.reset(seed=seed, options=options)
                actor.reset(k, seed)
                slots[k] = _Episode(index, obs, info)
        live = [k for k, ep in enumerate(slots) if ep is not None]
        if not live:
            return
        actions = actor({k: slots[k].obs for k in live})
        for k in live:
            ep = slots[k]
            ep.images.append(ep.obs["pixels"]["top"])
            ep.states.append(ep.obs["agent_pos"])
            ep.forces.append(ep.info["gripper_force"])
            ep.grasps.append(ep.info["grasped"])
            ep.objects.append(_object_positions(envs[k], width))
            if annotations:
                ep.masks.append(envs[k].object_mask())
                ep.contacts.append(envs[k].finger_contact())
            ep.obs, _, terminated, _, ep.info = envs[k].step(actions[k])
            ep.actions.append(ep.info["action"])
            ep.applied.append(ep.info["applied_action"])
            if terminated or len(ep.actions) >= steps:
                slots[k] = None
                if on_done is not None:
                    on_done(ep.index, ep.arrays())
        if on_step is not None:
            on_step(len(live))


def is_dataset(path: Path) -> bool:
    return (path / "meta" / "info.json").is_file()


MANIFEST = "manifest.json"


def _write_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` to ``path`` whole or not at all: a failed write (disk full, interrupt) leaves
    no ``.tmp`` behind, and an ``OSError`` without a file name gets ``path``'s."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(e, OSError) and e.errno is not None and e.filename is None:
            raise OSError(e.errno, e.strerror, str(path)) from e  # the same subclass, naming the file
        raise


def _read_manifest(staging: Path) -> dict | None:
    """The staging folder's manifest, or None if it is missing or unreadable."""
    try:
        manifest = json.loads((staging / "manifest.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return manifest if isinstance(manifest, dict) and {"spec", "start_episode"} <= set(manifest) else None


def _spec_diff(recorded: dict, spec) -> dict:
    """``{field: (recorded, requested)}`` for the fields where ``spec`` (a frozen spec dataclass)
    differs from a recorded one (a field a record predates counts as its default)."""
    defaults = {f.name: f.default for f in fields(type(spec)) if f.default is not MISSING}
    return {
        k: (recorded.get(k, defaults.get(k)), v)
        for k, v in _jsonable(spec).items()
        if recorded.get(k, defaults.get(k)) != v
    }


def check_recorded_spec(root: Path, recorded: dict, spec) -> None:
    """CollectionError naming every setting where ``spec`` differs from the dataset's recorded one."""
    diff = _spec_diff(recorded, spec)
    if diff:
        raise CollectionError(
            f"cannot resume: the dataset at {root} was collected with other settings (dataset, "
            f"requested): {diff}; pass the same flags or choose another --root"
        )


def _check_existing(root: Path, spec: CollectionSpec) -> int:
    """Episodes already in the dataset at ``root`` (which must match ``spec``)."""
    recorded = root / SPEC_FILE
    if recorded.is_file():  # written by every collection since this file exists; older ones: features only
        check_recorded_spec(root, json.loads(recorded.read_text())["spec"], spec)
    info = json.loads((root / "meta" / "info.json").read_text())
    expected = dataset_features(spec.image_size, spec.video, objects=max_objects(spec.domain))
    have = info.get("features", {})
    for key, ft in expected.items():
        got = have.get(key)
        if got is None or got["dtype"] != ft["dtype"] or tuple(got["shape"]) != tuple(ft["shape"]):
            raise CollectionError(
                f"dataset at {root} has feature {key}={got} but this collection writes {ft}; "
                "choose another --root or matching --image_size/--video"
            )
    if spec.heldout_annotations:
        from lerobot_advcurio.data.annotations import ANNOTATIONS_FILE, AnnotationError, load

        try:
            ann = load(root)
        except AnnotationError as e:
            raise CollectionError(str(e)) from None
        if ann is None or len(ann) != int(info["total_frames"]):
            raise CollectionError(
                f"dataset at {root} has no {ANNOTATIONS_FILE} for all its {info['total_frames']} frames, so it "
                "cannot be extended with annotations; collect into another --root"
            )
    robot = get_domain(spec.domain).robot_type
    if info.get("robot_type") != robot:
        raise CollectionError(
            f"dataset at {root} is from robot {info.get('robot_type')!r}, not {robot!r} (domain "
            f"{spec.domain}); choose another --root"
        )
    return int(info["total_episodes"])


def _jsonable(spec) -> dict:
    return json.loads(json.dumps(asdict(spec)))


def prepare(root: Path, spec, episodes: int, resume: bool, check_existing: Callable | None = None) -> int:
    """Check inputs and on-disk state before anything is written; return episodes already done.

    ``spec`` is a :class:`CollectionSpec` (the sim) or another frozen spec with ``validate()``
    (``data.env_collect``), whose ``check_existing(root, spec)`` then checks a dataset to resume.
    """
    spec.validate()
    if episodes < 1:
        raise CollectionError(f"--episodes must be >= 1, got {episodes}")
    try:
        return _prepare(layout(root), spec, resume, check_existing or _check_existing)
    except FolderError as e:
        raise CollectionError(str(e)) from None


def _prepare(lay: Layout, spec, resume: bool, check_existing: Callable) -> int:
    root, staging = lay.root, lay.staging
    check_owned(staging, "staged episodes")
    check_owned(lay.building, "a dataset being built")
    check_owned(lay.old, "the previous dataset during a swap")
    recover(lay)  # a previous run died while swapping the new dataset in
    if root.exists() and not root.is_dir():
        raise CollectionError(f"--root {root} is a file, not a folder; choose a folder path")
    blocking = next((p for p in root.parents if p.exists()), None)
    if blocking is not None and not blocking.is_dir():
        raise CollectionError(f"--root {root} is inside {blocking}, which is a file; choose a folder path")
    done = 0
    if root.exists() and is_dataset(root):
        _drop_stale_staging(lay, int(json.loads((root / "meta" / "info.json").read_text())["total_episodes"]))
        if not resume:
            raise CollectionError(
                f"a dataset already exists at {root}; pass --resume=true to continue it or choose another --root"
            )
        done = check_existing(root, spec)
    elif own_entries(root):
        raise CollectionError(
            f"--root {root} exists and is not a LeRobot dataset (no meta/info.json); choose an empty or new folder"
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
            remove_owned(staging, "staged episodes")
        elif _spec_diff(manifest["spec"], spec):
            diff = _spec_diff(manifest["spec"], spec)
            raise CollectionError(
                f"cannot resume: the staged collection at {staging} was made with other settings "
                f"(staged, requested): {diff}"
            )
    return done


def _drop_stale_staging(lay: Layout, total: int) -> None:
    """Delete our staging folder when the finished dataset (``total`` episodes) already holds its
    episodes: a run died after the swap, while cleaning up (the manifest goes second to last)."""
    staging = lay.staging
    if not staging.exists():
        return
    manifest = _read_manifest(staging)
    staged = [int(p.name[3:9]) for p in staging.glob("ep_*.npz*") if p.name[3:9].isdigit()]
    stale = manifest["start_episode"] < total if manifest is not None else not staged or max(staged) < total
    if stale:
        remove_owned(staging, "staged episodes", last=(MANIFEST,))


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

    ``env`` is one env or a list of envs that run episodes side by side (see
    :func:`rollout_side_by_side`; the data are the same whatever their number). Each episode is
    staged as it finishes.

    ``refit`` (e.g. ``policy.online.OnlineRefit``) updates the policy during collection: its
    ``prepare(i, staging)`` runs before episode ``i`` and once after the last, and brings the
    policy to the state it had when episode ``i`` was (or would have been) collected. With several
    envs, episode ``i`` starts only when every episode before its refit window (``refit.every``
    episodes) is staged, so the refits happen at the same episode counts as with one env.
    """
    envs = list(env) if isinstance(env, (list, tuple)) else [env]
    if not envs:
        raise CollectionError("collect needs at least one env")
    root = Path(root).resolve()
    done = prepare(root, spec, episodes, resume)
    if done >= episodes:
        return {"root": str(root), "episodes": done, "new_episodes": 0, "up_to_date": True}
    if refit is not None and done > 0:
        raise CollectionError(
            f"online refit trains on the episodes from the first one, but {root} already holds {done}; "
            "collect into a new --root"
        )

    if refit is not None:
        refit.bind(root)
    lay = layout(root)
    staging = open_staging(lay, spec, done)

    todo = [i for i in range(done, episodes) if not (staging / f"ep_{i:06d}.npz").exists()]
    steps = spec.episode_length
    bar = tqdm(
        total=(episodes - done) * steps,
        initial=(episodes - done - len(todo)) * steps,
        desc=f"collect {spec.domain}",
        unit="step",
        disable=not progress,
    )
    finished = episodes - done - len(todo)
    if progress:
        bar.set_postfix_str(f"{finished}/{episodes - done} episodes")

    def starting(i: int) -> None:
        if refit is not None:
            refit.prepare(i, staging)

    def staged(i: int, arrays: dict[str, np.ndarray]) -> None:
        nonlocal finished
        _write_atomic(staging / f"ep_{i:06d}.npz", arrays)
        finished += 1
        bar.update(steps - len(arrays["action"]))  # the steps an early end skipped
        if progress:
            bar.set_postfix_str(f"{finished}/{episodes - done} episodes")

    # with online refit, episode i waits for every episode its refit trains on (refits after k * every
    # episodes, the same counts as one env; a hook without ``every`` refits before any episode)
    every = max(int(getattr(refit, "every", 1)), 1) if refit is not None else None
    rollout_side_by_side(
        envs,
        policy,
        [(i, spec.seed + i) for i in todo],
        steps,
        starting,
        staged,
        on_step=bar.update,
        annotations=spec.heldout_annotations,
        may_start=None if every is None else (lambda i, running: all(j >= i // every * every for j in running)),
    )
    bar.close()
    if refit is not None:
        refit.prepare(episodes, staging)  # the refit after the last episodes, if one is due

    stats = _build(lay, spec, done, episodes, progress)
    remove_owned(staging, "staged episodes", last=(MANIFEST,))
    if refit is not None:
        stats.update(refit.summary())
    return collection_summary(root, episodes, done, len(todo), stats)


def collection_summary(root: Path, episodes: int, done: int, collected: int, stats: dict) -> dict:
    """What a finished collection returns: ``collected`` episodes by this call, the rest of the
    ``episodes - done`` it wrote staged by an interrupted run before it."""
    return {
        "root": str(root),
        "episodes": episodes,
        "new_episodes": collected,
        "staged_before": episodes - done - collected,
        "up_to_date": False,
        **stats,
    }


def open_staging(lay: Layout, spec, done: int) -> Path:
    """The staging folder of a collection continuing a dataset of ``done`` episodes (made, with its
    manifest, if new); staged episodes go there as ``ep_<i>.npz`` until the dataset is built."""
    staging = lay.staging
    if not staging.exists():
        make_owned(staging, "staging")
    manifest = staging / MANIFEST
    if not manifest.exists():
        tmp = manifest.with_name(manifest.name + ".tmp")
        try:
            tmp.write_text(json.dumps({"spec": _jsonable(spec), "start_episode": done}, indent=2))
            os.replace(tmp, manifest)  # atomic: a staging folder's manifest is whole or absent
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    start = json.loads(manifest.read_text())["start_episode"]
    if start != done:
        raise CollectionError(
            f"staged episodes at {staging} continue a dataset of {start} episodes, but {lay.root} has {done}; "
            "delete the staging folder"
        )
    return staging


def build_from_staging(lay: Layout, write: Callable[[Path], dict]) -> dict:
    """``write(building)`` writes the dataset into a fresh build folder; it is then swapped into
    place (a failed write leaves nothing half-written; the staged episodes stay)."""
    from lerobot_advcurio.data.folders import discard_build, start_build, swap_into_place

    try:
        stats = write(start_build(lay))
    except BaseException:
        discard_build(lay)
        raise
    swap_into_place(lay)
    return stats


@contextlib.contextmanager
def finished_on_error(ds):
    """On any exception (Ctrl-C included), flush LeRobot's writers of ``ds`` (images, pending videos,
    parquet, metadata) before it propagates: into the build folder the caller then deletes. Left to
    the garbage collector, their finalisers would write after that cleanup and recreate the folder
    without our marker, which a resume then refuses."""
    try:
        yield ds
    except BaseException:
        with contextlib.suppress(Exception):
            lerobot_io.finalize(ds)
        raise


def open_dataset(root: Path, building: Path, repo_id: str, done: int, **create):
    """The LeRobotDataset a collection writes into at ``building``: a copy of the one at ``root``
    to extend when it holds ``done`` > 0 episodes, else a new one (``LeRobotDataset.create(**create)``)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_advcurio.data.folders import INSIDE_PREFIX
    from lerobot_advcurio.data.lerobot_io import quiet_writers, video_backend

    quiet_writers()
    if done > 0:
        shutil.copytree(
            root,
            building,
            ignore=lambda d, names: [n for n in names if n.startswith(INSIDE_PREFIX)] if Path(d) == root else [],
        )
        return LeRobotDataset.resume(repo_id, root=building, video_backend=video_backend())
    return LeRobotDataset.create(repo_id, root=building, video_backend=video_backend(), **create)


def _build(lay: Layout, spec: CollectionSpec, done: int, episodes: int, progress: bool) -> dict:
    return build_from_staging(
        lay, lambda building: _write_dataset(lay.root, lay.staging, building, spec, done, episodes, progress)
    )


def _write_dataset(
    root: Path, staging: Path, building: Path, spec: CollectionSpec, done: int, episodes: int, progress: bool
) -> dict:
    domain = get_domain(spec.domain)
    ds = open_dataset(
        root,
        building,
        spec.repo_id,
        done,
        fps=FPS,
        features=dataset_features(spec.image_size, spec.video, objects=max_objects(spec.domain)),
        robot_type=domain.robot_type,
        use_videos=spec.video,
    )
    with finished_on_error(ds):
        return _write_episodes(ds, root, staging, building, spec, done, episodes, progress)


def _write_episodes(
    ds, root: Path, staging: Path, building: Path, spec: CollectionSpec, done: int, episodes: int, progress: bool
) -> dict:
    domain = get_domain(spec.domain)
    frames = grasped = contacts = 0
    force_sum = 0.0
    first_frame = int(ds.meta.total_frames)  # the global index of the first frame added here
    ann_parts = []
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
                    "object_positions": arrays["object_positions"][t],
                    "task": domain.task if spec.task is None else spec.task,
                }
            )
        lerobot_io.save_episode(ds)
        if spec.heldout_annotations:
            ann_parts.append(_episode_annotations(arrays, i, first_frame + frames, staging))
            contacts += int(arrays["contact"].sum())
        frames += len(arrays["action"])
        grasped += int(arrays["grasped"].sum())
        force_sum += float(arrays["gripper_force"].sum())
    lerobot_io.finalize(ds)
    if spec.heldout_annotations:
        from lerobot_advcurio.data import annotations

        old = annotations.load(building) if done > 0 else None  # copied with the dataset it extends
        annotations.write(
            building / annotations.ANNOTATIONS_FILE, annotations.concat(([old] if old is not None else []) + ann_parts)
        )
    # how the dataset was made, so that a later --resume can refuse other settings
    (building / SPEC_FILE).write_text(json.dumps({"spec": _jsonable(spec)}, indent=2))
    stats = {
        "frames": frames,
        "grasp_fraction": grasped / max(frames, 1),
        "mean_gripper_force": force_sum / max(frames, 1),
    }
    if spec.heldout_annotations:
        stats["contact_fraction"] = contacts / max(frames, 1)
    return stats


def _episode_annotations(arrays: dict[str, np.ndarray], episode: int, first: int, staging: Path):
    """The :class:`~.annotations.Annotations` rows of staged episode ``episode``, whose first frame
    has global index ``first``."""
    from lerobot_advcurio.data.annotations import Annotations

    t = len(arrays["action"])
    if "object_mask" not in arrays or len(arrays["object_mask"]) != t or len(arrays["contact"]) != t:
        raise CollectionError(
            f"staged episode {staging / f'ep_{episode:06d}.npz'} has no annotations for its {t} "
            "frames; delete the staging folder and collect again"
        )
    return Annotations(
        index=np.arange(first, first + t, dtype=np.int64),
        episode_index=np.full(t, episode, dtype=np.int64),
        frame_index=np.arange(t, dtype=np.int64),
        packed_masks=arrays["object_mask"],
        mask_shape=tuple(arrays["images"].shape[1:3]),
        contact=arrays["contact"].astype(bool),
    )
