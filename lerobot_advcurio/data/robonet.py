"""Convert RoboNet HDF5 trajectories into a LeRobotDataset (v3.0) with the keys our sim datasets use.

One RoboNet file (one trajectory) becomes one LeRobot episode:

- ``observation.images.top``: camera ``camera`` of the file, decoded, resized to ``image_size`` (area
  interpolation when shrinking, cubic when enlarging, as RoboNet's loader does) and in RGB order.
- ``observation.state``: ``env/state`` as stored, in float32 (``target_sdim`` values, RoboNet: 5 =
  x, y, z, theta, gripper). A file with another state size is skipped: a dataset has one state size,
  so convert robots with other state sizes into their own dataset (``robots``, ``target_sdim``).
- ``action``: ``policy/actions`` as stored when they already have ``target_adim`` values; 4-D actions
  of an ``autograsp`` trajectory get RoboNet's imputed gripper as a 5th value (see
  :func:`impute_autograsp`). Any other dimension mismatch is an error for that file (no padding or
  cutting, unlike RoboNet's optional loader modes).
- task: ``"robonet <robot>: <file name>"``, so every frame traces back to its source file; the same
  provenance, with the decoding details, is in ``meta/robonet_sources.json`` (one entry per episode).

Time alignment: a file holds T images and states and T-1 actions (the last observation is the one
after the last action). LeRobot pairs each frame with an action, so frame t is (image_t, state_t,
action_t) for t < T-1 and the last observation is dropped, as ``collect`` does for the sim. When the
counts disagree, the shortest of images, states and actions + 1 sets T (RoboNet's rule).

Colour: exactly RoboNet's loader (``hdf5_loader.load_camera_imgs``): a frame is decoded to an RGB
array (PyAV for mp4, as imageio does; ``cv2.imdecode(...)[:, :, ::-1]`` for jpg), and the channels
are then reversed once more when ``image_format`` is ``BGR``, for either encoding. Without the
attribute the standard decode is taken as meant (``RGB``), i.e. a normal file shows its true colours.

``robot_type`` is the robot of the ``metadata`` attrs when every converted file has the same one,
``"mixed"`` otherwise (the per-episode robot is in the task string and in ``robonet_sources.json``).
Files that cannot be read are reported by name with the reason and skipped; files whose robot does
not match ``robots`` are filtered out (the robot is checked first, so a broken file of another robot
counts as filtered). With ``strict``, any skipped file fails the run; the remaining files are still
checked so that every problem is reported, and nothing is written.

The dataset is built in ``<root>.building`` and moved into place only when complete, so a failed or
killed run never leaves a half-written dataset at ``root`` (a stale build folder is removed on the
next run).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .collect import IMAGE_KEY, dataset_features, is_dataset, video_width_problem

SOURCES_FILE = "meta/robonet_sources.json"
MIXED_ROBOTS = "mixed"


class ConversionError(ValueError):
    """Bad converter input; the message says what to fix. Nothing has been written."""


class NothingConverted(RuntimeError):
    """No file was converted, or ``strict`` met a file it had to skip. Nothing has been written."""


class RoboNetFileError(ValueError):
    """One file cannot be converted (unreadable, missing groups, mismatched dimensions)."""


class FilteredOut(Exception):
    """The file is from a robot that the conversion does not keep."""

    def __init__(self, robot: str):
        super().__init__(robot)
        self.robot = robot


@dataclass(frozen=True)
class ConvertSpec:
    """How files are converted; see :func:`convert`."""

    image_size: tuple[int, int] = (48, 64)
    camera: int = 0
    target_adim: int = 5
    target_sdim: int = 5
    robots: tuple[str, ...] = ()  # keep only these robots (case-insensitive); empty: all
    video: bool = True
    fps: int = 10

    def validate(self) -> None:
        h, w = self.image_size
        if h < 8 or w < 8:
            raise ConversionError(f"image_size must be at least 8x8, got {h}x{w}; e.g. --image_size=48,64")
        if self.video and (problem := video_width_problem(w)):
            raise ConversionError(problem)
        if self.camera < 0:
            raise ConversionError(f"--camera must be >= 0, got {self.camera}")
        if self.target_adim < 1 or self.target_sdim < 1:
            raise ConversionError(
                f"--target_adim and --target_sdim must be >= 1, got {self.target_adim} and {self.target_sdim}"
            )
        if self.fps < 1:
            raise ConversionError(f"--fps must be >= 1, got {self.fps}")


@dataclass
class Trajectory:
    """One converted file: ``len(actions)`` frames, each (image_t, state_t, action_t)."""

    name: str
    robot: str
    images: np.ndarray  # (N, H, W, 3) uint8 RGB
    states: np.ndarray  # (N, sdim) float32
    actions: np.ndarray  # (N, adim) float32
    info: dict = field(default_factory=dict)  # provenance: encoding, image_format, source sizes, ...

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def task(self) -> str:
        return f"robonet {self.robot}: {self.name}"


# ---------------------------------------------------------------------------------------------
# Reading one file


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.shape == ():
        return _text(value[()])
    return str(value)


def _attr(obj, key: str, default=None):
    return obj.attrs[key] if key in obj.attrs else default


def impute_autograsp(actions: np.ndarray, states: np.ndarray, low_bound, high_bound) -> np.ndarray:
    """RoboNet's gripper for 4-D autograsp actions: append a 5th value to each action.

    Action t gets ``high_bound[-1]`` when the gripper state after it, ``states[t + 1, -1]``, is above
    the midpoint of ``low_bound[-1]`` and ``high_bound[-1]`` (strictly), else ``low_bound[-1]``.
    """
    low, high = float(np.ravel(low_bound)[-1]), float(np.ravel(high_bound)[-1])
    mid = (low + high) / 2.0
    n = len(actions)
    grip = np.where(states[1 : n + 1, -1] > mid, high, low)
    return np.concatenate([actions, grip[:, None].astype(actions.dtype)], axis=1)


def _bounds(f, key: str):
    """``metadata`` attr ``low_bound``/``high_bound``, else the first row of ``env/<key>`` (RoboNet's fallback)."""
    value = _attr(f["metadata"], key)
    if value is None and key in f["env"]:
        value = f["env"][key][0]
    if value is None:
        raise RoboNetFileError(f"autograsp actions need metadata attr {key!r}, which is missing")
    return np.asarray(value, dtype=np.float64)


def _camera_group(env, camera: int):
    n_cams = _attr(env, "n_cams")
    if n_cams is None:
        n_cams = sum(1 for k in env.keys() if re.fullmatch(r"cam\d+_video", k))
    n_cams = int(n_cams)
    if not 0 <= camera < n_cams:
        raise RoboNetFileError(f"--camera={camera} but the file has {n_cams} camera(s) (cam0..cam{n_cams - 1})")
    key = f"cam{camera}_video"
    if key not in env:
        raise RoboNetFileError(f"missing group env/{key}")
    return env[key]


def _encoding(env, cam) -> str:
    encoding = _attr(env, "cam_encoding")
    if encoding is None:  # infer from the layout
        encoding = "mp4" if "frames" in cam else "jpg"
    encoding = _text(encoding).lower()
    if encoding not in ("mp4", "jpg"):
        raise RoboNetFileError(f"unsupported cam_encoding {encoding!r} (expected 'mp4' or 'jpg')")
    return encoding


def _image_format(dataset) -> str:
    fmt = _attr(dataset, "image_format")
    if fmt is None:  # the standard (RGB) decode is what the file means
        return "RGB"
    fmt = _text(fmt).upper()
    if fmt not in ("RGB", "BGR"):
        raise RoboNetFileError(f"unsupported image_format {fmt!r} (expected 'RGB' or 'BGR')")
    return fmt


def _decode_mp4(data: bytes, n: int) -> list[np.ndarray]:
    import av

    frames = []
    level = av.logging.get_level()
    av.logging.set_level(av.logging.ERROR)  # FFmpeg's complaint goes into the exception, not onto stderr
    try:
        with av.logging.Capture(), av.open(io.BytesIO(data), mode="r") as container:
            for frame in container.decode(video=0):
                frames.append(frame.to_ndarray(format="rgb24"))
                if len(frames) == n:
                    break
    except Exception as e:  # PyAV raises several FFmpeg error types for damaged streams
        raise RoboNetFileError(f"mp4 video cannot be decoded ({type(e).__name__}: {e})") from None
    finally:
        av.logging.set_level(level)
    return frames


def _decode_jpg(cam, t: int) -> np.ndarray:
    import cv2

    key = f"frame{t}"
    if key not in cam:
        raise RoboNetFileError(f"missing jpg frame {cam.name}/{key}")
    buf = np.asarray(cam[key][()], dtype=np.uint8).reshape(-1)
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if img is None:
        raise RoboNetFileError(f"jpg frame {cam.name}/{key} cannot be decoded")
    return img[:, :, ::-1]  # cv2 decodes to BGR; RoboNet's loader reverses it to RGB first


def _resize(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    import cv2

    h, w = size
    if img.shape[:2] == (h, w):
        return img
    shrink = h * w < img.shape[0] * img.shape[1]
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_CUBIC)


def _read_images(env, spec: ConvertSpec, n_states: int) -> tuple[np.ndarray, dict]:
    """The first ``min(n_states, image count)`` frames of the chosen camera, resized, RGB."""
    cam = _camera_group(env, spec.camera)
    encoding = _encoding(env, cam)
    if encoding == "mp4":
        if "frames" not in cam:
            raise RoboNetFileError(f"missing dataset {cam.name}/frames (cam_encoding is mp4)")
        frames_ds = cam["frames"]
        fmt = _image_format(frames_ds)
        declared = _attr(frames_ds, "T")
        want = n_states if declared is None else min(n_states, int(declared))
        raw = _decode_mp4(np.asarray(frames_ds[()], dtype=np.uint8).tobytes(), want)
        if len(raw) < want:
            raise RoboNetFileError(f"mp4 video has {len(raw)} frames, expected {want} (truncated?)")
    else:
        count = sum(1 for k in cam.keys() if re.fullmatch(r"frame\d+", k))
        if count == 0:
            raise RoboNetFileError(f"no jpg frames in {cam.name} (cam_encoding is jpg)")
        fmt = _image_format(cam["frame0"] if "frame0" in cam else cam)
        raw = [_decode_jpg(cam, t) for t in range(min(n_states, count))]
    if not raw:
        raise RoboNetFileError(f"no frames to convert in {cam.name} ({n_states} states)")
    source_shape = [int(v) for v in raw[0].shape]
    images = np.stack([_resize(img, spec.image_size) for img in raw])  # decoders give (H, W, 3) uint8
    if fmt == "BGR":
        images = images[..., ::-1]
    info = {"encoding": encoding, "image_format": fmt, "source_image_shape": source_shape}
    return np.ascontiguousarray(images, dtype=np.uint8), info


def _actions(f, states: np.ndarray, actions: np.ndarray, target_adim: int) -> tuple[np.ndarray, bool]:
    adim = actions.shape[1]
    if adim == target_adim:
        return actions, False
    primitives = _text(_attr(f["metadata"], "primitives", "")).lower()
    if adim + 1 == target_adim and primitives == "autograsp":
        return impute_autograsp(actions, states, _bounds(f, "low_bound"), _bounds(f, "high_bound")), True
    if adim + 1 == target_adim:
        raise RoboNetFileError(
            f"actions are {adim}-D and primitives is {primitives or 'unset'!r}: only autograsp trajectories get "
            f"an imputed gripper; use --target_adim={adim} to keep {adim}-D actions"
        )
    raise RoboNetFileError(f"actions are {adim}-D but --target_adim={target_adim}")


def _array(f, path: str) -> np.ndarray:
    group, _, name = path.rpartition("/")
    if group not in f:
        raise RoboNetFileError(f"missing group {group}")
    if name not in f[group]:
        raise RoboNetFileError(f"missing dataset {path}")
    value = np.asarray(f[path][()], dtype=np.float64)  # exact for float32 and float64 sources
    if value.ndim != 2:
        raise RoboNetFileError(f"{path} has shape {value.shape}, expected (T, dim)")
    if not np.isfinite(value).all():
        raise RoboNetFileError(f"{path} contains NaN or infinite values")
    return value


def file_robot(f) -> str:
    if "metadata" not in f:
        raise RoboNetFileError("missing group metadata")
    robot = _attr(f["metadata"], "robot")
    if robot is None:
        raise RoboNetFileError("metadata has no 'robot' attr")
    return _text(robot)


def load_trajectory(path: str | Path, spec: ConvertSpec) -> Trajectory:
    """Read one RoboNet file.

    Raises :class:`RoboNetFileError` (with the reason) when the file cannot be converted and
    :class:`FilteredOut` when ``spec.robots`` does not keep its robot.
    """
    import h5py

    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        reason = " ".join(str(e).split()) or type(e).__name__
        raise RoboNetFileError(f"not a readable HDF5 file ({reason})") from None
    try:
        with f:
            robot = file_robot(f)
            if spec.robots and robot.lower() not in {r.lower() for r in spec.robots}:
                raise FilteredOut(robot)
            states = _array(f, "env/state")
            actions = _array(f, "policy/actions")
            if states.shape[1] != spec.target_sdim:
                raise RoboNetFileError(
                    f"state is {states.shape[1]}-D but --target_sdim={spec.target_sdim} (a dataset has one state size)"
                )
            n = min(len(states), len(actions) + 1)
            images, info = _read_images(f["env"], spec, n)
            n = min(n, len(images))
            if n < 2:
                raise RoboNetFileError(f"only {n} observation(s): a trajectory needs at least 2")
            actions, imputed = _actions(f, states[:n], actions[: n - 1], spec.target_adim)
    except (RoboNetFileError, FilteredOut):
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:  # damaged data inside the file
        raise RoboNetFileError(f"cannot read the file ({type(e).__name__}: {e})") from None
    info.update(
        camera=spec.camera,
        source_states=int(len(states)),
        source_action_dim=int(actions.shape[1] - imputed),
        imputed_gripper=bool(imputed),
    )
    return Trajectory(path.name, robot, images[: n - 1], states[: n - 1].astype(np.float32),
                      actions.astype(np.float32), info)


# ---------------------------------------------------------------------------------------------
# Writing the dataset


def find_files(src: str | Path) -> list[Path]:
    """``src`` itself when it is a file, else the ``*.hdf5`` files directly in the folder, sorted."""
    src = Path(src)
    if not src.exists():
        raise ConversionError(f"--src {src} does not exist; point it at a folder of RoboNet *.hdf5 files or one file")
    if src.is_file():
        return [src]
    files = sorted(p for p in src.glob("*.hdf5") if p.is_file())
    if not files:
        nested = next(src.rglob("*.hdf5"), None)
        hint = f" (there are some in subfolders, e.g. {nested.parent}: point --src there)" if nested else ""
        raise ConversionError(f"no *.hdf5 files in --src {src}{hint}")
    return files


def _siblings(root: Path) -> tuple[Path, Path]:
    return root.with_name(root.name + ".building"), root.with_name(root.name + ".old")


def prepare(src: str | Path, root: str | Path, repo_id: str, spec: ConvertSpec, overwrite: bool = False) -> list[Path]:
    """Check every input and the on-disk state before anything is written; return the files to read."""
    spec.validate()
    if "/" not in repo_id:
        raise ConversionError(f"repo_id must look like 'user/name', got {repo_id!r}")
    root = Path(root)
    files = find_files(src)
    _, old = _siblings(root)
    if old.exists():  # a previous run died while swapping the new dataset in
        if is_dataset(root):
            shutil.rmtree(old)
        elif not root.exists():
            os.replace(old, root)
    if root.exists() and not root.is_dir():
        raise ConversionError(f"--root {root} is a file, not a folder; choose a folder path")
    if is_dataset(root):
        if not overwrite:
            raise ConversionError(
                f"a dataset already exists at {root}; pass --overwrite=true to replace it or choose another --root"
            )
    elif root.exists() and any(root.iterdir()):
        raise ConversionError(
            f"--root {root} exists and is not a LeRobot dataset (no meta/info.json); choose an empty or new folder"
        )
    return files


def _report_to_stderr(message: str) -> None:
    tqdm.write(message, file=sys.stderr)


def convert(
    src: str | Path,
    root: str | Path,
    repo_id: str,
    spec: ConvertSpec = ConvertSpec(),
    strict: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    report: Callable[[str], None] = _report_to_stderr,
) -> dict:
    """Convert the RoboNet file(s) at ``src`` into the LeRobotDataset at ``root``; return a summary.

    ``report`` receives one line per skipped file (``"skipped NAME: REASON"``). Raises
    :class:`ConversionError` for bad input and :class:`NothingConverted` when no file was converted
    (or, with ``strict``, when any file had to be skipped); in both cases nothing is written.
    """
    root = Path(root)
    files = prepare(src, root, repo_id, spec, overwrite)

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from .lerobot_io import quiet_writers, swap_into_place, video_backend

    quiet_writers()
    building, _ = _siblings(root)
    if building.exists():  # left by a killed run
        shutil.rmtree(building)
    ds = None
    sources: list[dict] = []
    skipped: list[dict] = []
    filtered: dict[str, int] = {}
    frames = 0
    bar = tqdm(files, desc="convert robonet", unit="file", disable=not progress)
    try:
        for path in bar:
            try:
                traj = load_trajectory(path, spec)
            except RoboNetFileError as e:
                reason = " ".join(str(e).split())  # one line, whatever the library said
                skipped.append({"file": path.name, "reason": reason})
                report(f"skipped {path.name}: {reason}")
                continue
            except FilteredOut as e:
                filtered[e.robot] = filtered.get(e.robot, 0) + 1
                continue
            if strict and skipped:
                continue  # keep checking the rest so that every problem is reported, but write nothing more
            if ds is None:
                ds = LeRobotDataset.create(
                    repo_id,
                    fps=spec.fps,
                    features=dataset_features(spec.image_size, spec.video, spec.target_sdim, spec.target_adim,
                                             interaction=False),
                    root=building,
                    robot_type=traj.robot,
                    use_videos=spec.video,
                    video_backend=video_backend(),
                )
            for t in range(len(traj)):
                ds.add_frame(
                    {
                        IMAGE_KEY: traj.images[t],
                        "observation.state": traj.states[t],
                        "action": traj.actions[t],
                        "task": traj.task,
                    }
                )
            ds.save_episode()
            sources.append({"episode_index": len(sources), "file": traj.name, "robot": traj.robot,
                            "frames": len(traj), **traj.info})
            frames += len(traj)
            bar.set_postfix(converted=len(sources), skipped=len(skipped), refresh=False)
        counts = (f"{len(files)} file(s): {len(sources)} converted, {len(skipped)} skipped, "
                  f"{sum(filtered.values())} filtered")
        if strict and skipped:
            raise NothingConverted(
                f"--strict and {len(skipped)} file(s) could not be converted (first: {skipped[0]['file']}: "
                f"{skipped[0]['reason']}); nothing was written. {counts}"
            )
        if not sources:
            why = ""
            if filtered and spec.robots:
                why = (f"; no file is from robot {'/'.join(spec.robots)} (found: "
                       f"{', '.join(f'{r} x{c}' for r, c in sorted(filtered.items()))})")
            raise NothingConverted(f"nothing was converted from {src}{why}. {counts}")
        ds.finalize()
    except BaseException:
        if ds is not None:
            with contextlib.suppress(Exception):
                ds.finalize()  # close the writers before the folder goes
        if building.exists():
            shutil.rmtree(building)
        raise
    finally:
        bar.close()

    robots = sorted({s["robot"] for s in sources})
    robot_type = robots[0] if len(robots) == 1 else MIXED_ROBOTS
    info_path = building / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    if info.get("robot_type") != robot_type:
        info["robot_type"] = robot_type
        info_path.write_text(json.dumps(info, indent=4))
    (building / SOURCES_FILE).write_text(json.dumps(sources, indent=1))

    swap_into_place(building, root)
    return {
        "root": str(root),
        "repo_id": repo_id,
        "robot_type": robot_type,
        "robots": robots,
        "files": len(files),
        "converted": len(sources),
        "skipped": skipped,
        "filtered": sum(filtered.values()),
        "filtered_robots": dict(sorted(filtered.items())),
        "frames": frames,
        "imputed_gripper": sum(s["imputed_gripper"] for s in sources),
    }

