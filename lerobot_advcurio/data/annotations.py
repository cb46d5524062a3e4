"""Per-frame held-out annotations of a collected dataset: which pixels show an object, and whether a
finger touches one.

They exist to score a video predictor where it matters (object pixels, contact windows), never to
be read by a policy, so they are **not** LeRobot features: LeRobot turns every ``observation.*``
key into a policy state input and every ``image``/``video`` feature into a visual one
(``lerobot.utils.feature_utils.dataset_to_policy_features``), and a per-pixel bool feature would
also go through the parquet files and the dataset statistics. They live in one side file inside
the dataset folder, next to LeRobot's metadata: :data:`ANNOTATIONS_FILE` =
``meta/advcurio_annotations.npz``, an uncompressed ``numpy.savez`` archive with

* ``index`` int64 (N,): the global frame index (LeRobot's ``index`` column) of each row, increasing;
* ``episode_index``, ``frame_index`` int64 (N,): the same frames by episode and step, for checks;
* ``object_mask`` uint8 (N, ceil(H*W / 8)): the bool (H, W) object mask of each frame
  (``BinArmEnv.object_mask``: MuJoCo's segmentation rendering of the same camera and state as
  the frame's image), flattened row-major and packed with ``numpy.packbits``;
* ``mask_shape`` int64 (2,): ``(H, W)``;
* ``contact`` bool (N,): a finger pad touches an object in that frame (``BinArmEnv.finger_contact``).

Frame ``t`` of an episode is annotated in the state its image shows (before action ``t``), like
every other column of that frame. ``advcurio-collect --heldout_annotations=true`` stages each
episode's annotations with its frames (so a resumed collection has them) and writes the file once,
atomically, when the dataset is built; extending a dataset appends the new frames' rows.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ANNOTATIONS_FILE = "meta/advcurio_annotations.npz"
_KEYS = ("index", "episode_index", "frame_index", "object_mask", "mask_shape", "contact")


class AnnotationError(ValueError):
    """An annotations file that does not fit its dataset; the message names it."""


def pack_masks(masks: np.ndarray) -> np.ndarray:
    """bool (N, H, W) -> uint8 (N, ceil(H*W / 8))."""
    masks = np.asarray(masks, dtype=bool)
    return np.packbits(masks.reshape(len(masks), -1), axis=1)


def unpack_masks(packed: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """uint8 (N, ceil(H*W / 8)) -> bool (N, H, W)."""
    h, w = (int(v) for v in shape)
    return np.unpackbits(packed, axis=1, count=h * w).astype(bool).reshape(len(packed), h, w)


@dataclass(frozen=True)
class Annotations:
    """The annotations of a dataset's frames, addressed by global frame index."""

    index: np.ndarray  # int64 (N,), increasing
    episode_index: np.ndarray
    frame_index: np.ndarray
    packed_masks: np.ndarray  # uint8 (N, ceil(H*W / 8))
    mask_shape: tuple[int, int]
    contact: np.ndarray  # bool (N,)

    def __len__(self) -> int:
        return len(self.index)

    def rows(self, frames) -> np.ndarray:
        """Rows of the global frame indices ``frames``; KeyError for a frame without annotations."""
        frames = np.asarray(frames, dtype=np.int64)
        rows = np.searchsorted(self.index, frames)
        ok = (rows < len(self.index)) & (self.index[np.minimum(rows, len(self.index) - 1)] == frames)
        if not ok.all():
            raise KeyError(f"no annotations for frames {frames[~ok][:5].tolist()}")
        return rows

    def masks(self, frames) -> np.ndarray:
        """bool (len(frames), H, W): the object masks of global frame indices ``frames``."""
        return unpack_masks(self.packed_masks[self.rows(frames)], self.mask_shape)

    def contacts(self, frames) -> np.ndarray:
        return self.contact[self.rows(frames)]


def episode_arrays(masks: list[np.ndarray], contacts: list[bool]) -> dict[str, np.ndarray]:
    """What one episode stages next to its frames (keys ``object_mask``, ``contact``)."""
    return {"object_mask": pack_masks(np.stack(masks)), "contact": np.asarray(contacts, dtype=bool)}


def write(path: str | Path, ann: Annotations) -> None:
    """Write ``ann`` to ``path`` whole or not at all (a ``.tmp`` file, fsync, rename). The same
    annotations give the same bytes (``numpy.savez`` dates every entry 1980-01-01)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez(
                f,
                index=ann.index,
                episode_index=ann.episode_index,
                frame_index=ann.frame_index,
                object_mask=ann.packed_masks,
                mask_shape=np.asarray(ann.mask_shape, dtype=np.int64),
                contact=ann.contact,
            )
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


def concat(parts: list[Annotations]) -> Annotations:
    if not parts:
        raise ValueError("nothing to concatenate")
    shapes = {p.mask_shape for p in parts}
    if len(shapes) != 1:
        raise AnnotationError(f"annotations of different mask shapes {sorted(shapes)}")
    return Annotations(
        index=np.concatenate([p.index for p in parts]).astype(np.int64),
        episode_index=np.concatenate([p.episode_index for p in parts]).astype(np.int64),
        frame_index=np.concatenate([p.frame_index for p in parts]).astype(np.int64),
        packed_masks=np.concatenate([p.packed_masks for p in parts]),
        mask_shape=parts[0].mask_shape,
        contact=np.concatenate([p.contact for p in parts]).astype(bool),
    )


def load(root: str | Path) -> Annotations | None:
    """The annotations of the dataset at ``root``, or None if it has none."""
    path = Path(root) / ANNOTATIONS_FILE
    if not path.is_file():
        return None
    try:
        with np.load(path) as f:
            missing = set(_KEYS) - set(f.files)
            if missing:
                raise AnnotationError(f"{path} lacks {sorted(missing)}; collect the dataset again")
            arrays = {k: f[k] for k in _KEYS}
    except (OSError, ValueError) as e:
        if isinstance(e, AnnotationError):
            raise
        raise AnnotationError(f"{path} is not a readable annotations file ({e}); collect the dataset again") from None
    h, w = (int(v) for v in arrays["mask_shape"])
    n = len(arrays["index"])
    if (
        arrays["object_mask"].shape != (n, (h * w + 7) // 8)
        or len(arrays["contact"]) != n
        or np.any(np.diff(arrays["index"]) <= 0)
    ):
        raise AnnotationError(f"{path} is inconsistent (row counts or frame order); collect the dataset again")
    return Annotations(
        arrays["index"].astype(np.int64),
        arrays["episode_index"].astype(np.int64),
        arrays["frame_index"].astype(np.int64),
        arrays["object_mask"],
        (h, w),
        arrays["contact"].astype(bool),
    )
