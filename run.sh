#!/usr/bin/env bash
# lerobot-advcurio: one entry point that sets everything up on a brand-new machine.
#   ./run.sh main   create .venv (Python 3.12) if missing, install, run the main job
#   ./run.sh test   create .venv (Python 3.12) if missing, install, run the test suite
#   ./run.sh lint   create .venv (Python 3.12) if missing, install, ruff check + ruff format --check
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}"   # nothing is downloaded at run time
export MUJOCO_GL="${MUJOCO_GL:-egl}"           # headless rendering
export SVT_LOG="${SVT_LOG:-1}"

find_python() {
  for cand in python3.12 "$(command -v pyenv >/dev/null 2>&1 && pyenv prefix 3.12 2>/dev/null)/bin/python3.12" \
              "$HOME"/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do
    if [ -n "$cand" ] && command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
      echo "$cand"; return 0
    fi
  done
  echo "run.sh: error: Python 3.12 not found; install it (e.g. 'pyenv install 3.12') and rerun" >&2
  return 1
}

setup() {
  if [ ! -x .venv/bin/python ]; then
    py=$(find_python)
    echo "[setup] creating .venv with $py"
    "$py" -m venv .venv
    touch .venv/.advcurio-created  # this script made the environment: setup may remove packages from it
  fi
  # Reinstall only when the project's dependencies changed.
  stamp=".venv/.advcurio-installed"
  want=$(sha256sum pyproject.toml | cut -d' ' -f1)
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! .venv/bin/python -c 'import lerobot_advcurio' 2>/dev/null; then
    echo "[setup] installing lerobot_policy_advcurio and its dependencies into .venv (first time: a few minutes)"
    .venv/bin/python -m pip install --quiet --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
    .venv/bin/python -m pip install -e ".[test]" 2>&1 | grep -v -E "^WARNING: Location|^Requirement already satisfied" || true
    .venv/bin/python -c 'import lerobot_advcurio, lerobot, mujoco, torch' || { echo "run.sh: error: install failed" >&2; exit 1; }
    echo "$want" > "$stamp"
  fi
  write_activate_settings
  codec_stamp=".venv/.advcurio-codec-checked"
  if [ ! -f "$codec_stamp" ] || [ "$(cat "$codec_stamp")" != "$want" ]; then
    check_torchcodec
    echo "$want" > "$codec_stamp"
  fi
}

# The shell after `source .venv/bin/activate` gets the settings this script runs with (offline hub,
# headless rendering), once, in an environment this script created (another's activate script is
# left alone). HF_HUB_OFFLINE=0 before a command goes online (a hub push).
ACTIVATE_MARK="# lerobot-advcurio settings (written by run.sh)"
write_activate_settings() {
  [ -f .venv/.advcurio-created ] && [ -f .venv/bin/activate ] || return 0
  grep -qF "$ACTIVATE_MARK" .venv/bin/activate && return 0
  echo "[setup] writing the offline-hub and headless-rendering settings into .venv/bin/activate"
  cat >> .venv/bin/activate <<'SETTINGS'

# lerobot-advcurio settings (written by run.sh): what ./run.sh runs with; HF_HUB_OFFLINE=0 to go online
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export SVT_LOG="${SVT_LOG:-1}"
SETTINGS
}

# torchcodec (pulled in by lerobot[dataset]) needs system FFmpeg libraries; without them it cannot load,
# LeRobot falls back to PyAV, and `lerobot-info` (which does not load plugins) crashes on it. In an
# environment this script created it is removed (LeRobot then uses PyAV everywhere); in one it did not
# create, nothing is uninstalled: it says what to do.
check_torchcodec() {
  .venv/bin/python -c 'import importlib.util, sys; sys.exit(0 if importlib.util.find_spec("torchcodec") else 1)' || return 0
  # torchcodec >= 0.17 imports without FFmpeg and says so in ffmpeg_major_version (LeRobot's own probe)
  if .venv/bin/python -c 'import sys, torchcodec._core as c; sys.exit(getattr(c, "ffmpeg_major_version", True) is None)' >/dev/null 2>&1; then return 0; fi
  if [ -f .venv/.advcurio-created ]; then
    echo "[setup] torchcodec cannot load (no system FFmpeg libraries): removing it from .venv; LeRobot decodes videos with PyAV"
    .venv/bin/python -m pip uninstall --yes --quiet torchcodec
  else
    echo "run.sh: note: torchcodec cannot load (no system FFmpeg libraries), so lerobot-info crashes: install FFmpeg, or run '.venv/bin/python -m pip uninstall torchcodec' (LeRobot then decodes videos with PyAV)"
  fi
}

cmd="${1:-}"
shift || true
case "$cmd" in
  main)
    setup
    # Main job: a first run of the decisive curious-vs-random design (quick preset: the small run's design, N = 2, at one seed;
    # 6 min on 2 idle AMD EPYC cores) and its report. Rerunning resumes: finished stages are skipped. Extra
    # flags go to advcurio-experiment.
    .venv/bin/advcurio-experiment --design=decisive --preset=quick --output_dir=outputs/decisive_quick "$@"
    echo "run.sh: the quick preset is a preview: one seed cannot give a verdict (the interval needs two or"
    echo "more). The committed answers come from pre-registered runs; the newest, as its pre-registration names it:"
    .venv/bin/python -c 'from lerobot_advcurio.experiments.results_io import newest_run_hint; print(newest_run_hint())'
    ;;
  test)
    setup
    set +e
    .venv/bin/python -m pytest -q "$@"
    rc=$?
    set -e
    if [ "$rc" -eq 5 ]; then echo "run.sh: error: no tests were collected" >&2; exit 1; fi
    exit "$rc"
    ;;
  lint)
    setup
    .venv/bin/ruff check .
    .venv/bin/ruff format --check .
    ;;
  *)
    echo "usage: ./run.sh main|test|lint [extra args]" >&2
    exit 2
    ;;
esac
