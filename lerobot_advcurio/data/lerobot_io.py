"""Small helpers around LeRobot dataset I/O: a quiet video-backend probe and quieter encoders."""

from __future__ import annotations

import contextlib
import functools
import io
import logging
import os
import warnings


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
    """Silence the per-episode chatter of the AV1 encoder and of ``datasets`` progress bars."""
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1: errors only
    import datasets

    datasets.disable_progress_bars()
