"""Jobs that share the cores: each process fixes its torch thread count once, from the free cores.

Two trainings side by side on 2 cores, each with torch's default two threads, ran at < 0.25x of
one alone (a step took minutes under heavier load); with the thread claim each keeps about its
fair share. See ``lerobot_advcurio.threads``.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

# The child loads lerobot_advcurio/threads.py on its own: the package's import (LeRobot's configs,
# ~3 s) is not what these tests look at, and threads.py imports nothing of the package.
THREADS_PY = Path(__file__).resolve().parents[1] / "lerobot_advcurio" / "threads.py"


def _load_threads(path: Path = THREADS_PY) -> str:
    """Child code that imports torch and loads ``path`` as the module ``threads``."""
    return (
        "import importlib.util, json, sys, time, torch\n"
        f"spec = importlib.util.spec_from_file_location('advcurio_threads', {str(path)!r})\n"
        "threads = sys.modules[spec.name] = importlib.util.module_from_spec(spec); spec.loader.exec_module(threads)\n"
    )


CLAIM = _load_threads() + "print(json.dumps(threads.claim().as_dict()))"


def _claim_in_child(env: dict) -> dict:
    out = subprocess.run([sys.executable, "-c", CLAIM], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _env(tmp_path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OMP_WAIT_POLICY")}
    env.update(ADVCURIO_LEASE_DIR=str(tmp_path / "leases"), **extra)
    return env


def test_a_process_beside_one_holding_every_core_lease_runs_one_thread(tmp_path):
    (tmp_path / "leases").mkdir()
    cores = len(os.sched_getaffinity(0))
    held = []
    for i in range(cores):  # another advcurio process holds every core
        fd = os.open(tmp_path / "leases" / f"core{i}", os.O_RDWR | os.O_CREAT, 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.append(fd)
    try:
        got = _claim_in_child(_env(tmp_path))
    finally:
        for fd in held:
            os.close(fd)
    assert got["threads"] == 1 and got["leased"] == 0, got
    assert "held by other advcurio processes" in got["reason"]
    # the leases go with the process that held them: the next one gets the free cores, and once it
    # has ended every lease is free again
    again = _claim_in_child(_env(tmp_path))
    assert again["leased"] >= 1 and again["threads"] >= 1
    for i in range(cores):
        fd = os.open(tmp_path / "leases" / f"core{i}", os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises if the ended child still held it
        finally:
            os.close(fd)


def test_the_users_omp_num_threads_is_kept(tmp_path):
    got = _claim_in_child(_env(tmp_path, OMP_NUM_THREADS="1"))
    assert got["threads"] == 1 and got["leased"] == 0 and "OMP_NUM_THREADS" in got["reason"]


def test_the_claim_is_made_once_per_process():
    from lerobot_advcurio.threads import claim

    first = claim()
    assert claim() is first


# a process that, once told to, claims its threads and keeps them busy for a moment, as a training would
_BUSY_CLAIM = (
    "print('ready', flush=True); sys.stdin.readline()\n"  # imported: wait for the common start
    "c = threads.claim(); t = time.time()\n"
    "while time.time() - t < 1.0: sum(range(10000))\n"
    "print(json.dumps(c.as_dict()))"
)


def claim_pairs(tmp_path, n: int, threads_py: Path = THREADS_PY) -> list[list[int]]:
    """Threads that each of two processes took, claiming at the same moment, ``n`` times."""
    pairs = []
    for i in range(n):
        env = _env(tmp_path / str(i))
        cmd = [sys.executable, "-c", _load_threads(threads_py) + _BUSY_CLAIM]
        procs = [
            subprocess.Popen(cmd, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True) for _ in range(2)
        ]
        for p in procs:  # both have imported torch: their claims start together, not an import apart
            assert p.stdout.readline().strip() == "ready"
        for p in procs:
            p.stdin.write("go\n")
            p.stdin.flush()
        pairs.append([json.loads(p.communicate(timeout=120)[0].strip().splitlines()[-1])["threads"] for p in procs])
    return pairs


@pytest.mark.slow
def test_two_processes_claiming_at_the_same_moment_never_take_more_threads_than_cores(tmp_path):
    """Both sampled the machine idle and one leased every core while the other, finding no lease,
    ran one thread: 2 + 1 threads on 2 cores, the oversubscription that stalls steps and with them
    SIGINT. The process holding every lease now looks again and gives back what the other uses.
    The two claims start together here (after their imports): started as plain processes they are
    an import apart, up to a second and more on loaded cores, and one that claims after the other
    has decided gets what is left, one thread at the least, by design."""
    cores = len(os.sched_getaffinity(0))
    if cores < 2:
        pytest.skip("one core: nothing to share")
    pairs = claim_pairs(tmp_path, 10)
    assert sum(sum(pair) > cores for pair in pairs) <= 1, pairs


@pytest.mark.slow
def test_two_trainings_side_by_side_each_keep_their_share():
    """Fails without the thread claim: two default-threaded tiny trainings on 2 cores ran at ~0.2x."""
    from lerobot_advcurio.benchmarks.contention import GOAL_RATIO, measure

    r = measure(steps=30, timeout=240)
    rates = [p["steps_per_s"] for p in r["pair"]]
    print(json.dumps({"alone": r["alone"]["steps_per_s"], "pair": rates, "ratio": r["ratio"]}))
    assert r["ratio"] >= GOAL_RATIO, f"alone {r['alone']['steps_per_s']:.2f} steps/s, side by side {rates}"


def _start_with_sigint_heard(cmd, env) -> subprocess.Popen:
    """Start ``cmd`` with SIGINT not ignored, however the suite was started.

    A shell's background job (``nohup pytest &`` in a script) runs with SIGINT ignored, an ignored
    signal stays ignored across exec, and Python then installs no KeyboardInterrupt handler: the
    worker would rightly never stop on SIGINT. Here the test process's own disposition is a handler
    while the child starts (exec turns a handler into the default), so the child hears SIGINT."""
    before = signal.getsignal(signal.SIGINT)
    if before == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    finally:
        if before == signal.SIG_IGN:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_training_stops_on_a_signal_while_it_steps_beside_another(tmp_path, sig):
    env = _env(tmp_path, HF_HUB_OFFLINE="1")
    from lerobot_advcurio.benchmarks.contention import worker_command

    cmd = worker_command(steps=100000)
    procs = [_start_with_sigint_heard(cmd, env) for _ in range(2)]
    try:
        time.sleep(15)  # both are past start-up, inside their training loops
        assert all(p.poll() is None for p in procs)
        procs[0].send_signal(sig)
        t0 = time.perf_counter()
        procs[0].wait(timeout=30)
        assert time.perf_counter() - t0 < 10, "the signal waited for a stalled step"
        assert procs[0].returncode != 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()


def _set_policy(policy: int, priority: int) -> None:
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except (AttributeError, OSError):
        pytest.skip("this process may not take a real-time policy")


@pytest.mark.parametrize("before", [(os.SCHED_OTHER, 0), (os.SCHED_FIFO, 1)], ids=["normal", "users-real-time"])
def test_the_policy_a_block_changed_is_given_back_and_a_users_own_is_kept(before):
    """What an in-process video encode does to its thread (FIFO 99) is undone after the block; a
    real-time policy the thread had before the block is what it keeps."""
    from lerobot_advcurio import threads

    _set_policy(*before)
    try:
        with threads.policy_kept():
            _set_policy(os.SCHED_FIFO, 99)
        assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def test_a_process_started_from_a_real_time_one_runs_at_the_normal_policy(tmp_path):
    """A libsvtav1 encode as root leaves the encoding thread at SCHED_FIFO 99 and every child after
    it inherits that (the signal tests below then starved for minutes): a claiming child drops it."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except (AttributeError, OSError):
        pytest.skip("this process may not take a real-time policy")
    try:
        code = _load_threads() + "threads.claim(); print(json.dumps({'policy': os.sched_getscheduler(0)}))"
        out = subprocess.run(
            [sys.executable, "-c", "import os; " + code],
            env=_env(tmp_path),
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1])["policy"] == os.SCHED_OTHER
    assert "inherited a real-time scheduling policy" in out.stderr  # said, not silent


# --------------------------------------------------------------------------------------------
# A results run fixes its training stages' thread count


def _stage_ex(threads: int):
    from types import SimpleNamespace

    return SimpleNamespace(
        cfg=SimpleNamespace(train_threads=threads, subprocess_training=False, progress=False), say=print
    )


def test_a_training_stage_offered_fewer_threads_than_the_run_fixes_does_not_train(tmp_path, monkeypatch):
    import lerobot_advcurio.policy.training as in_process
    from lerobot_advcurio import threads
    from lerobot_advcurio.experiments.transfer.presets import ExperimentError
    from lerobot_advcurio.experiments.transfer.stages import training

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    busy = threads.Claim(1, 2, 1, 1.0, "1 torch thread(s): 1 of 2 cores in use by other processes")
    monkeypatch.setattr(threads, "claim", lambda: busy)
    calls = []
    monkeypatch.setattr(in_process, "train", lambda *a, **k: calls.append(a))
    out = tmp_path / "pretrain"
    with pytest.raises(ExperimentError) as exc:
        training.train(_stage_ex(2), out, ["--steps=4"], 4, "pretrain")
    message = str(exc.value)
    assert "\n" not in message
    assert message.startswith("[pretrain] this run fixes 2 torch threads per training stage but got 1")
    assert "rerun the same command" in message
    assert calls == [] and not out.exists()  # nothing trained, nothing written


def test_a_users_omp_num_threads_that_differs_from_the_runs_count_is_refused(monkeypatch):
    import torch

    from lerobot_advcurio import threads

    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.setattr(threads, "claim", lambda: threads.Claim(1, 2, 0, 0.0, "OMP_NUM_THREADS is set"))
    monkeypatch.setattr(torch, "get_num_threads", lambda: 1)
    with pytest.raises(threads.ThreadsUnavailableError, match="OMP_NUM_THREADS=1 gives 1 torch thread"):
        threads.require(2)


def test_more_threads_than_the_run_fixes_are_cut_to_its_count(monkeypatch):
    import torch

    from lerobot_advcurio import threads

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setattr(threads, "claim", lambda: threads.Claim(2, 2, 2, 0.0, "2 torch thread(s): all 2 cores free"))
    monkeypatch.setattr(threads, "_CLAIM", threads._CLAIM)  # this process's real claim and leases stay
    monkeypatch.setattr(threads, "_LEASE_FDS", [])
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        assert threads.require(1).threads == 1
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
