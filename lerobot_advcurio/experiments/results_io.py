"""Small helpers shared by the experiment pipelines: atomic JSON files, mean ± standard error, and
the generated blocks of the README."""

from __future__ import annotations

import json
import math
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
