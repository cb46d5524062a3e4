"""How many CPU threads this process's torch uses: chosen once, from the cores that are free.

Why: on a machine with few cores, two torch processes that each run two OpenMP threads per
operation stall each other. A training step is hundreds of small parallel regions, each ending in
a barrier that needs both of a process's threads; with four such threads on two cores every
barrier waits for a descheduled sibling. Measured on 2 cores (``tiny`` lerobot-train, 60 steps):
25.6 s alone, 118 s each when two ran side by side with the default two threads, 25-27 s each with
one thread each. A stalled step also delays SIGINT (Python handles it between operations).

What this module does, once per process (:func:`claim`, idempotent; the policy and every
advcurio CLI call it before any work):

- if ``OMP_NUM_THREADS`` was set by the user, torch's count is kept as it is;
- otherwise the process takes, without waiting, as many of this machine's per-core lease files
  (``flock``, released by the kernel when the process ends, however it ends) as are free, and
  no more than the cores not already kept busy by other processes (``/proc/stat`` over a short
  window), at least one; a process that leased every core looks once more (a process started at
  the same moment may have found no lease left and run one thread) and gives back what is now
  busy; ``torch.set_num_threads`` is called with that count and never again.

So a job alone on the machine uses every core, and jobs started beside it (together or later) use
what is left, one thread at the least; the thread count never changes in the middle of a run.

Planning scores its candidates in worker threads (``planning.cem``), one per claimed core; each
worker sets *its own* OpenMP thread count to one when it starts (:func:`single_thread_worker`),
which leaves torch's process-wide count alone.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import logging
import os
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

_BUSY_WINDOW_S = 0.25  # how long the other processes' CPU use is sampled for


@dataclass(frozen=True)
class Claim:
    """What :func:`claim` decided for this process."""

    threads: int  # torch's intra-op threads (fixed for the life of the process)
    cores: int  # the cores this process may run on
    leased: int  # lease files taken (0 when the user's OMP_NUM_THREADS decided)
    busy: float  # cores other processes kept busy when it decided
    reason: str  # one line for logs and benchmarks

    def as_dict(self) -> dict:
        return dict(self.__dict__)


_LOCK = threading.Lock()
_CLAIM: tuple[int, Claim] | None = None  # (pid, claim): a forked child decides afresh
_LEASE_FDS: list[int] = []


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def lease_dir() -> Path:
    """Where the per-core lease files live (one folder per user, shared by every advcurio process)."""
    base = os.environ.get("ADVCURIO_LEASE_DIR") or os.path.join(tempfile.gettempdir(), f"advcurio-cores-{os.getuid()}")
    return Path(base)


def _cpu_times() -> tuple[float, float] | None:
    """(busy, total) jiffies of all cores, or None where /proc/stat is missing."""
    try:
        with open("/proc/stat") as f:
            fields = [float(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)  # idle + iowait
    return sum(fields[:8]) - idle, sum(fields[:8])


def busy_cores(window_s: float = _BUSY_WINDOW_S) -> float:
    """Cores kept busy by the whole machine (other processes: this one sleeps) over ``window_s``."""
    a = _cpu_times()
    time.sleep(window_s)
    b = _cpu_times()
    if a is None or b is None or b[1] <= a[1]:
        return 0.0
    n = os.cpu_count() or 1
    return n * (b[0] - a[0]) / (b[1] - a[1])


def _take_leases(cores: int, want: int) -> list[int]:
    """Non-blocking exclusive locks on up to ``want`` of the ``cores`` lease files; their fds."""
    folder = lease_dir()
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return []
    fds = []
    for i in range(cores):
        if len(fds) >= want:
            break
        try:
            fd = os.open(folder / f"core{i}", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        fds.append(fd)
    return fds


def drop_inherited_realtime() -> bool:
    """Run this thread at the normal policy where it inherited a real-time one; whether it did.

    A libsvtav1 video encode as root (LeRobotDataset's encoder) leaves the encoding thread at
    SCHED_FIFO 99, and every process started from it after that inherits it: CPU-bound FIFO
    processes of one priority are never preempted by each other, so two on 2 cores starve every
    other thread (a sibling OpenMP thread, a parent waiting to send a signal) for minutes."""
    try:
        if os.sched_getscheduler(0) not in (os.SCHED_FIFO, os.SCHED_RR):
            return False
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True
    except (AttributeError, OSError):  # no such call here, or not allowed: keep what there is
        return False


def _policy() -> tuple[int, int] | None:
    """This thread's (scheduling policy, real-time priority), or None where they cannot be read."""
    try:
        return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    except (AttributeError, OSError):
        return None


@contextlib.contextmanager
def policy_kept():
    """Run the block, then give this thread back the scheduling policy it had, where the block changed it.

    Wrap every in-process video encode (``save_episode``, ``finalize``): libsvtav1 as root turns the
    encoding thread into SCHED_FIFO 99, and that process would then keep both cores from every
    other thread of the machine while it computes. A policy the thread had before (a user's own
    real-time choice) is what comes back; nothing else is touched."""
    before = _policy()
    try:
        yield
    finally:
        if before is not None and _policy() != before:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, before[0], os.sched_param(before[1]))


def claim() -> Claim:
    """Fix this process's torch thread count (once; later calls return the first decision)."""
    global _CLAIM
    with _LOCK:
        if _CLAIM is not None and _CLAIM[0] == os.getpid():
            return _CLAIM[1]
        if drop_inherited_realtime():
            logging.getLogger("lerobot_advcurio.threads").warning(
                "advcurio: this process inherited a real-time scheduling policy; it runs at the normal one "
                "(CPU-bound real-time jobs on shared cores starve every other thread)"
            )
        import torch

        cores = usable_cores()
        if os.environ.get("OMP_NUM_THREADS"):
            c = Claim(torch.get_num_threads(), cores, 0, 0.0, "OMP_NUM_THREADS is set: torch's count is kept")
        else:
            _LEASE_FDS.clear()  # a forked child's copies are its parent's leases, not its own
            busy = busy_cores() if cores > 1 else 0.0
            free = max(1, min(cores, int(cores - busy + 0.5)))
            fds = _take_leases(cores, free)
            if len(fds) == cores > 1:
                # every core leased: a process started at the same moment may have sampled the
                # machine idle too and gone on with one thread (no lease left); look once more,
                # and leave it its core (2 + 1 threads on 2 cores was 4 pairs in 10)
                busy = busy_cores()
                keep = max(1, min(cores, int(cores - busy + 0.5)))
                for fd in fds[keep:]:
                    os.close(fd)
                fds = fds[:keep]
            _LEASE_FDS.extend(fds)
            threads = max(1, min(free, len(fds)))
            if threads != torch.get_num_threads():
                torch.set_num_threads(threads)
            if len(fds) == 0:
                why = f"all {cores} core leases are held by other advcurio processes"
            elif threads < cores:
                why = f"{cores - threads} of {cores} cores in use by other processes"
            else:
                why = f"all {cores} cores free"
            c = Claim(threads, cores, len(fds), round(busy, 2), f"{threads} torch thread(s): {why}")
            if threads < cores:
                # looked up now: a logging config applied after import may have disabled older loggers
                logging.getLogger("lerobot_advcurio.threads").info("advcurio: %s", c.reason)
        _CLAIM = (os.getpid(), c)
        return c


class ThreadsUnavailableError(RuntimeError):
    """This process cannot run with the torch thread count a run fixed (one line, with the fix)."""


def require(threads: int) -> Claim:
    """Make this process run with exactly ``threads`` torch threads (a results run fixes the count:
    it changes a trained model's bits), or raise :class:`ThreadsUnavailableError` without changing anything.

    More than ``threads`` claimed: torch is set to ``threads`` and the surplus leases go back. Fewer:
    the run must not go on with them (its model would differ), so it stops with what to do.
    """
    import torch

    c = claim()
    if os.environ.get("OMP_NUM_THREADS") and torch.get_num_threads() != threads:
        raise ThreadsUnavailableError(
            f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} gives {torch.get_num_threads()} torch thread(s) but this "
            f"run fixes {threads}: unset OMP_NUM_THREADS (or set it to {threads}) and rerun the same command"
        )
    if c.threads < threads:
        raise ThreadsUnavailableError(
            f"this run fixes {threads} torch threads per training stage but got {c.threads} ({c.reason}): "
            "stop the other jobs and rerun the same command (it resumes)"
        )
    if torch.get_num_threads() != threads:
        global _CLAIM
        torch.set_num_threads(threads)
        with _LOCK:
            while len(_LEASE_FDS) > threads:
                os.close(_LEASE_FDS.pop())
            c = Claim(threads, c.cores, min(c.leased, threads), c.busy, f"{threads} torch thread(s): fixed by the run")
            _CLAIM = (os.getpid(), c)
    return c


def claimed_threads() -> int:
    """Torch threads this process runs with (claiming them first if nothing has)."""
    return claim().threads


# --- single-threaded worker threads -----------------------------------------------------------


def _openmp_setter():
    """``omp_set_num_threads`` of the OpenMP runtime torch loaded, or None."""
    try:
        with open("/proc/self/maps") as f:
            libs = sorted(
                {line.split()[-1] for line in f if "libgomp" in line or "libiomp" in line or "libomp" in line}
            )
    except OSError:
        libs = []
    for path in libs:
        try:
            fn = ctypes.CDLL(path).omp_set_num_threads
        except (OSError, AttributeError):
            continue
        fn.argtypes = [ctypes.c_int]
        return fn
    return None


_SETTER: list = []


def can_pin_worker_threads() -> bool:
    """True when a worker thread can run single-threaded without touching torch's process-wide count."""
    if not _SETTER:
        import torch  # noqa: F401  (loads the OpenMP runtime)

        _SETTER.append(_openmp_setter())
    return _SETTER[0] is not None


def single_thread_worker() -> None:
    """Initializer of a scoring thread: its own OpenMP count is 1 (torch's global count unchanged).

    Torch gives each new thread the process-wide count on its first parallel operation, so that
    happens first (``torch.get_num_threads``), then this thread's count is set."""
    import torch

    torch.get_num_threads()
    if can_pin_worker_threads():
        _SETTER[0](1)
