"""Stored copies of the tiny and quick experiments' metrics.json (``tests/fixtures/metrics``), and the
comparison that keeps a refactor honest: the same metrics, byte for byte apart from timings and the
output folder's path, on the machine class the copy was made on.

Where the machine differs (another CPU class, torch version, thread count or planning precision),
floats may differ in their last bits and training amplifies that, so the comparison checks the
shape instead: the same keys, lengths, types and non-numeric values, finite where the copy is.

    python tests/reference_metrics.py run NAME OUT        # run experiment NAME into OUT (a new folder)
    python tests/reference_metrics.py store NAME OUT      # store OUT/metrics.json as NAME's copy
    python tests/reference_metrics.py compare NAME OUT    # compare OUT/metrics.json with NAME's copy

NAME: ``tiny`` (four arms), ``tiny_decisive`` (seeds 0 and 1, as test_decisive runs it) or
``quick_decisive`` (what ``./run.sh main`` runs).
"""

from __future__ import annotations

import json
import math
import platform
import sys
from pathlib import Path

STORE = Path(__file__).resolve().parent / "fixtures" / "metrics"
# the experiments a copy exists for: (preset, design, seeds)
EXPERIMENTS = {
    "tiny": ("tiny", "arms", None),
    "tiny_decisive": ("tiny", "decisive", [0, 1]),
    "quick_decisive": ("quick", "decisive", None),
}
TIMING_KEYS = {
    "timings_s",
    "seconds",
    "collect_s",
    "planning_s",
    "planning_s_per_replan",
    "refit_s",
    "refit_seconds",
    "stage_seconds_total",
}
NOT_SHAPE = {"verdict", "decision", "sanity_verdict"}  # strings that follow the numbers
# search logs whose length follows the numbers (the control calibration stops at the first candidate in
# its band): on another machine class only their entries' shapes are compared
LENGTH_FOLLOWS_NUMBERS = {"candidates"}


def config(name: str, out: Path):
    from lerobot_advcurio.experiments.transfer.experiment import ExperimentConfig

    preset, design, seeds = EXPERIMENTS[name]
    return ExperimentConfig(preset=preset, design=design, seeds=seeds, output_dir=str(out), progress=False)


def run(name: str, out: Path) -> Path:
    from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment
    from lerobot_advcurio.experiments.transfer.experiment import Experiment

    cfg = config(name, out)
    (DecisiveExperiment if cfg.design == "decisive" else Experiment)(cfg).run()
    return out / "metrics.json"


def fingerprint(name: str) -> dict:
    """What decides experiment ``name``'s floats besides the code: CPU, torch, threads, and the
    planning precision (the preset's, or what the CPU picks where the preset leaves it open)."""
    import torch

    from lerobot_advcurio.experiments.transfer.presets import EXPERIMENT_PRESETS
    from lerobot_advcurio.policy.configuration_advcurio import auto_cpu_bf16

    preset_bf16 = EXPERIMENT_PRESETS[EXPERIMENTS[name][0]].cem_bf16
    cpu, flags = platform.processor(), []
    try:
        info = Path("/proc/cpuinfo").read_text()
        cpu = next(line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name"))
        have = set(next(line for line in info.splitlines() if line.startswith("flags")).split(":", 1)[1].split())
        flags = sorted(have & {"avx2", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16", "avx_vnni"})
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "flags": flags,
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "cem_bf16": auto_cpu_bf16() if preset_bf16 is None else preset_bf16,
    }


def normalise(obj, out: str):
    """``obj`` without timings, with the output folder's path as ``<out>``."""
    if isinstance(obj, dict):
        return {k: normalise(v, out) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [normalise(v, out) for v in obj]
    if isinstance(obj, str):
        return obj.replace(out, "<out>")
    return obj


def shape_differences(stored, got, where: str = "metrics") -> list[str]:
    """Where ``got`` has another shape than ``stored`` (keys, lengths, types, non-numeric values)."""
    if isinstance(stored, bool) or isinstance(got, bool):
        return [] if type(stored) is type(got) else [f"{where}: {stored!r} vs {got!r}"]
    if isinstance(stored, (int, float)) and isinstance(got, (int, float)):
        if isinstance(stored, float) and math.isfinite(stored) and not math.isfinite(got):
            return [f"{where}: {got} where the copy has {stored}"]
        return []
    if type(stored) is not type(got) and not (stored is None or got is None):
        return [f"{where}: {type(stored).__name__} vs {type(got).__name__}"]
    if isinstance(stored, dict):
        if set(stored) != set(got):
            return [f"{where}: keys {sorted(set(stored) ^ set(got))} differ"]
        return [d for k in stored for d in shape_differences(stored[k], got[k], f"{where}.{k}")]
    if isinstance(stored, list):
        if where.rsplit(".", 1)[-1] in LENGTH_FOLLOWS_NUMBERS and stored and got:
            return [d for item in got for d in shape_differences(stored[0], item, f"{where}[*]")]
        if len(stored) != len(got):
            return [f"{where}: {len(stored)} items vs {len(got)}"]
        return [
            d
            for i, (a, b) in enumerate(zip(stored, got, strict=True))
            for d in shape_differences(a, b, f"{where}[{i}]")
        ]
    if isinstance(stored, str) and where.rsplit(".", 1)[-1] not in NOT_SHAPE and stored != got:
        return [f"{where}: {stored!r} vs {got!r}"]
    return []


def store(name: str, out: Path) -> Path:
    metrics = normalise(json.loads((out / "metrics.json").read_text()), str(out))
    STORE.mkdir(parents=True, exist_ok=True)
    path = STORE / f"{name}.json"
    path.write_text(json.dumps({"fingerprint": fingerprint(name), "metrics": metrics}, indent=1, sort_keys=True) + "\n")
    return path


def compare(name: str, out: Path) -> tuple[str, list[str]]:
    """``("exact", differences)`` on the copy's machine class, else ``("shape", differences)``."""
    copy = json.loads((STORE / f"{name}.json").read_text())
    copy["metrics"] = normalise(copy["metrics"], "<out>")  # timing keys added since the copy was made
    got = normalise(json.loads((Path(out) / "metrics.json").read_text()), str(out))
    if copy["fingerprint"] == fingerprint(name):
        a = json.dumps(copy["metrics"], indent=1, sort_keys=True).splitlines()
        b = json.dumps(got, indent=1, sort_keys=True).splitlines()
        return "exact", [f"copy: {x.strip()}  now: {y.strip()}" for x, y in zip(a, b, strict=False) if x != y][:20] + (
            [f"{len(a)} lines vs {len(b)}"] if len(a) != len(b) else []
        )
    return "shape", shape_differences(copy["metrics"], got)


if __name__ == "__main__":
    command, name, folder = sys.argv[1:4]
    if command == "run":
        print(run(name, Path(folder)))
    elif command == "store":
        print(store(name, Path(folder)))
    else:
        mode, differences = compare(name, Path(folder))
        print(f"{mode}: {len(differences)} differences", *differences, sep="\n")
        sys.exit(1 if differences else 0)
