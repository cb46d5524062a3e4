"""Serving the policy with stock ``lerobot-policy-server`` while stock ``lerobot-rollout
--inference.type=remote`` drives the sim robot with it over Zenoh and records the episode.

The server takes its deployment from the committed ``deploy_configs/policy_server_sim.json``
(``--config_path``): the checkpoint, the ordered observation features and the action feature the
robot must present, a semantics string both sides must name identically, the control rate and the
Zenoh endpoint; the test gives its own checkpoint and endpoint as flags. The policy is served in LeRobot's
RTC call form only (``rtc_guided``, see ``AdvCurioPolicy.chunk_inference_spec``), so the rollout
asks for ``--inference.mode=rtc_guided``.
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager, suppress
from pathlib import Path

import numpy as np
import pytest
from fixture_paths import ROOT, TINY_CHECKPOINT

from lerobot_advcurio.sim.spec import ACTION_NAMES, FPS, STATE_NAMES

pytest.importorskip("zenoh", reason="lerobot-policy-server needs LeRobot's remote extra (eclipse-zenoh)")

CONFIG = ROOT / "deploy_configs" / "policy_server_sim.json"
DEPLOYMENT = json.loads(CONFIG.read_text())["deployment"]
SEMANTICS = json.loads(CONFIG.read_text())["semantics"]  # the robot side must name the same one
READY = "Policy server ready"  # what the server logs once the model is loaded and warmed


def server_args(checkpoint: Path, endpoint: str) -> list[str]:
    """The committed deployment (``deploy_configs/policy_server_sim.json``: advcurio_sim at 48x64) with
    this test's checkpoint and endpoint given on the command line, as a user overrides them."""
    return [
        f"--config_path={CONFIG}",
        f"--model.repo_or_path={checkpoint}",
        f'--zenoh.listen_endpoints=["{endpoint}"]',
    ]


def rollout_args(endpoint: str, root: Path) -> list[str]:
    """lerobot-rollout's flags for the remote policy (no --policy.*: the server owns the model)."""
    return [
        "--strategy.type=episodic",
        "--robot.type=advcurio_sim",
        "--robot.domain=B",
        "--inference.type=remote",
        f"--inference.endpoint={endpoint}",
        f"--inference.deployment={DEPLOYMENT}",
        f"--inference.semantics={SEMANTICS}",
        "--inference.mode=rtc_guided",
        f"--fps={FPS}",
        f"--dataset.fps={FPS}",
        "--task=explore the bin",
        "--dataset.repo_id=local/rollout_remote_sim",  # rollout datasets must be named rollout_*
        f"--dataset.root={root}",
        "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false",
        "--return_to_initial_position=false",
        "--play_sounds=false",
    ]


# test-only slack: the suite may share the two cores with another long run
SLOW_MACHINE = [
    "--inference.handshake_timeout_s=60",
    "--inference.startup_timeout_s=120",
    "--inference.action_timeout_s=60",
    "--inference.max_observation_age_s=30",
]


def _env() -> dict:
    return {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tail(log: Path, n: int = 4000) -> str:
    return log.read_text(errors="replace")[-n:] if log.exists() else "(no log)"


@contextmanager
def child(args: list[str], log: Path):
    """A child in its own process group (output to ``log``), ended with everything it started."""
    with log.open("w") as out:
        proc = subprocess.Popen(
            args, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, env=_env(), start_new_session=True
        )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)  # the server stops its transport on SIGTERM
            with suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=30)
        with suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # anything left in its group
        proc.wait(timeout=30)


def _wait_ready(proc: subprocess.Popen, log: Path, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if READY in log.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            pytest.fail(f"lerobot-policy-server exited with {proc.returncode}:\n{_tail(log)}")
        time.sleep(0.5)
    pytest.fail(f"lerobot-policy-server not ready after {timeout:.0f} s:\n{_tail(log)}")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A copy of the committed tiny checkpoint (domain A, 48x64): the server loads it as any checkpoint."""
    return shutil.copytree(TINY_CHECKPOINT, tmp_path_factory.mktemp("c") / "ckpt")


@pytest.mark.slow
def test_lerobot_rollout_records_with_the_policy_on_a_policy_server(checkpoint, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    server_log, rollout_log, root = tmp_path / "server.log", tmp_path / "rollout.log", tmp_path / "rollout"
    server_cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_policy_server", *server_args(checkpoint, endpoint)]
    rollout_cmd = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_rollout",
        *rollout_args(endpoint, root),
        "--dataset.num_episodes=1",
        "--dataset.episode_time_s=6",
        *SLOW_MACHINE,
    ]
    with child(server_cmd, server_log) as server:
        _wait_ready(server, server_log, timeout=300)
        with child(rollout_cmd, rollout_log) as rollout:
            try:
                rollout.wait(timeout=600)
            except subprocess.TimeoutExpired:
                pytest.fail(f"lerobot-rollout still running after 600 s:\n{_tail(rollout_log)}")
        assert rollout.returncode == 0, f"rollout:\n{_tail(rollout_log)}\nserver:\n{_tail(server_log)}"
        assert server.poll() is None, f"the server exited during the rollout:\n{_tail(server_log)}"
    printed = rollout_log.read_text(errors="replace")
    assert "Remote session ready" in printed and "mode=rtc_guided" in printed
    assert "Session admitted" in server_log.read_text(errors="replace")

    ds = LeRobotDataset("local/rollout_remote_sim", root=root, video_backend="pyav")
    # 6 s at 10 fps: at most ~61 frames, fewer while the first chunk is on its way
    assert ds.fps == FPS and ds.num_episodes == 1 and 1 <= ds.num_frames <= 61, ds.num_frames
    assert ds.meta.robot_type == "advcurio_baxter_sim"
    assert ds.meta.features["observation.state"]["names"] == STATE_NAMES
    assert ds.meta.features["action"]["names"] == ACTION_NAMES
    actions = np.asarray(ds.hf_dataset.with_format("numpy")["action"])
    assert np.all(np.isfinite(actions)) and np.abs(actions).max() <= 1.0 + 1e-6
    assert np.abs(actions).max() > 0  # planned chunks arrived from the server
