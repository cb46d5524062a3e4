"""Installability and plugin discovery: what `lerobot-*` commands rely on."""

import importlib.metadata
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from fixture_paths import ROOT


def test_distribution_name_is_lerobot_plugin():
    dist = importlib.metadata.distribution("lerobot_policy_advcurio")
    assert dist.metadata["Name"] == "lerobot_policy_advcurio"
    scripts = {ep.name: ep for ep in dist.entry_points if ep.group == "console_scripts"}
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(scripts) == set(declared) and "advcurio-collect" in scripts
    for name, ep in scripts.items():
        assert callable(ep.load()), name  # each command's module imports and has its entry point


@pytest.mark.slow
def test_import_is_light():
    code = (
        "import sys, lerobot_advcurio; "
        "heavy = [m for m in ('mujoco', 'lerobot_advcurio.sim.env', 'lerobot_advcurio.models') if m in sys.modules]; "
        "print(heavy); sys.exit(1 if heavy else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.slow
def test_lerobot_plugin_discovery_registers_env_type_and_gym_id():
    code = (
        "import gymnasium as gym\n"
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "register_third_party_plugins()\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "cfg = EnvConfig.get_choice_class('advcurio')(domain='A')\n"
        "assert cfg.type == 'advcurio' and cfg.gym_id == 'lerobot_advcurio/BinArm-v0'\n"
        "assert 'lerobot_advcurio/BinArm-v0' in gym.registry\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_help_lists_each_flag_once(capsys):
    # draccus files a nested config's --<group> flag twice in the options group; the CLIs show it once
    import re

    import pytest

    from lerobot_advcurio.cli._cli import parse
    from lerobot_advcurio.cli.evaluate import EvaluateConfig

    with pytest.raises(SystemExit) as exit_info:
        parse(EvaluateConfig, "advcurio-evaluate", ["--help_all"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    options = text[text.index("options:") :]
    flags = re.findall(r"^  (--[\w.]+)", options, flags=re.MULTILINE)
    assert "--dataset" in flags and "--dataset.repo_id" in flags
    assert len(flags) == len(set(flags)), flags


# each advcurio CLI: its config class, and a mistyped flag with the valid one it should suggest
CLIS = {
    "benchmark": ("BenchmarkConfig", "--repeatss=2", "--repeats"),
    "collect": ("CollectConfig", "--progresss=false", "--progress"),
    "convert_robonet": ("ConvertRoboNetConfig", "--progresss=false", "--progress"),
    "evaluate": ("EvaluateConfig", "--progresss=false", "--progress"),
    "experiment": ("ExperimentConfig", "--presett=tiny", "--preset"),
    "state_experiment": ("StateExperimentConfig", "--progresss=false", "--progress"),
    "state_explore": ("StateExploreConfig", "--progresss=false", "--progress"),
}


@pytest.mark.parametrize("module", CLIS)
def test_help_gives_every_flag_once_with_what_it_does_and_its_default(module, capsys):
    import dataclasses
    import importlib
    import re

    cli = importlib.import_module(f"lerobot_advcurio.cli.{module}")
    config = getattr(cli, CLIS[module][0])
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    entries = re.findall(r"^  (--[\w.*]+)  \(default: ([^)]*)\)\n((?:      .*\n)*)", text + "\n", flags=re.MULTILINE)
    names = [e[0].removesuffix(".*").removeprefix("--") for e in entries]
    fields = [f.name for f in dataclasses.fields(config) if f.init]
    assert names == fields, f"--help lists {names}, the config has {fields}"
    undocumented = [n for n, (_, _, doc) in zip(names, entries, strict=True) if not doc.strip()]
    assert not undocumented, f"flags without a line in --help: {undocumented}"
    assert len(text.splitlines()) < 200, "--help should fit a screen or two"


@pytest.mark.parametrize("module", CLIS)
def test_a_mistyped_flag_is_one_line_naming_the_closest_valid_one(module, capsys):
    import importlib

    cli = importlib.import_module(f"lerobot_advcurio.cli.{module}")
    _, typo, meant = CLIS[module]
    with pytest.raises(SystemExit) as exit_info:
        cli.main([typo])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    prog = "advcurio-" + module.replace("_", "-")
    assert err.count("\n") == 0, err
    assert err == f"{prog}: error: unknown flag {typo.split('=')[0]}; did you mean {meant}?", err


@pytest.mark.slow
def test_lerobot_info_runs_in_this_environment():
    """LeRobot's stock `lerobot-info` (which loads no plugins) exits 0 where run.sh set the environment
    up: a torchcodec that cannot load (no system FFmpeg) crashed it; setup removes that torchcodec."""
    exe = Path(sys.executable).with_name("lerobot-info")
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, (out.stdout + out.stderr)[-2000:]


def test_the_activated_shell_has_run_sh_settings():
    """After `source .venv/bin/activate` in an environment run.sh created, stock tools run offline and
    headless as under run.sh (a mistyped --dataset.root tried the Hub and printed 243 lines)."""
    venv = Path(sys.prefix)
    if not (venv / ".advcurio-created").is_file():
        pytest.skip("not an environment run.sh created: its activate script is the user's")
    env = {k: v for k, v in os.environ.items() if k not in ("HF_HUB_OFFLINE", "MUJOCO_GL")}
    out = subprocess.run(
        ["bash", "-c", f'source "{venv}/bin/activate" && echo "$HF_HUB_OFFLINE $MUJOCO_GL"'],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert out.stdout.split() == ["1", "egl"], out.stdout + out.stderr


def test_run_sh_main_names_the_newest_committed_preregistered_run():
    """./run.sh main's closing hint comes from the newest pre-registration git knows, not a fixed name."""
    import subprocess

    from lerobot_advcurio.experiments.results_io import newest_preregistered_run, newest_run_hint

    repo = Path(__file__).resolve().parents[1]
    assert "newest_run_hint()" in (repo / "run.sh").read_text()
    newest = subprocess.run(
        ["git", "log", "-1", "--name-only", "--format=", "--", "docs/results/*/preregistration.md"],
        cwd=repo,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    run = newest_preregistered_run()
    assert f"{run['folder']}/preregistration.md" in newest
    assert run["command"] in (repo / run["folder"] / "preregistration.md").read_text()
    assert run["command"] in newest_run_hint() and run["folder"] in newest_run_hint()
