"""Small helpers shared by the experiment pipelines: atomic JSON files, mean ± standard error, and
the generated blocks of the README."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np


def mean_se(values: list[float]) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for a single value; NaN, NaN for none)."""
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else 0.0


def jsonable(obj):
    """Tuples to lists and keys to strings, recursively (what ``json`` writes back)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    return obj


def write_json(path: Path, obj) -> None:
    """Write ``obj`` as JSON atomically (a killed run never leaves half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(jsonable(obj), indent=2))
    tmp.replace(path)


def replace_block(path: Path, start: str, end: str, block: str) -> None:
    """Replace the text between the marker lines ``start`` and ``end`` of file ``path`` by ``block``."""
    text = Path(path).read_text()
    if start not in text or end not in text:
        raise ValueError(f"{path} has no generated-block markers ({start} ... {end})")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    Path(path).write_text(f"{head}{start}\n{block.strip()}\n{end}{tail}")


def read_block(path: Path, start: str, end: str) -> str:
    """The text between the markers ``start`` and ``end`` of file ``path``, stripped."""
    return Path(path).read_text().split(start, 1)[1].split(end, 1)[0].strip()


def provenance() -> dict:
    """What a result depends on beyond its settings: the project's commit (and whether its tracked
    files had changes), the CPU, its SIMD flags, and the torch, LeRobot and Python versions."""
    import platform
    import subprocess

    import torch

    repo = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return None

    cpu_model, flags = platform.processor() or platform.machine(), []
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):  # the first core's (the flags line follows it)
                cpu_model = line.split(":", 1)[1].strip()
            if line.startswith("flags"):
                wanted = ("avx2", "avx512f", "avx512_bf16", "avx512_vnni", "avx_vnni", "amx_tile", "amx_bf16")
                flags = [f for f in line.split(":", 1)[1].split() if f in wanted]
                break
    except OSError:
        pass
    try:
        import lerobot

        lerobot_version = lerobot.__version__
    except (ImportError, AttributeError):
        lerobot_version = None
    status = git("status", "--porcelain", "--untracked-files=no")
    return {
        "commit": git("rev-parse", "HEAD"),
        "tracked_changes": None if status is None else bool(status),
        "cpu_model": cpu_model,
        "cpu_flags": flags,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "cpus": os.cpu_count(),
        "torch": torch.__version__,
        "lerobot": lerobot_version,
        "python": platform.python_version(),
    }


def newest_preregistered_run(results: Path | None = None) -> dict | None:
    """The newest committed pre-registered run under ``docs/results`` (by the commit time of its
    ``preregistration.md``; the file's modification time where git does not know it): its folder,
    the command its pre-registration names, and whether its ``report.md`` exists yet."""
    import re
    import subprocess

    repo = Path(__file__).resolve().parents[2]
    results = results or repo / "docs" / "results"
    runs = []
    for prereg in sorted(results.glob("*/preregistration.md")):
        try:
            out = subprocess.run(
                ["git", "log", "-1", "--format=%ct", "--", str(prereg)], cwd=repo, capture_output=True, text=True
            ).stdout.strip()
        except OSError:
            out = ""
        when = float(out) if out else prereg.stat().st_mtime
        match = re.search(r"\*\*Command\*\*: `([^`]+)`", prereg.read_text())
        if match:
            runs.append((when, prereg.parent, match.group(1)))
    if not runs:
        return None
    when, folder, command = max(runs, key=lambda r: r[0])
    return {
        "folder": str(folder.relative_to(repo)) if folder.is_relative_to(repo) else str(folder),
        "command": command,
        "finished": (folder / "report.md").is_file(),
    }


def newest_run_hint() -> str:
    """Two lines for ``./run.sh main``: the newest pre-registered run's folder and state, its command."""
    run = newest_preregistered_run()
    if run is None:
        return "  (no pre-registered run is committed)"
    state = "finished: see its report.md" if run["finished"] else "under way: its units are committed as they finish"
    return f"  ({run['folder']}, {state})\n  .venv/bin/{run['command']}   # resumable"
