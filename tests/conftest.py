import os

os.environ["HF_HUB_OFFLINE"] = "1"  # always: a test must never reach the hub
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402


def _scheduling() -> tuple[int, int] | None:
    try:
        return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    except (AttributeError, OSError):
        return None


@pytest.fixture(autouse=True)
def _scheduling_policy_unchanged():
    """Every test leaves the test process's scheduling policy as it found it.

    A video encode as root (libsvtav1) turns the encoding thread into SCHED_FIFO 99; a test process
    left at that policy keeps both cores from its own children and starves them for minutes (two
    signal tests took 60-317 s instead of 15 s and one failed). The policy is put back, so later
    tests run as they would alone, and the test that changed it fails."""
    before = _scheduling()
    yield
    after = _scheduling()
    if before is not None and after != before:
        os.sched_setscheduler(0, before[0], os.sched_param(before[1]))
        pytest.fail(f"the test left this process at scheduling policy {after} (was {before})", pytrace=False)
