"""What runs an experiment's plan, for every design: the plan's stages in order with resume, progress
and timings; the lock that keeps one experiment per output folder; training children that never
outlive the experiment.

A plan is a list of :class:`Stage` entries (the design as data: ``experiments.transfer.plan`` builds
them). :class:`StageRunner` executes one: a stage whose marker ``stages/<name>.json`` exists is
skipped (its recorded result and seconds are read back), any other is run and its marker written
with its wall time. The progress bar over the stages (with its ETA), the list of planned stages and
the compute accounting all read the same plan.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from lerobot_advcurio.experiments.results_io import write_json

LOCK_NAME = ".lock"  # <output_dir>/.lock: held (flock) by the one experiment running there
LOCK_GRACE_S = 10.0  # how long a new run waits for a lock still held by the children of a dead run
# what a stage does, for the compute accounting (advcurio-benchmark's per-kind times)
KINDS = (
    "collect_random",
    "collect_planning",
    "pretrain",
    "finetune",
    "evaluate",
    "oracle",
    "control",
    "choose",
    "report",
)


class PlanError(ValueError):
    """A plan that cannot run as written (a design error, not a user's)."""


@dataclass(frozen=True)
class Stage:
    """One entry of an experiment's plan.

    Args:
        name: unique; also its marker ``stages/<name>.json`` (so renaming one reruns it).
        make: does the work; returns the stage's result (a JSON-able dict, or None).
        summary: the progress line from that result.
        kind: one of :data:`KINDS`.
        group: the arm, run or held-out set it belongs to ("" for the shared stages).
        seed: the experiment seed it belongs to (None for the shared stages).
        inputs: the stages whose outputs it reads; each must come earlier in the plan.
        output: what it writes (a path under the output folder), for the report's table of what ran.
    """

    name: str
    make: Callable[[], dict | None]
    summary: Callable[[dict], str]
    kind: str
    group: str = ""
    seed: int | None = None
    inputs: tuple[str, ...] = ()
    output: Path | None = None


def check_plan(plan: list[Stage]) -> None:
    """Raise :class:`PlanError` unless names are unique, kinds known and every input comes earlier."""
    seen: set[str] = set()
    for stage in plan:
        if stage.name in seen:
            raise PlanError(f"two stages are named {stage.name!r}")
        if stage.kind not in KINDS:
            raise PlanError(f"stage {stage.name!r} has kind {stage.kind!r}; kinds: {', '.join(KINDS)}")
        missing = [i for i in stage.inputs if i not in seen]
        if missing:
            raise PlanError(f"stage {stage.name!r} reads {missing}, which no earlier stage makes")
        seen.add(stage.name)


class StageRunner:
    """Runs plans in ``out``: markers, resume, timings, the progress lines and the stage bar."""

    def __init__(self, out: Path, progress: bool = True):
        self.out = Path(out)
        self.stages_dir = self.out / "stages"
        self.progress = progress
        self.timings: dict[str, float] = {}
        self.log_lines: list[str] = []
        self._bar = None

    def run_stage(self, stage: Stage) -> dict:
        marker = self.stages_dir / f"{stage.name}.json"
        if marker.exists():
            result = json.loads(marker.read_text())
            self.timings[stage.name] = result["seconds"]
            self.say(f"[{stage.name}] done earlier ({result['seconds']:.0f} s): skipped")
            self._advance(stage.name)
            return result
        started = self.stages_dir / f"{stage.name}.started"
        if started.exists():  # begun by an earlier process that did not finish it
            self.record_event({"event": "rerun after an interruption", "stage": stage.name})
        else:
            started.parent.mkdir(parents=True, exist_ok=True)
            started.touch()
        t0 = time.perf_counter()
        result = stage.make() or {}
        result["seconds"] = time.perf_counter() - t0
        write_json(marker, result)
        started.unlink(missing_ok=True)
        self.timings[stage.name] = result["seconds"]
        self.say(f"[{stage.name}] {stage.summary(result)} ({result['seconds']:.0f} s)")
        self._advance(stage.name)
        return result

    def run(self, plan: list[Stage]) -> dict:
        """Every stage of ``plan`` in order, under a bar over the stages (with an ETA) that stays below
        each stage's own bars; the last stage's result."""
        from tqdm.auto import tqdm

        check_plan(plan)
        self.say_threads()
        self._bar = tqdm(
            total=len(plan), desc="experiment", unit="stage", disable=not self.progress, dynamic_ncols=True
        )
        try:
            result: dict = {}
            for stage in plan:
                result = self.run_stage(stage)
            return result
        finally:
            self._bar.close()
            self._bar = None

    def say_threads(self) -> None:
        """Where this process got fewer torch threads than cores (other jobs had them when it started),
        say so: the count holds for the whole run, and a long run then takes up to twice as long."""
        from lerobot_advcurio.threads import claim

        try:
            c = claim()
        except ImportError:  # a process without torch (a test's stand-in) has no thread count
            return
        if c.threads < c.cores and not os.environ.get("OMP_NUM_THREADS"):  # not the user's own choice
            self.say(
                f"[threads] {c.reason}; the run keeps {c.threads} to its end: stop it (Ctrl-C) and rerun "
                "the same command once the other jobs end to resume with every core, or set OMP_NUM_THREADS"
            )

    def _advance(self, name: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(name, refresh=False)
            self._bar.update(1)

    def record_event(self, event: dict) -> None:
        """Append ``event`` (with the time) to ``stages/events.jsonl``: a run's interruptions and resumes,
        for its provenance."""
        self.stages_dir.mkdir(parents=True, exist_ok=True)
        with open(self.stages_dir / "events.jsonl", "a") as f:
            f.write(json.dumps({"time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **event}) + "\n")

    def events(self) -> list[dict]:
        """Every event :meth:`record_event` appended, oldest first."""
        path = self.stages_dir / "events.jsonl"
        if not path.is_file():
            return []
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]

    def say(self, line: str) -> None:
        self.log_lines.append(line)
        if self._bar is not None and not self._bar.disable:
            self._bar.write(line)  # above the bars, which stay at the bottom
        else:
            print(line, flush=True)


# ----------------------------------------------------------------------------------------------
# training children


def lerobot_train_command() -> list[str]:
    """LeRobot's training entry point in this interpreter (``lerobot-train``)."""
    exe = Path(sys.executable).with_name("lerobot-train")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "lerobot.scripts.lerobot_train"]


# The training child runs this first (Linux): the kernel SIGKILLs it when the experiment dies, however
# it dies (a SIGKILL of its pid included); then it becomes the training command (same pid). If the
# experiment died before prctl took effect, the child is already an orphan: it quits.
_DIE_WITH_PARENT = (
    "import ctypes, os, signal, sys\n"
    "if ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0) != 0:\n"  # PR_SET_PDEATHSIG
    "    sys.exit(f'cannot set the parent-death signal: {os.strerror(ctypes.get_errno())}')\n"
    "if os.getppid() != int(sys.argv[1]):\n"
    "    os._exit(1)\n"
    "os.execvp(sys.argv[2], sys.argv[2:])\n"
)
_FORWARDED = (signal.SIGINT, signal.SIGTERM)
_HELD_LOCKS: set[int] = set()  # fds of the output-dir locks this process holds; training children inherit them


def die_with_parent(parent: int) -> None:
    """In a worker process: on Linux, ask the kernel to SIGKILL it when ``parent`` dies
    (PR_SET_PDEATHSIG); quit at once if ``parent`` is already gone. Elsewhere nothing."""
    import ctypes

    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def run_lerobot_train(args: list[str], threads: int | None = None) -> None:
    """``lerobot-train ARGS`` as a child that never outlives this process: on Linux the kernel kills it
    when this process dies; SIGINT / SIGTERM sent to this process are passed on to it and, once it has
    exited, take their usual effect here. It inherits the output-dir lock, so that lock stays taken
    while it lives. ``threads``: the child's torch threads, fixed (``OMP_NUM_THREADS``)."""
    env = {**os.environ, "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1")}
    if threads is not None:
        env["OMP_NUM_THREADS"] = str(threads)
    cmd = lerobot_train_command() + list(args)
    if sys.platform.startswith("linux"):
        cmd = [sys.executable, "-I", "-S", "-c", _DIE_WITH_PARENT, str(os.getpid()), *cmd]
    returncode = _run_child(cmd, env)
    if returncode != 0:
        raise RuntimeError(f"lerobot-train failed (exit {returncode}): {' '.join(args)}")


def _run_child(cmd: list[str], env: dict) -> int:
    """Run ``cmd`` in its own process group (so a terminal's Ctrl-C reaches it once, through us), pass
    SIGINT / SIGTERM on to it, wait for it; its exit status."""
    proc: subprocess.Popen | None = None
    received: list[int] = []

    def forward(signum, frame):
        received.append(signum)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signum)

    handlers = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread
        handlers = {sig: signal.signal(sig, forward) for sig in _FORWARDED}
    try:
        proc = subprocess.Popen(
            cmd, env=env, stdin=subprocess.DEVNULL, process_group=0, pass_fds=tuple(sorted(_HELD_LOCKS))
        )
        for sig in received:  # arrived while the child was being started
            proc.send_signal(sig)
        returncode = proc.wait()
    except BaseException:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        raise
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)
    for sig in dict.fromkeys(received):  # now the signals do here what they would have done
        signal.raise_signal(sig)
    return returncode


# ----------------------------------------------------------------------------------------------
# one experiment per output folder


def _lock_holder(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid: int | None) -> bool:
    if pid is None:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def lock_output_dir(out: Path, error: type[Exception] = ValueError) -> int | None:
    """Take ``out/.lock`` (flock, released by the kernel when the holder dies) or raise ``error``
    naming the experiment that holds it. Returns the lock's fd."""
    try:
        import fcntl
    except ImportError:  # no flock on this platform: no lock
        return None
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    deadline = time.monotonic() + LOCK_GRACE_S
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            holder = _lock_holder(path)
            # the experiment that wrote its pid is gone but the lock is still held: its training child
            # is being killed with it; wait for that a moment
            if _alive(holder) or time.monotonic() > deadline:
                os.close(fd)
                if _alive(holder):
                    who = f"pid {holder}"
                elif holder is None:
                    who = "pid unknown"
                else:
                    who = f"pid {holder}, exited, but processes it started still hold {path}"
                raise error(
                    f"another advcurio-experiment is running in {out} ({who}); wait for it to finish or stop "
                    f"it, or use another --output_dir"
                ) from None
            time.sleep(0.1)
        except BaseException:
            os.close(fd)
            raise
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    _HELD_LOCKS.add(fd)
    return fd


def unlock_output_dir(fd: int | None) -> None:
    if fd is not None:
        _HELD_LOCKS.discard(fd)
        os.close(fd)  # releases the flock (the file stays: deleting it would race a new run)
