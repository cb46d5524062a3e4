"""Training beside another training on the same cores: steps/s together against alone.

One worker (:data:`WORKER`, started as lerobot-train starts: torch imported before the plugin) is
an untrained ``tiny`` advcurio policy (built as lerobot-train builds it, so it claims its threads the
same way) that runs N
training steps (forward + backward + Adam, batch 4) on a synthetic batch after two warm-up steps,
and prints one JSON line: steps/s, the torch threads it ran with and why.

:func:`measure` runs one worker alone, then two started together, each as its own process, and
returns both rates. Goal: each of the two keeps >= 0.4x of the lone rate (fair share is 0.5x).
Measured on 2 cores before the thread claim (``lerobot_advcurio.threads``): two default-threaded
trainings ran at < 0.25x, a step taking up to minutes under heavier load.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

GOAL_RATIO = 0.4


def _worker(steps: int, preset: str, batch_size: int) -> dict:
    import torch

    from lerobot_advcurio.benchmarks.models import _policy, _synthetic_batch
    from lerobot_advcurio.threads import claim

    torch.manual_seed(0)
    policy = _policy(preset, "cpu").train()
    batch = _synthetic_batch(policy, batch_size, "cpu")
    optim = torch.optim.Adam(policy.parameters(), lr=1e-4)

    def step():
        loss, _ = policy.forward(batch)
        optim.zero_grad()
        loss.backward()
        optim.step()

    for _ in range(2):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    dt = time.perf_counter() - t0
    return {"steps": steps, "seconds": dt, "steps_per_s": steps / dt, "claim": claim().as_dict()}


# a worker process starts as lerobot-train does: torch is imported before the plugin
WORKER = "import sys, torch; from lerobot_advcurio.benchmarks.contention import main; main(sys.argv[1:])"


def worker_command(steps: int, preset: str = "tiny", batch_size: int = 4) -> list[str]:
    return [sys.executable, "-c", WORKER, f"--steps={steps}", f"--preset={preset}", f"--batch_size={batch_size}"]


def _start(steps: int, preset: str, batch_size: int, env: dict) -> subprocess.Popen:
    cmd = worker_command(steps, preset, batch_size)
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen, timeout: float) -> dict:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return {"timed_out": True, "steps_per_s": 0.0}
    if proc.returncode != 0:
        raise RuntimeError(f"contention worker failed (exit {proc.returncode}): {err.strip()[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


def measure(steps: int = 30, preset: str = "tiny", batch_size: int = 4, timeout: float = 300.0) -> dict:
    """One worker alone, then two side by side; their rates and the worse pair rate over the lone rate.

    The workers take their core leases in a fresh folder of their own (``ADVCURIO_LEASE_DIR``), so
    that the calling process's leases do not decide for them. A worker still running after
    ``timeout`` s counts as 0 steps/s."""
    with tempfile.TemporaryDirectory(prefix="advcurio-leases-") as leases:
        # as from a user's shell: no thread settings of the caller's
        env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OMP_WAIT_POLICY")}
        env.update(ADVCURIO_LEASE_DIR=leases, HF_HUB_OFFLINE="1")
        alone = _result(_start(steps, preset, batch_size, env), timeout)
        procs = [_start(steps, preset, batch_size, env) for _ in range(2)]
        t0 = time.perf_counter()
        pair = [_result(p, max(1.0, timeout - (time.perf_counter() - t0))) for p in procs]
    ratio = min(p["steps_per_s"] for p in pair) / alone["steps_per_s"]
    return {
        "preset": preset,
        "batch_size": batch_size,
        "steps": steps,
        "alone": alone,
        "pair": pair,
        "ratio": ratio,
        "goal_ratio": GOAL_RATIO,
        "met": ratio >= GOAL_RATIO,
    }


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--preset", default="tiny")
    parser.add_argument("--batch_size", type=int, default=4)
    args = parser.parse_args(argv)
    print(json.dumps(_worker(args.steps, args.preset, args.batch_size)))


if __name__ == "__main__":
    main()
