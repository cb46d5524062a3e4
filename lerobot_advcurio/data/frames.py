"""Camera frames decoded once per process, and a dataset that serves LeRobotDataset's samples from them.

A ``LeRobotDataset`` decodes its video (or PNG) frames on every ``__getitem__``: a training
sample of the advcurio policy is a window of C + H frames, so one epoch decodes every frame
C + H times, and every fine-tune or evaluation of the same dataset starts over. Here each
episode's frames are decoded once (with LeRobot's own decoder, at exactly the timestamps
LeRobotDataset would query) and kept as uint8 ``(T, C, H, W)`` tensors in a process-wide cache
keyed by dataset root, camera key and episode: 48 x 64 frames are 9 KB each, so 13 MB per
100 episodes of 14 frames (the tiny preset), 29 MB per 100 of 31 frames. A dataset serves its
samples from these tensors (no copy). A cached episode is decoded again when its video file (or
data file, for PNG frames) changed on disk.

:class:`CachedFramesDataset` wraps a LeRobotDataset (built by LeRobot's own factory, so
episode selection, delta timestamps and statistics are LeRobot's) and returns, for every
index, the same dict as the wrapped dataset: same keys, dtypes, shapes and values, the
delta-timestamp windows and their ``*_is_pad`` masks included (tests pin this). Not supported
(refused): depth cameras and streaming datasets.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import torch

# (resolved root, camera key, episode index) -> (identity of the source, uint8 (T, C, H, W))
_CACHE: dict[tuple[str, str, int], tuple[tuple, torch.Tensor]] = {}
_LOCK = threading.Lock()


def forget(root: str | Path | None = None) -> None:
    """Drop the cached frames of the dataset at ``root`` (all datasets: ``None``)."""
    with _LOCK:
        if root is None:
            _CACHE.clear()
            _WINDOWS.clear()
            return
        key = str(Path(root).resolve())
        for k in [k for k in _CACHE if k[0] == key]:
            del _CACHE[k]
        for k in [k for k in _WINDOWS if k[0] == key]:
            del _WINDOWS[k]


def _file_identity(path: Path) -> tuple:
    st = path.stat()
    return (str(path), st.st_mtime_ns, st.st_size)


class CachedFramesDataset(torch.utils.data.Dataset):
    """The samples of ``dataset`` (a LeRobotDataset), its camera frames served from the cache.

    Exposes what lerobot-train and the evaluation read from a dataset: ``meta``, ``episodes``,
    ``num_frames``, ``num_episodes``, ``fps``, ``features``, ``hf_dataset``,
    ``absolute_to_relative_idx``.
    """

    def __init__(self, dataset):
        meta = dataset.meta
        if meta.depth_keys:
            raise NotImplementedError(f"cached frames do not support depth cameras ({meta.depth_keys})")
        if not hasattr(dataset, "hf_dataset") or not hasattr(dataset, "tolerance_s"):
            raise NotImplementedError(f"cached frames need a map-style LeRobotDataset, got {type(dataset).__name__}")
        from lerobot.datasets.feature_utils import get_delta_indices
        from lerobot.datasets.io_utils import hf_transform_to_torch

        self.dataset = dataset
        self.meta = meta
        self.episodes = dataset.episodes
        self.root = Path(dataset.root).resolve()
        self._uint8 = bool(getattr(dataset, "_return_uint8", False))
        self._backend = getattr(dataset, "_video_backend", None)
        self._tolerance_s = dataset.tolerance_s
        self._transforms = getattr(dataset, "image_transforms", None)
        self._video_keys = list(meta.video_keys)
        self._image_keys = [k for k in meta.image_keys if k not in self._video_keys]
        self._camera_keys = list(meta.camera_keys)
        self._delta = (
            None
            if dataset.delta_timestamps is None
            else {
                k: np.asarray(v, dtype=np.int64)
                for k, v in get_delta_indices(dataset.delta_timestamps, meta.fps).items()
            }
        )

        hf = dataset.hf_dataset
        raw = hf.with_format(None)
        # every non-camera column as LeRobot converts it (hf_transform_to_torch), stacked once
        plain = [c for c in hf.column_names if c not in self._image_keys]
        converted = hf_transform_to_torch(raw.select_columns(plain)[:]) if len(hf) else {c: [] for c in plain}
        self._columns: dict[str, torch.Tensor | list] = {}
        for name in plain:
            values = converted[name]
            self._columns[name] = (
                torch.stack(values) if values and isinstance(values[0], torch.Tensor) else list(values)
            )
        self._order = list(hf.column_names)  # LeRobot's key order: the row's columns as the table has them
        absolute = self._columns["index"].numpy()
        self._n = len(absolute)
        # absolute frame index -> row of this (possibly episode-filtered) table
        self._rel = np.full(int(absolute.max()) + 1 if self._n else 0, -1, dtype=np.int64)
        self._rel[absolute] = np.arange(self._n)
        episodes = meta.episodes
        self._ep_from = np.asarray(episodes["dataset_from_index"], dtype=np.int64)
        self._ep_to = np.asarray(episodes["dataset_to_index"], dtype=np.int64)
        self._tasks = list(meta.tasks.index)

        # camera key -> episode -> uint8 (T, C, H, W), frame t = absolute index dataset_from_index + t
        # (a sample's window never leaves its episode: LeRobot clamps it to the episode's bounds)
        present = np.unique(self._columns["episode_index"].numpy()).tolist() if self._n else []
        self._frames: dict[str, dict[int, torch.Tensor]] = {key: {} for key in self._camera_keys}
        for ep in present:
            lo, hi = int(self._ep_from[ep]), int(self._ep_to[ep])
            ep_rows = self._rel[lo:hi] if hi <= len(self._rel) else np.full(hi - lo, -1)
            if (ep_rows < 0).any():
                raise ValueError(f"{self.root}: episode {ep} is only partly in the loaded table")
            for key in self._camera_keys:
                self._frames[key][ep] = self._episode_frames(key, ep, ep_rows, raw)

    # -- what lerobot-train and the evaluation read ----------------------------------------------
    @property
    def num_frames(self) -> int:
        return self._n

    @property
    def num_episodes(self) -> int:
        return self.dataset.num_episodes

    @property
    def fps(self) -> int:
        return self.meta.fps

    @property
    def features(self) -> dict:
        return self.meta.features

    @property
    def hf_dataset(self):
        return self.dataset.hf_dataset

    @property
    def absolute_to_relative_idx(self) -> dict[int, int] | None:
        return self.dataset.absolute_to_relative_idx

    def __len__(self) -> int:
        return self._n

    # -- frames ---------------------------------------------------------------------------------
    def _episode_frames(self, key: str, ep: int, ep_rows: np.ndarray, raw) -> torch.Tensor:
        """uint8 (T, C, H, W) frames of episode ``ep`` for ``key``, decoded once per process."""
        if key in self._video_keys:
            video = self.root / self.meta.get_video_file_path(ep, key)
            from_ts = float(self.meta.episodes[ep][f"videos/{key}/from_timestamp"])
            timestamps = self._columns["timestamp"][torch.from_numpy(ep_rows)].tolist()
            identity = (_file_identity(video), from_ts, tuple(timestamps), self._backend, self._tolerance_s)
        else:
            data = self.root / self.meta.get_data_file_path(ep)
            identity = (_file_identity(data), tuple(ep_rows.tolist()))
        cache_key = (str(self.root), key, int(ep))
        with _LOCK:
            hit = _CACHE.get(cache_key)
            if hit is not None and hit[0] == identity:
                return hit[1]
        if key in self._video_keys:
            from lerobot.datasets.video_utils import decode_video_frames

            frames = decode_video_frames(
                video, [from_ts + ts for ts in timestamps], self._tolerance_s, self._backend, return_uint8=True
            )
            if frames.dtype != torch.uint8:
                raise NotImplementedError(f"{key}: the decoder returned {frames.dtype} frames, not uint8")
        else:
            images = raw.select(ep_rows.tolist())[key]
            arrays = []
            for img in images:
                if getattr(img, "mode", None) != "RGB":
                    raise NotImplementedError(
                        f"{key}: cached frames support RGB images, got mode {getattr(img, 'mode', type(img).__name__)}"
                    )
                arrays.append(np.asarray(img, dtype=np.uint8))
            frames = torch.from_numpy(np.stack(arrays)).permute(0, 3, 1, 2).contiguous()
        with _LOCK:
            _CACHE[cache_key] = (identity, frames)
        return frames

    def _camera(self, key: str, ep: int, offsets) -> torch.Tensor:
        """Frames ``offsets`` (from the episode's first) of episode ``ep`` for ``key``, as LeRobot returns
        them: uint8 for video when the dataset returns uint8, else float32 in [0, 1] (PNG: always)."""
        frames = self._frames[key][ep][offsets]
        if key in self._video_keys and self._uint8:
            return frames.clone() if isinstance(offsets, int) else frames  # never a view into the cache
        return frames.to(torch.float32).div(255)

    # -- samples --------------------------------------------------------------------------------
    def __getitem__(self, idx: int) -> dict:
        if isinstance(idx, slice):
            return [self[i] for i in range(*idx.indices(len(self)))]
        idx = int(idx)
        if not -self._n <= idx < self._n:
            raise IndexError(f"index {idx} out of range for {self._n} frames")
        idx %= self._n
        ep = int(self._columns["episode_index"][idx])
        absolute = int(self._columns["index"][idx])
        lo, hi = int(self._ep_from[ep]), int(self._ep_to[ep])
        item: dict = {}
        for name in self._order:
            if name in self._image_keys:
                item[name] = self._camera(name, ep, absolute - lo)
            else:
                col = self._columns[name]
                item[name] = col[idx].clone() if isinstance(col, torch.Tensor) else col[idx]
        video: dict[str, torch.Tensor] = {}
        if self._delta is not None:
            pads, windows = {}, {}
            for key, deltas in self._delta.items():
                wanted = absolute + deltas
                pads[f"{key}_is_pad"] = torch.from_numpy((wanted < lo) | (wanted >= hi))
                clamped = np.clip(wanted, lo, hi - 1)
                if key in self._frames:
                    frames = self._camera(key, ep, torch.from_numpy(clamped - lo))
                    if key in self._video_keys:
                        video[key] = frames.squeeze(0)
                    else:
                        windows[key] = frames
                else:
                    windows[key] = self._columns[key][torch.from_numpy(self._rel[clamped])]
            item = {**item, **pads, **windows}
        for key in self._video_keys:
            if key not in video:  # no window asked for: the current frame
                video[key] = self._camera(key, ep, absolute - lo)
        if video:
            item = {**video, **item}
        if self._transforms is not None:
            for key in self._camera_keys:
                item[key] = self._transforms(item[key])
        item["task"] = self._tasks[int(item["task_index"])]
        return item


def cached_frames_dataset(dataset) -> CachedFramesDataset:
    """``dataset`` (a LeRobotDataset) with its frames decoded once per process (see the module docstring)."""
    return dataset if isinstance(dataset, CachedFramesDataset) else CachedFramesDataset(dataset)


# (root, repo_id, delta indices, stride) -> (the dataset files' identity, (dataset, windows)): an
# evaluation of a dataset evaluated before in this process skips building it (~1 s on a small
# set, more than the tiny preset's rollouts); a changed file builds it again.
_WINDOWS: dict[tuple, tuple[tuple, tuple]] = {}
_WINDOWS_KEPT = 8


def _files_identity(root: Path) -> tuple:
    return tuple(
        sorted(
            (str(p.relative_to(root)), st.st_mtime_ns, st.st_size)
            for p in root.rglob("*")
            if p.is_file()
            for st in (p.stat(),)
        )
    )


def dataset_windows(cfg, repo_id: str, root: str | Path, stride: int = 1):
    """The dataset at ``root`` with the policy's delta timestamps (a :class:`CachedFramesDataset`)
    and the indices of its complete context + horizon windows, every ``stride``-th.

    The samples are LeRobotDataset's, the frames decoded once per process, and the dataset itself
    built once per process while its files stay as they are: every evaluation (and every online
    refit's pretraining batch) of the same dataset reuses them."""
    root = Path(root).resolve()
    key = (
        str(root),
        repo_id,
        tuple(cfg.observation_delta_indices or ()),
        tuple(cfg.action_delta_indices or ()),
        tuple(getattr(cfg, "reward_delta_indices", None) or ()),
        cfg.context_frames,
        cfg.horizon,
        stride,
    )
    identity = _files_identity(root) if root.is_dir() else ()
    cached = _WINDOWS.get(key)
    if cached is not None and cached[0] == identity:
        return cached[1]
    built = _build_windows(cfg, repo_id, root, stride)
    _WINDOWS.pop(key, None)
    _WINDOWS[key] = (identity, built)
    while len(_WINDOWS) > _WINDOWS_KEPT:
        _WINDOWS.pop(next(iter(_WINDOWS)))
    return built


def _build_windows(cfg, repo_id: str, root: Path, stride: int):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_advcurio.data.lerobot_io import video_backend

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    ds = cached_frames_dataset(
        LeRobotDataset(
            repo_id, root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta), video_backend=video_backend()
        )
    )
    c, h = cfg.context_frames, cfg.horizon
    frame_idx = ds.hf_dataset.with_format("numpy")["frame_index"]
    episode_idx = ds.hf_dataset.with_format("numpy")["episode_index"]
    lengths = {
        int(e): int(n) for e, n in zip(*torch.unique(torch.as_tensor(episode_idx), return_counts=True), strict=True)
    }
    windows = [
        i
        for i in range(0, len(ds), stride)
        if frame_idx[i] >= c - 1 and frame_idx[i] + h < lengths[int(episode_idx[i])]
    ]
    if not windows:
        raise ValueError(
            f"no complete {c}+{h}-frame window in {root}: episodes are too short (a window needs "
            f"{c + h} frames; collect with --episode_length >= {c + h})"
        )
    return ds, windows


__all__ = ["CachedFramesDataset", "cached_frames_dataset", "dataset_windows", "forget"]
