"""The README's commands run as written.

Every ``bash`` block of README.md is either run here, in order, in a fresh folder (with the counts
that make it take seconds appended: draccus takes the last value of a repeated flag), or listed in
``NOT_RUN`` with the reason and the test that covers it instead. A new README command that is in
neither list fails the test, so the README cannot drift from what works.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fixture_paths import ROOT

BIN = Path(sys.executable).parent

pytestmark = pytest.mark.slow

# command prefix -> flags appended so that it takes seconds (the README says which counts are cut)
SMALL_COUNTS = {
    "advcurio-collect --config_path=datasets_cfg/domain_a_random.json": ["--episodes=2", "--progress=false"],
    "lerobot-train --policy.type=advcurio": ["--steps=2", "--save_freq=2", "--log_freq=1"],
    "lerobot-eval --policy.path=": ["--eval.n_episodes=1"],
    "lerobot-rollout --strategy.type=episodic": ["--dataset.num_episodes=1", "--dataset.episode_time_s=1"],
    "advcurio-evaluate --policy_path=": ["--stride=5", "--progress=false"],
    "advcurio-benchmark --only=planning": ["--repeats=1", "--ensemble_sizes=2", "--precisions=fp32"],
    "advcurio-state-experiment --preset=tiny": ["--progress=false"],
}
# command prefix -> why it is not run here, and where it is tested instead
NOT_RUN = {
    "./run.sh main": "the decisive design's quick preset (6 min); its stages run in the tiny decisive run (test_decisive)",
    "./run.sh test": "this test suite itself",
    "advcurio-experiment --preset=tiny": "~3 min; run by the tiny experiment fixture (test_experiment)",
    "advcurio-experiment --preset=small": "1-2 h; the committed results (docs/results/small)",
    "advcurio-experiment --design=decisive --preset=small": "~1.5 h; the committed results (docs/results/decisive_small3)",
    "advcurio-state-experiment --preset=small": "~2 h; the committed results (docs/results/state_small)",
    "advcurio-convert-robonet": "needs RoboNet HDF5 files; test_robonet converts synthetic ones",
}
# what the README's commands read that an earlier README command does not make
BEFORE = {
    "advcurio-evaluate --policy_path=": [
        ["advcurio-collect", "--config_path=datasets_cfg/domain_b_control.json", "--episodes=2", "--progress=false"]
    ],
}


def readme_commands(text: str) -> list[str]:
    """The commands of the README's ``bash`` blocks: continuation lines joined, comments dropped."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].split(" # ")[0].strip()
            if line and not line.startswith("#"):
                commands.append(" ".join(line.split()))
    return commands


def _match(command: str, table: dict) -> str | None:
    return next((prefix for prefix in table if command.startswith(prefix)), None)


def test_every_readme_command_is_run_or_has_a_reason_not_to_be():
    commands = readme_commands((ROOT / "README.md").read_text())
    assert commands, "no bash blocks found in README.md"
    unknown = [c for c in commands if _match(c, SMALL_COUNTS) is None and _match(c, NOT_RUN) is None]
    assert not unknown, f"README commands neither run by this test nor listed in NOT_RUN: {unknown}"


def _run(argv: list[str], cwd: Path, env: dict) -> None:
    exe = BIN / argv[0]
    proc = subprocess.run(
        [str(exe) if exe.exists() else argv[0], *argv[1:]],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, f"{shlex.join(argv)} exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, f"{shlex.join(argv)} printed a traceback:\n{proc.stderr[-3000:]}"


@pytest.mark.timeout(1800)  # a dozen commands, each starting Python, LeRobot and torch
def test_readme_commands_run_in_order_from_a_fresh_folder(tmp_path):
    shutil.copytree(ROOT / "datasets_cfg", tmp_path / "datasets_cfg")
    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_LEROBOT_HOME": str(tmp_path / "lerobot_home"),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    ran = []
    for command in readme_commands((ROOT / "README.md").read_text()):
        prefix = _match(command, SMALL_COUNTS)
        if prefix is None:
            continue
        for before in BEFORE.get(prefix, []):
            _run(before, tmp_path, env)
        _run([*shlex.split(command), *SMALL_COUNTS[prefix]], tmp_path, env)
        ran.append(prefix)
    assert set(ran) == set(SMALL_COUNTS), (
        f"README commands this test expects but did not find: {set(SMALL_COUNTS) - set(ran)}"
    )
    # what the commands made, where the README says
    assert (tmp_path / "outputs" / "train" / "a_tiny" / "checkpoints" / "last" / "pretrained_model").is_dir()
    rollout = tmp_path / "outputs" / "datasets" / "rollout_sim"  # --dataset.root, not the Hugging Face cache
    assert (rollout / "meta" / "info.json").is_file(), "lerobot-rollout wrote no dataset under outputs/"
