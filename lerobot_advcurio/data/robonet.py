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
counts as filtered; only a file with data outside itself, checked before anything is read, counts
as skipped whatever its robot). With ``strict``, any skipped file fails the run; the remaining files are still
checked so that every problem is reported, and nothing is written.

The dataset is built in ``<root>.building`` (a folder the converter marks as its own, see
``folders``) and moved into place only when complete, so a failed or killed run never leaves a
half-written dataset at ``root`` (a stale build folder of ours is removed on the next run).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from lerobot_advcurio.data import lerobot_io
from lerobot_advcurio.data.collect import (
    IMAGE_KEY,
    dataset_features,
    image_size_problem,
    is_dataset,
    video_width_problem,
)
from lerobot_advcurio.data.folders import (
    FolderError,
    check_owned,
    discard_build,
    layout,
    own_entries,
    recover,
    start_build,
    swap_into_place,
)

SOURCES_FILE = "meta/robonet_sources.json"
MIXED_ROBOTS = "mixed"

# Input checks. A file that fails one is skipped with the reason; it is never written and never stops the run.
# - The data must be in the file itself: external links, external raw storage and virtual datasets (which
#   make h5py read other files, any local file for external storage) are refused wherever they are in the
#   file, before any data is read.
# - Declared sizes are checked before a dataset is read. RoboNet trajectories are ~30 frames of 5 values
#   with a few hundred KB of video, so these bounds leave real files a wide margin while a small file
#   cannot declare gigabytes.
# - States, actions and the bounds of an imputed gripper must be real numbers within +-MAX_ABS_VALUE
#   (RoboNet's units are metres, radians and gripper positions), which also makes them finite in float32,
#   the dtype they are stored in.
MAX_FRAMES = 10_000  # states or actions in one file
MAX_VECTOR_DIM = 256  # values in one state or action
MAX_ABS_VALUE = 1e6
MAX_IMAGE_BYTES = 1 << 30  # encoded image data read from one camera: the mp4 dataset, or all jpg frames
MAX_LINKS = 100_000  # HDF5 links in one file (a jpg trajectory has one per frame and camera)


class ConversionError(ValueError):
    """Bad converter input; the message says what to fix. Nothing has been written."""


class NothingConvertedError(RuntimeError):
    """No file was converted, or ``strict`` met a file it had to skip. Nothing has been written."""


class RoboNetFileError(ValueError):
    """One file cannot be converted (unreadable, missing groups, mismatched dimensions)."""


class FilteredOutError(Exception):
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
        h, w = self.image_size  # every frame of a file is resized and held in memory at this size
        if problem := image_size_problem(h, w):
            raise ConversionError(problem)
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
    return obj.attrs.get(key, default)


def _show(x: float) -> str:
    """A number for a reason: 1e6, 1e300, 12.5."""
    mantissa, e, exponent = f"{x:.4g}".partition("e")
    return f"{mantissa}e{int(exponent)}" if e else mantissa


def _gib(nbytes: int) -> str:
    return f"{nbytes / 2**30:,.1f}".rstrip("0").rstrip(".") + " GiB"


def _refuse_outside_data(f) -> None:
    """Refuse a file any of whose objects would be read from elsewhere; looks at links only, reads no data.

    Every link is visited without following soft or external links. External links and links of
    user-defined types are refused, and so are datasets with external raw storage and virtual datasets.
    Soft links are kept: they can only name a path in this file, and every object there is checked.
    The low-level calls are used on purpose: h5py's ``in`` and ``get`` would open an external link's file.
    """
    import h5py
    from h5py import h5l

    seen = 0

    def problem(raw: bytes) -> str | None:
        nonlocal seen
        seen += 1
        if seen > MAX_LINKS:
            return f"more than {MAX_LINKS} HDF5 links: not a RoboNet trajectory"
        name = raw.decode("utf-8", "replace")
        kind = f.id.links.get_info(raw).type
        if kind == h5l.TYPE_SOFT:
            return None
        if kind == h5l.TYPE_EXTERNAL:
            target_file, target = (_text(v) for v in f.id.links.get_val(raw))
            return f"{name} is an external link (to {target} in {target_file}): the data must be in the file itself"
        if kind != h5l.TYPE_HARD:
            return f"{name} is a user-defined HDF5 link: the data must be in the file itself"
        obj = f[raw]
        if isinstance(obj, h5py.Dataset):
            if obj.is_virtual:
                return (
                    f"{name} is a virtual dataset (its data is read from other files): "
                    "the data must be in the file itself"
                )
            if obj.external:
                files = ", ".join(_text(entry[0]) for entry in obj.external)
                return f"{name} keeps its data in external file(s) ({files}): the data must be in the file itself"
        return None

    def visit(raw: bytes):  # an exception raised inside h5py's visit callback is not passed on cleanly
        try:
            return problem(raw)
        except Exception as e:  # noqa: BLE001 - reported after the walk, as for any damaged file
            return e

    found = f.id.links.visit(visit)  # stops at the first non-None answer
    if isinstance(found, Exception):
        raise found
    if found is not None:
        raise RoboNetFileError(found)


def _real_dtype(name: str, dtype) -> None:
    """Refuse a complex or non-numeric dtype (checked on a dataset's dtype before its data is read)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "c":
        raise RoboNetFileError(f"{name} is complex-valued ({dtype}): states, actions and bounds must be real numbers")
    if dtype.kind not in "biuf":
        raise RoboNetFileError(f"{name} is not numeric (dtype {dtype})")


def _numbers(name: str, value) -> np.ndarray:
    """``value`` as float64 after checking it is real, finite and within +-MAX_ABS_VALUE (so finite in float32)."""
    value = np.asarray(value)
    _real_dtype(name, value.dtype)
    value = value.astype(np.float64)  # exact for float32 and float64 sources
    if not np.isfinite(value).all():
        raise RoboNetFileError(f"{name} contains NaN or infinite values")
    peak = float(np.abs(value).max()) if value.size else 0.0
    if peak > MAX_ABS_VALUE:
        raise RoboNetFileError(
            f"{name} holds values beyond ±{_show(MAX_ABS_VALUE)} (max {_show(peak)}): not physical units"
        )
    return value


def _dataset(f, path: str):
    """The dataset at ``path`` (an h5py Dataset, not a group)."""
    import h5py

    obj = f[path]
    if not isinstance(obj, h5py.Dataset):
        raise RoboNetFileError(f"{path} is a {type(obj).__name__.lower()}, expected a dataset")
    return obj


def _declared_bytes(ds, path: str, limit: int, what: str) -> int:
    """``ds``'s declared size in bytes, refused above ``limit`` before anything is read."""
    if ds.shape is None:
        raise RoboNetFileError(f"{path} holds no data (empty dataspace)")
    nbytes = int(np.prod(ds.shape, dtype=object)) * ds.dtype.itemsize
    if nbytes > limit:
        raise RoboNetFileError(
            f"{path} declares shape {tuple(ds.shape)} of {ds.dtype} ({_gib(nbytes)}), over the {_gib(limit)} "
            f"limit for {what}"
        )
    return nbytes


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
    if value is not None:
        return _numbers(f"metadata attr {key}", value)
    if key in f["env"]:
        path = f"env/{key}"
        ds = _dataset(f, path)
        _declared_bytes(ds, path, MAX_FRAMES * MAX_VECTOR_DIM * 8, "a bounds array")
        _real_dtype(path, ds.dtype)
        return _numbers(path, ds[0] if ds.ndim else ds[()])
    raise RoboNetFileError(f"autograsp actions need metadata attr {key!r}, which is missing")


def _camera_group(env, camera: int):
    n_cams = _attr(env, "n_cams")
    if n_cams is None:
        n_cams = sum(1 for k in env if re.fullmatch(r"cam\d+_video", k))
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


def _decode_mp4(data: bytes, n: int, size: tuple[int, int]) -> tuple[list[np.ndarray], list[int]]:
    """The first ``n`` frames, each resized to ``size`` as it is decoded, and the source frame shape."""
    import av

    frames = []
    source_shape: list[int] = []
    if n <= 0:
        return frames, source_shape
    level = av.logging.get_level()
    av.logging.set_level(av.logging.ERROR)  # FFmpeg's complaint goes into the exception, not onto stderr
    try:
        with av.logging.Capture(), av.open(io.BytesIO(data), mode="r") as container:
            for frame in container.decode(video=0):
                img = frame.to_ndarray(format="rgb24")
                source_shape = source_shape or [int(v) for v in img.shape]
                frames.append(_resize(img, size))  # only small frames are kept, however large the source
                if len(frames) == n:
                    break
    except Exception as e:  # PyAV raises several FFmpeg error types for damaged streams
        raise RoboNetFileError(f"mp4 video cannot be decoded ({type(e).__name__}: {e})") from None
    finally:
        av.logging.set_level(level)
    return frames, source_shape


def _decode_jpg(cam, t: int) -> np.ndarray:
    import cv2

    key = f"frame{t}"
    if key not in cam:
        raise RoboNetFileError(f"missing jpg frame {cam.name}/{key}")
    buf = np.asarray(_dataset(cam, key)[()], dtype=np.uint8).reshape(-1)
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
        frames_ds = _dataset(cam, "frames")
        _declared_bytes(frames_ds, frames_ds.name.lstrip("/"), MAX_IMAGE_BYTES, "the encoded video of one camera")
        fmt = _image_format(frames_ds)
        declared = _attr(frames_ds, "T")
        want = n_states if declared is None else min(n_states, int(declared))
        frames, source_shape = _decode_mp4(np.asarray(frames_ds[()], dtype=np.uint8).tobytes(), want, spec.image_size)
        if len(frames) < want:
            raise RoboNetFileError(f"mp4 video has {len(frames)} frames, expected {want} (truncated?)")
    else:
        count = sum(1 for k in cam if re.fullmatch(r"frame\d+", k))
        if count == 0:
            raise RoboNetFileError(f"no jpg frames in {cam.name} (cam_encoding is jpg)")
        fmt = _image_format(cam.get("frame0", cam))
        total = 0
        frames, source_shape = [], []
        for t in range(min(n_states, count)):
            key = f"frame{t}"
            if key in cam:  # a missing frame is reported by _decode_jpg
                path = f"{cam.name.lstrip('/')}/{key}"
                total += _declared_bytes(_dataset(cam, key), path, MAX_IMAGE_BYTES, "one jpg frame")
                if total > MAX_IMAGE_BYTES:
                    raise RoboNetFileError(
                        f"the jpg frames of {cam.name.lstrip('/')} exceed {_gib(MAX_IMAGE_BYTES)} in all"
                    )
            img = _decode_jpg(cam, t)
            source_shape = source_shape or [int(v) for v in img.shape]
            frames.append(_resize(img, spec.image_size))
    if not frames:
        raise RoboNetFileError(f"no frames to convert in {cam.name} ({n_states} states)")
    images = np.stack(frames)  # decoders give (H, W, 3) uint8, already resized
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
    ds = _dataset(f, path)
    shape = ds.shape
    if shape is None or len(shape) != 2:
        raise RoboNetFileError(f"{path} has shape {shape}, expected (T, dim)")
    if shape[0] > MAX_FRAMES:  # checked before anything is read
        raise RoboNetFileError(
            f"{path} declares shape {tuple(shape)}: more than {MAX_FRAMES} frames, not a RoboNet trajectory"
        )
    if shape[1] > MAX_VECTOR_DIM:
        raise RoboNetFileError(
            f"{path} declares shape {tuple(shape)}: more than {MAX_VECTOR_DIM} values per frame, "
            "not a RoboNet trajectory"
        )
    _real_dtype(path, ds.dtype)  # refused before anything is read
    return _numbers(path, ds[()])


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
    :class:`FilteredOutError` when ``spec.robots`` does not keep its robot.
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
            _refuse_outside_data(f)  # before anything, metadata included, is read
            robot = file_robot(f)
            if spec.robots and robot.lower() not in {r.lower() for r in spec.robots}:
                raise FilteredOutError(robot)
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
    except (RoboNetFileError, FilteredOutError):
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError, MemoryError) as e:  # damaged data inside
        raise RoboNetFileError(f"cannot read the file ({type(e).__name__}: {e})") from None
    info.update(
        camera=spec.camera,
        source_states=int(len(states)),
        source_action_dim=int(actions.shape[1] - imputed),
        imputed_gripper=bool(imputed),
    )
    states, actions = states[: n - 1].astype(np.float32), actions.astype(np.float32)
    for key, value in (("env/state", states), ("policy/actions", actions)):  # as stored: float32
        if not np.isfinite(value).all():
            raise RoboNetFileError(f"{key} is not finite in float32")
    return Trajectory(path.name, robot, images[: n - 1], states, actions, info)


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


def prepare(src: str | Path, root: str | Path, repo_id: str, spec: ConvertSpec, overwrite: bool = False) -> list[Path]:
    """Check every input and the on-disk state before anything is written; return the files to read."""
    spec.validate()
    if "/" not in repo_id:
        raise ConversionError(f"repo_id must look like 'user/name', got {repo_id!r}")
    files = find_files(src)
    lay = layout(root)
    root = lay.root
    try:
        check_owned(lay.building, "a dataset being built")
        check_owned(lay.old, "the previous dataset during a swap")
        recover(lay)  # a previous run died while swapping the new dataset in
    except FolderError as e:
        raise ConversionError(str(e)) from None
    if root.exists() and not root.is_dir():
        raise ConversionError(f"--root {root} is a file, not a folder; choose a folder path")
    if is_dataset(root):
        if not overwrite:
            raise ConversionError(
                f"a dataset already exists at {root}; pass --overwrite=true to replace it or choose another --root"
            )
    elif own_entries(root):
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
    :class:`ConversionError` for bad input and :class:`NothingConvertedError` when no file was converted
    (or, with ``strict``, when any file had to be skipped); in both cases nothing is written.
    """
    files = prepare(src, root, repo_id, spec, overwrite)
    lay = layout(root)
    root = lay.root

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_advcurio.data.lerobot_io import quiet_writers, video_backend

    quiet_writers()
    building = start_build(lay)  # a build folder of ours left by a killed run goes first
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
            except FilteredOutError as e:
                filtered[e.robot] = filtered.get(e.robot, 0) + 1
                continue
            if strict and skipped:
                continue  # keep checking the rest so that every problem is reported, but write nothing more
            if ds is None:
                ds = LeRobotDataset.create(
                    repo_id,
                    fps=spec.fps,
                    features=dataset_features(
                        spec.image_size, spec.video, spec.target_sdim, spec.target_adim, interaction=False
                    ),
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
            lerobot_io.save_episode(ds)
            sources.append(
                {
                    "episode_index": len(sources),
                    "file": traj.name,
                    "robot": traj.robot,
                    "frames": len(traj),
                    **traj.info,
                }
            )
            frames += len(traj)
            bar.set_postfix(converted=len(sources), skipped=len(skipped), refresh=False)
        counts = (
            f"{len(files)} file(s): {len(sources)} converted, {len(skipped)} skipped, {sum(filtered.values())} filtered"
        )
        if strict and skipped:
            raise NothingConvertedError(
                f"--strict and {len(skipped)} file(s) could not be converted (first: {skipped[0]['file']}: "
                f"{skipped[0]['reason']}); nothing was written. {counts}"
            )
        if not sources:
            why = ""
            if filtered and spec.robots:
                why = (
                    f"; no file is from robot {'/'.join(spec.robots)} (found: "
                    f"{', '.join(f'{r} x{c}' for r, c in sorted(filtered.items()))})"
                )
            raise NothingConvertedError(f"nothing was converted from {src}{why}. {counts}")
        lerobot_io.finalize(ds)
    except BaseException:
        if ds is not None:
            with contextlib.suppress(Exception):
                lerobot_io.finalize(ds)  # close the writers before the folder goes
        discard_build(lay)
        raise
    finally:
        bar.close()

    robots = sorted({s["robot"] for s in sources})
    robot_type = robots[0] if len(robots) == 1 else MIXED_ROBOTS
    info_path = building / "meta" / "info.json"
    try:
        info = json.loads(info_path.read_text())
        if info.get("robot_type") != robot_type:
            info["robot_type"] = robot_type
            info_path.write_text(json.dumps(info, indent=4))
        (building / SOURCES_FILE).write_text(json.dumps(sources, indent=1))
    except BaseException:
        discard_build(lay)
        raise

    swap_into_place(lay)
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
