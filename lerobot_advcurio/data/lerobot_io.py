"""Small helpers around LeRobot dataset I/O: the default dataset folder, a quiet video-backend probe,
quieter encoders, and episode writes that leave this thread's scheduling policy as they found it."""

from __future__ import annotations

import contextlib
import functools
import io
import logging
import os
import warnings
from pathlib import Path

from lerobot_advcurio.threads import policy_kept

DATASETS_DIR = Path("outputs/datasets")


def default_root(repo_id: str) -> Path:
    """Where a dataset goes when no root is given: ``outputs/datasets/<name>``, ``<name>`` being the
    repo id after its slash (``local/advcurio_a_random`` -> ``outputs/datasets/advcurio_a_random``),
    the scheme of the recipes and of every example."""
    return DATASETS_DIR / repo_id.rsplit("/", 1)[-1]


@functools.cache
def video_backend() -> str:
    """``torchcodec`` when it loads (it needs system FFmpeg libraries), else ``pyav``.

    LeRobot's own probe logs a long traceback when torchcodec is installed but cannot load;
    passing the result of this probe as ``video_backend`` avoids that noise.
    """
    try:
        with contextlib.redirect_stderr(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            logging.disable(logging.WARNING)
            import torchcodec  # noqa: F401
        return "torchcodec"
    except (ImportError, OSError, RuntimeError):
        return "pyav"
    finally:
        logging.disable(logging.NOTSET)


def quiet_writers() -> None:
    """Silence the per-episode chatter of the video encoders and of ``datasets`` progress bars.

    LeRobot's encoders hand FFmpeg's log back to FFmpeg's own terminal callback after each video
    (``av.logging.restore_default_callback``), which prints at FFmpeg's global level, INFO by
    default: one "moving the moov atom" line per video written. FFmpeg's global level is set to
    WARNING here, so warnings and errors still print.
    """
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1: errors only
    import av
    import datasets

    av.logging.set_libav_level(av.logging.WARNING)

    datasets.disable_progress_bars()


def save_episode(ds) -> None:
    """``ds.save_episode()``, this thread's scheduling policy kept (:func:`threads.policy_kept`: the
    video encode would leave it at SCHED_FIFO 99 when run as root)."""
    with policy_kept():
        ds.save_episode()


def finalize(ds) -> None:
    """``ds.finalize()`` (which may encode the last videos), this thread's scheduling policy kept;
    then the frame folders LeRobot's image writer left empty once the videos were encoded go (an
    empty ``images/`` tree, which QA tools report)."""
    with policy_kept():
        ds.finalize()
    images = Path(ds.root) / "images"
    if images.is_dir():
        for folder in sorted((p for p in images.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
            if not any(folder.iterdir()):
                folder.rmdir()
        if not any(images.iterdir()):
            images.rmdir()


class PushError(RuntimeError):
    """Uploading a finished local dataset to the hub failed; the local dataset is complete."""


def push_dataset(repo_id: str, root, retry_hint: str, private: bool | None = None, **card) -> None:
    """``LeRobotDataset.push_to_hub`` with a one-line error (offline, no token, no permission, ...).
    ``card``: the card's tags, license and template fields (``data.card.card_arguments``)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        LeRobotDataset(repo_id, root=root, video_backend=video_backend()).push_to_hub(private=private, **card)
    except Exception as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise PushError(
            f"push to the hub failed ({type(e).__name__}: {reason}); nothing was uploaded. The local "
            f"dataset at {root} is complete: {retry_hint}"
        ) from None
