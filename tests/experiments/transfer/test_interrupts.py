"""Ctrl-C anywhere in an experiment: one line saying how to go on, and the rerun of the same command
finishes to the metrics of a run that was never interrupted.

The tiny decisive run (seeds 0 and 1) is started as a user starts it, with ``advcurio-experiment``,
and sent SIGINT (SIGTERM once) as soon as the first stage of each stage kind begins (its
``stages/<name>.started`` file appears), one kind per process; then it is rerun until it finishes.
Its metrics.json must equal the uninterrupted run's (``decisive_tiny``) apart from timings.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import reference_metrics as ref

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent
# the first stage of each kind in the tiny decisive plan, in plan order, and the signal it gets
INTERRUPTS = [
    ("collect_a", signal.SIGINT),  # collect_random
    ("pretrain", signal.SIGTERM),  # pretrain
    ("calibrate_control", signal.SIGINT),  # control
    ("heldout_task", signal.SIGINT),  # collect_planning
    ("evaluate_pretrained", signal.SIGINT),  # evaluate
    ("validation_0", signal.SIGINT),  # finetune
    ("choose_budget", signal.SIGINT),  # choose
    ("oracle_pretrained", signal.SIGINT),  # oracle
    ("report", signal.SIGINT),  # report
]


def _command(out: Path) -> list[str]:
    return [
        str(BIN / "advcurio-experiment"),
        "--design=decisive",
        "--preset=tiny",
        "--seeds=[0,1]",
        f"--output_dir={out}",
        "--progress=false",
    ]


def _env() -> dict:
    import torch

    # the uninterrupted run's thread count (a trained model's bits follow it)
    return {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": str(torch.get_num_threads())}


def _run_until_started(out: Path, stage: str, sig: int) -> tuple[subprocess.CompletedProcess, bool]:
    """Run the experiment; send ``sig`` once ``stage`` has begun. The finished process, and whether
    the signal came while ``stage`` was still running."""
    started, marker = out / "stages" / f"{stage}.started", out / "stages" / f"{stage}.json"
    # SIGINT at its default in the child, as under a terminal, whatever this process ignores
    proc = subprocess.Popen(
        _command(out),
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    mid_stage = False
    deadline = time.monotonic() + 600
    while proc.poll() is None and time.monotonic() < deadline:
        if started.exists() or marker.exists():  # a quick stage may come and go between two looks
            proc.send_signal(sig)
            mid_stage = not marker.exists()
            break
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=600)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), mid_stage


def test_an_interrupt_in_every_stage_kind_says_how_to_go_on_and_the_rerun_equals_an_uninterrupted_run(
    decisive_tiny, tmp_path
):
    _, reference = decisive_tiny
    out = tmp_path / "run"
    caught = []
    for stage, sig in INTERRUPTS:
        done, mid_stage = _run_until_started(out, stage, sig)
        if done.returncode == 0 and stage == INTERRUPTS[-1][0]:
            break  # the last stage finished before the signal came: nothing left to interrupt
        assert done.returncode == 128 + sig, f"{stage}: exit {done.returncode}\n{done.stderr[-3000:]}"
        lines = done.stderr.strip().splitlines()
        assert "Traceback" not in done.stderr, f"{stage}: a traceback on {signal.Signals(sig).name}:\n{done.stderr}"
        assert lines[-1].startswith("advcurio-experiment: error: interrupted: "), lines[-1]
        kept = "finished stages are kept" if stage != "collect_a" else "no stage had finished"
        assert kept in lines[-1] and "rerun the same command" in lines[-1], lines[-1]
        if mid_stage:
            caught.append(stage)
            assert not (out / "stages" / f"{stage}.json").exists(), f"{stage} was marked finished after its interrupt"
    # each long stage kind was caught while it ran (the quick ones may finish before the signal lands)
    assert {"collect_a", "pretrain", "heldout_task", "evaluate_pretrained", "validation_0"} <= set(caught), caught
    done = subprocess.run(_command(out), env=_env(), capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    events = [json.loads(line) for line in (out / "stages" / "events.jsonl").read_text().splitlines()]
    assert {e["stage"] for e in events} >= set(caught), "an interrupted stage's rerun is not recorded"
    ours = ref.normalise(json.loads((out / "metrics.json").read_text()), str(out))
    theirs = ref.normalise(json.loads((reference / "metrics.json").read_text()), str(reference))
    a = json.dumps(theirs, indent=1, sort_keys=True).splitlines()
    b = json.dumps(ours, indent=1, sort_keys=True).splitlines()
    differences = [
        f"uninterrupted: {x.strip()}  interrupted: {y.strip()}" for x, y in zip(a, b, strict=False) if x != y
    ]
    assert not differences and len(a) == len(b), "\n".join(differences[:20])
