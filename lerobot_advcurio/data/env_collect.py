"""Collection from any LeRobot env: ``advcurio-collect --env.type=<registered env>``.

The sim collector (``data.collect``) knows the bin arm: its objects, gripper force and annotations.
This one knows only what LeRobot's env contract gives: the simulator an env config's
``sim_settings()`` names (LeRobot 0.7's env API; plugin envs register their config type), built by
that simulator's LeRobot integration (``lerobot.sim.integrations.<type>.env_fns``), whose
observations the integration maps to LeRobot keys (``pixels`` as one image or a dict of cameras,
``agent_pos``, ``environment_state``) and whose action space is a bounded ``Box``. The env is kept
as the simulator gives it, not wrapped in LeRobot's ``LocalVectorEnv``: that one's action space is
unbounded, and random collection draws inside the env's own bounds.

The dataset holds each camera (``observation.images.<name>``, or ``observation.image``), the
state (``observation.state``), ``observation.environment_state`` when the env gives one, and the
action commanded. Feature names come from the env config's or the env's ``state_names`` /
``action_names`` where it declares them (the policy's action semantics are read from them when
training starts), else they are numbered.

Staging, resume and the swap into place are the sim collector's (``data.collect``, ``data.folders``):
every episode is staged as it ends, an interrupted collection resumes with ``--resume=true``, and a
resume with other settings (env, policy, seed, ...) is refused before the env steps.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from lerobot_advcurio.data import lerobot_io
from lerobot_advcurio.data.collect import (
    SPEC_FILE,
    CollectionError,
    _jsonable,
    _write_atomic,
    build_from_staging,
    check_recorded_spec,
    collection_summary,
    finished_on_error,
    open_dataset,
    open_staging,
    prepare,
)
from lerobot_advcurio.data.folders import layout, remove_owned

OBS_IMAGE, OBS_IMAGES, OBS_STATE = "observation.image", "observation.images", "observation.state"
OBS_ENV_STATE = "observation.environment_state"


@dataclass(frozen=True)
class EnvCollectionSpec:
    """What is collected from a LeRobot env; a resume must match the interrupted run on every field."""

    env_type: str
    env: str  # the env config's settings as sorted JSON
    policy: str
    seed: int
    episode_length: int
    video: bool
    repo_id: str
    task: str | None = None  # the task text every frame records (None: the env's own)

    def validate(self) -> None:
        if self.seed < 0:
            raise CollectionError(f"--seed must be >= 0, got {self.seed}")
        if self.episode_length < 2:
            raise CollectionError(f"--episode_length must be >= 2, got {self.episode_length}")
        if "/" not in self.repo_id:
            raise CollectionError(f"repo_id must look like 'user/name', got {self.repo_id!r}")


def env_settings(env_cfg) -> str:
    """The env config's own settings as sorted JSON (features are derived from them)."""
    skip = {"features", "features_map"}
    values = {f.name: getattr(env_cfg, f.name) for f in fields(env_cfg) if f.name not in skip}
    return json.dumps(values, sort_keys=True, default=str)


def make_vector_env(env_cfg):
    """A one-env vector env of ``env_cfg``'s simulator, built as LeRobot builds it (the config's
    ``sim_settings()`` through the simulator's integration; the first suite and task of a benchmark).
    Its ``sim_config`` attribute holds the resolved settings (fps, state and action names)."""
    import importlib

    import gymnasium as gym
    from lerobot.sim import SimConfig, SimSettings
    from lerobot.sim.integrations import simulator_required

    settings = SimSettings(**env_cfg.sim_settings())
    with simulator_required(settings.type):
        integration = importlib.import_module(f"lerobot.sim.integrations.{settings.type}")
        if not hasattr(integration, "env_fns"):
            raise CollectionError(
                f"LeRobot's {settings.type} simulator steps whole batches only (no env_fns); advcurio-collect "
                "steps one env: collect from another env"
            )
        factories = integration.env_fns(task=settings.task, n_envs=1, **settings.kwargs)
        suite = next(iter(factories))
        make = next(iter(factories[suite].values()))[0]
        vec = gym.vector.SyncVectorEnv([make])
        vec.sim_config = SimConfig.resolve(settings, suite)
    return vec


# -- what the env gives -----------------------------------------------------------------------
def _names(env_cfg, vec, attr: str, size: int, prefix: str) -> list[str]:
    """The component names the env declares: its LeRobot settings', its config's or its own, else numbered."""
    names = list(getattr(getattr(vec, "sim_config", None), attr, None) or ()) or getattr(env_cfg, attr, None)
    if not names:
        try:
            names = vec.get_attr(attr)[0]
        except (AttributeError, NotImplementedError):
            names = None
    if not names:
        return [f"{prefix}_{i}" for i in range(size)]
    names = [str(n) for n in names]
    if len(names) != size:
        raise CollectionError(f"the env declares {len(names)} {attr} for a {size}-D {prefix}; fix the env's {attr}")
    return names


def _box(space, what: str):
    from gymnasium.spaces import Box

    if not isinstance(space, Box):
        raise CollectionError(f"the env's {what} is a {type(space).__name__}; advcurio-collect needs a Box")
    return space


def env_features(env_cfg, vec, video: bool) -> dict:
    """The dataset features for ``vec`` (a one-env vector env of ``env_cfg``), from its spaces."""
    from gymnasium.spaces import Dict

    obs_space = vec.single_observation_space
    if not isinstance(obs_space, Dict):
        raise CollectionError(
            f"the env's observations are a {type(obs_space).__name__}; advcurio-collect needs LeRobot's dict "
            "observations (pixels, agent_pos)"
        )
    features: dict = {}
    pixels = obs_space.spaces.get("pixels")
    cameras = (
        {f"{OBS_IMAGES}.{k}": v for k, v in pixels.spaces.items()}
        if isinstance(pixels, Dict)
        else ({OBS_IMAGE: pixels} if pixels is not None else {})
    )
    if not cameras:
        raise CollectionError("the env gives no camera image (no 'pixels' observation); the predictor needs one")
    for key, space in cameras.items():
        shape = tuple(_box(space, f"camera {key}").shape)
        if len(shape) != 3 or shape[2] != 3:
            raise CollectionError(f"camera {key} gives frames of shape {shape}; advcurio-collect needs H x W x 3")
        features[key] = {
            "dtype": "video" if video else "image",
            "shape": shape,
            "names": ["height", "width", "channels"],
        }
    if "agent_pos" not in obs_space.spaces:
        raise CollectionError("the env gives no robot state ('agent_pos' observation); the predictor needs one")
    (state_dim,) = _box(obs_space["agent_pos"], "agent_pos").shape
    features[OBS_STATE] = {
        "dtype": "float32",
        "shape": (state_dim,),
        "names": _names(env_cfg, vec, "state_names", state_dim, "state"),
    }
    if "environment_state" in obs_space.spaces:
        (n,) = _box(obs_space["environment_state"], "environment_state").shape
        features[OBS_ENV_STATE] = {"dtype": "float32", "shape": (n,), "names": [f"env_{i}" for i in range(n)]}
    action = _box(vec.single_action_space, "action space")
    if len(action.shape) != 1:
        raise CollectionError(f"the env's actions have shape {action.shape}; advcurio-collect needs a vector")
    features["action"] = {
        "dtype": "float32",
        "shape": tuple(action.shape),
        "names": _names(env_cfg, vec, "action_names", action.shape[0], "action"),
    }
    return features


def observation_frame(obs: dict) -> dict[str, np.ndarray]:
    """The stored observation of a one-env vector env's observation (batch dim dropped)."""
    out = {}
    pixels = obs["pixels"]
    if isinstance(pixels, dict):
        out.update({f"{OBS_IMAGES}.{k}": np.asarray(v)[0].astype(np.uint8) for k, v in pixels.items()})
    else:
        out[OBS_IMAGE] = np.asarray(pixels)[0].astype(np.uint8)
    out[OBS_STATE] = np.asarray(obs["agent_pos"], dtype=np.float32)[0]
    if "environment_state" in obs:
        out[OBS_ENV_STATE] = np.asarray(obs["environment_state"], dtype=np.float32)[0]
    return out


def frame_task(vec, given: str | None, env_type: str) -> str:
    """The task text the frames record: ``given`` (``--task``), else the env's own; a note on
    stderr where that is empty (QA tools flag an empty task)."""
    task = env_task(vec) if given is None else given
    if not task:
        print(
            f"advcurio-collect: note: --env.type={env_type} declares no task text, so every frame records an "
            "empty task; give one with --task='...'",
            file=sys.stderr,
        )
    return task


def env_task(vec) -> str:
    """The env's task text (as ``lerobot-eval`` reads it), or ''."""
    for attr in ("task_description", "task"):
        try:
            value = vec.call(attr)[0]
        except (AttributeError, NotImplementedError):
            continue
        if isinstance(value, str):
            return value
    return ""


# -- policies ---------------------------------------------------------------------------------
class UniformRandomPolicy:
    """Actions uniform in the env's action bounds, seeded per episode."""

    def __init__(self, space):
        low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
        if not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise CollectionError(
                "the env's action space is unbounded; random collection draws inside its bounds, so the env "
                "must declare them"
            )
        self.low, self.high = low, high
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, observation: dict) -> np.ndarray:
        return self.rng.uniform(self.low, self.high).astype(np.float32)


def check_checkpoint_features(policy_config, features: dict, env_type: str) -> None:
    """The checkpoint's inputs and action against what the env gives (one-line CollectionError)."""
    from lerobot.configs.types import FeatureType

    hint = f"train the checkpoint on data from --env.type={env_type}, or collect from the env it was trained on"
    for key, ft in policy_config.input_features.items():
        if ft.type is FeatureType.VISUAL:
            if key not in features:
                cams = ", ".join(k for k, f in features.items() if f["dtype"] in ("video", "image"))
                raise CollectionError(f"the checkpoint reads camera {key}, the env gives {cams}; {hint}")
        elif key not in features:
            raise CollectionError(f"the checkpoint reads {key}, which the env does not give; {hint}")
        elif tuple(ft.shape) != tuple(features[key]["shape"]):
            raise CollectionError(
                f"the checkpoint reads {key} of shape {tuple(ft.shape)}, the env gives {tuple(features[key]['shape'])}; "
                f"{hint}"
            )
    want = tuple(policy_config.output_features["action"].shape)
    have = tuple(features["action"]["shape"])
    if want != have:
        raise CollectionError(f"the checkpoint plans {want[0]}-D actions, the env takes {have[0]}-D ones; {hint}")


class LeRobotEnvPolicy:
    """A saved policy acting in a LeRobot env as ``lerobot-eval`` drives it: LeRobot's observation
    conversion, the env's processors, the policy's processors; ``(A,)`` actions."""

    def __init__(self, env_policy, env_cfg, task: str):
        self.inner = env_policy  # policy.runner.EnvPolicy: its policy, processors and seeding
        self.env_pre, self.env_post = env_cfg.get_env_processors()
        self.task = task

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)

    def __call__(self, observation: dict) -> np.ndarray:
        import torch
        from lerobot.envs.utils import preprocess_observation

        batch = preprocess_observation(observation)
        batch["task"] = [self.task]
        batch = self.inner.pre(self.env_pre(batch))
        with torch.inference_mode():
            action = self.inner.policy.select_action(batch)
        action = self.env_post({"action": self.inner.post(action)})["action"]
        return action[0].detach().cpu().numpy().astype(np.float32)


# -- collection -------------------------------------------------------------------------------
def rollout(vec, policy: Callable, seed: int, steps: int) -> dict[str, np.ndarray]:
    """One episode of at most ``steps`` frames (observation_t, action_t); it ends where the env
    terminates or truncates."""
    obs, _ = vec.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset(seed=seed)
    frames: dict[str, list] = {}
    for _ in range(steps):
        action = np.asarray(policy(obs), dtype=np.float32).reshape(-1)
        for key, value in observation_frame(obs).items():
            frames.setdefault(key, []).append(value)
        frames.setdefault("action", []).append(action)
        obs, _, terminated, truncated, _ = vec.step(action[None])
        if bool(np.asarray(terminated)[0]) or bool(np.asarray(truncated)[0]):
            break
    return {k: np.stack(v) for k, v in frames.items()}


def check_existing_env_dataset(features: dict):
    """The resume check of a dataset made by this collector: same spec, same features."""

    def check(root: Path, spec: EnvCollectionSpec) -> int:
        recorded = root / SPEC_FILE
        if not recorded.is_file() or "env_type" not in json.loads(recorded.read_text())["spec"]:
            raise CollectionError(
                f"the dataset at {root} was not collected from a LeRobot env by advcurio-collect; choose another --root"
            )
        check_recorded_spec(root, json.loads(recorded.read_text())["spec"], spec)
        info = json.loads((root / "meta" / "info.json").read_text())
        for key, ft in features.items():
            got = info["features"].get(key)
            if got is None or got["dtype"] != ft["dtype"] or tuple(got["shape"]) != tuple(ft["shape"]):
                raise CollectionError(
                    f"dataset at {root} has feature {key}={got} but this env writes {ft}; choose another --root"
                )
        return int(info["total_episodes"])

    return check


def collect_env(
    env_cfg,
    vec,
    policy: Callable,
    spec: EnvCollectionSpec,
    root: str | Path,
    episodes: int,
    features: dict,
    resume: bool = False,
    progress: bool = True,
) -> dict:
    """Collect ``episodes`` episodes of ``policy`` in ``vec`` into the LeRobotDataset at ``root``
    (episode ``i`` seeded ``spec.seed + i``); a summary dict."""
    root = Path(root).resolve()
    done = prepare(root, spec, episodes, resume, check_existing_env_dataset(features))
    if done >= episodes:
        return {"root": str(root), "episodes": done, "new_episodes": 0, "up_to_date": True}
    lay = layout(root)
    staging = open_staging(lay, spec, done)
    space = vec.single_action_space
    low, high = np.asarray(space.low), np.asarray(space.high)
    todo = [i for i in range(done, episodes) if not (staging / f"ep_{i:06d}.npz").exists()]
    for i in tqdm(todo, desc=f"collect {spec.env_type}", unit="ep", disable=not progress):
        _write_atomic(staging / f"ep_{i:06d}.npz", rollout(vec, policy, spec.seed + i, spec.episode_length))
    task = env_task(vec) if spec.task is None else spec.task

    def write(building: Path) -> dict:
        return _write(root, staging, building, spec, env_cfg, features, task, done, episodes, (low, high), progress)

    stats = build_from_staging(lay, write)
    remove_owned(staging, "staged episodes", last=("manifest.json",))
    return collection_summary(root, episodes, done, len(todo), stats)


def _write(root, staging, building, spec, env_cfg, features, task, done, episodes, bounds, progress) -> dict:
    ds = open_dataset(
        root,
        building,
        spec.repo_id,
        done,
        fps=int(env_cfg.fps),
        features=features,
        robot_type=spec.env_type,
        use_videos=spec.video,
    )
    frames = outside = at_bounds = 0
    low, high = bounds
    with finished_on_error(ds):
        for i in tqdm(range(done, episodes), desc="write dataset", unit="ep", disable=not progress):
            with np.load(staging / f"ep_{i:06d}.npz") as ep:
                arrays = {k: ep[k] for k in ep.files}
            for t in range(len(arrays["action"])):
                ds.add_frame({**{k: arrays[k][t] for k in features}, "task": task})
            lerobot_io.save_episode(ds)
            a = arrays["action"]
            outside += int(((a < low - 1e-6) | (a > high + 1e-6)).any(axis=1).sum())
            # on a bound: a command clipped onto the edge (a uniform draw lands there with probability 0)
            at_bounds += int(
                (np.isclose(a, low, rtol=0, atol=1e-6) | np.isclose(a, high, rtol=0, atol=1e-6)).any(axis=1).sum()
            )
            frames += len(a)
        lerobot_io.finalize(ds)
    (building / SPEC_FILE).write_text(json.dumps({"spec": _jsonable(spec)}, indent=2))
    return {"frames": frames, "actions_outside_bounds": outside, "actions_at_bounds": at_bounds}
