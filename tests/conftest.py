import os

import pytest
import torch

os.environ["HF_HUB_OFFLINE"] = "1"  # always: a test must never reach the hub
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def one_torch_thread():
    """Run the test on one intra-op torch thread (the caller's count is restored after).

    For the training loops of tiny models: the suite runs with ``OMP_WAIT_POLICY=PASSIVE``
    (run.sh; the package's default), so OpenMP threads sleep between parallel regions, and a tiny
    model's training step is hundreds of small ops that each wake the second thread. Measured on
    2 cores (tiny, batch 8, H = 6): 0.48 s per step on one thread, 0.78 s on two.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
