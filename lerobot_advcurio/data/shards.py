"""A collection in shards: each worker (or robot) collects a contiguous block of the episodes, and
LeRobot's ``aggregate_datasets`` joins the blocks into the dataset one collection would have made.

``advcurio-collect --episodes=E --seed=S --shard=I/N`` collects episodes ``[I*E//N, (I+1)*E//N)``
of the collection (episode ``i`` seeded ``S + i``, as always) and records the shard in
``made_with.shard``. :func:`merge_shards` checks that the shards are the ``N`` blocks of one
collection with the same settings, joins them in order with LeRobot's aggregation (into a build
folder, swapped into place: nothing half-written) and writes the merged dataset's record and card.
Episode ``k`` of the merged dataset is episode ``k`` of the single collection.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

SHARD = re.compile(r"^\s*(\d+)\s*/\s*(\d+)\s*$")


def parse_shard(text: str, episodes: int) -> tuple[int, int, int, int]:
    """``"I/N"`` and the collection's episode count -> (index, count of shards, first episode,
    episodes of this shard); ValueError naming the fix."""
    m = SHARD.match(text or "")
    if not m:
        raise ValueError(f"--shard must be I/N (shard I of N, counting from 0), got {text!r}")
    index, count = int(m.group(1)), int(m.group(2))
    if count < 1 or not 0 <= index < count:
        raise ValueError(f"--shard={text}: I must be in 0..N-1 and N >= 1")
    if count > episodes:
        raise ValueError(f"--shard={text}: {count} shards of {episodes} episodes leave some empty; use N <= --episodes")
    first, last = index * episodes // count, (index + 1) * episodes // count
    return index, count, first, last - first


def _record(root: Path) -> dict:
    from lerobot_advcurio.data.collect import SPEC_FILE, CollectionError

    path = Path(root) / SPEC_FILE
    if not path.is_file():
        raise CollectionError(f"{root} is not a dataset collected by advcurio-collect (no {SPEC_FILE})")
    return json.loads(path.read_text())


def check_shards(roots: list[Path]) -> list[tuple[Path, dict]]:
    """The shards of one collection, in episode order, or CollectionError naming what differs."""
    from lerobot_advcurio.data.collect import CollectionError

    if len(roots) < 2:
        raise CollectionError("--merge_shards needs two or more shard folders")
    recs = [(Path(r), _record(r)) for r in roots]
    for root, rec in recs:
        if "shard" not in rec.get("made_with", {}):
            raise CollectionError(f"{root} is not a shard (collected without --shard)")
    recs.sort(key=lambda x: x[1]["made_with"]["shard"]["index"])
    first = recs[0][1]
    of = first["made_with"]["shard"]["of"]
    if [r["made_with"]["shard"]["index"] for _, r in recs] != list(range(of)):
        got = [r["made_with"]["shard"]["index"] for _, r in recs]
        raise CollectionError(f"shards {got} of {of} given; merge all {of} shards of the collection, each once")

    def settings(rec: dict) -> dict:  # what every shard of one collection shares
        spec = {k: v for k, v in rec["spec"].items() if k not in ("seed", "repo_id")}
        made = {k: v for k, v in rec["made_with"].items() if k not in ("shard", "episodes", "episode_seeds")}
        made.pop("action_bounds", None)
        shard = rec["made_with"]["shard"]
        collection = {k: shard[k] for k in ("of", "collection_seed", "collection_episodes")}
        return {"spec": spec, "made_with": made, "collection": collection}

    for root, rec in recs[1:]:
        a, b = settings(first), settings(rec)
        if a != b:
            diff = sorted(
                f"{part}.{k}" for part in a for k in set(a[part]) | set(b[part]) if a[part].get(k) != b[part].get(k)
            )
            raise CollectionError(
                f"{root} was collected with other settings than {recs[0][0]} ({', '.join(diff)}); "
                "merge shards of one collection only"
            )
    for root, rec in recs:  # each holds its own block, seeded as in the whole collection
        s = rec["made_with"]["shard"]
        block = parse_shard(f"{s['index']}/{s['of']}", s["collection_episodes"])
        if rec["spec"]["seed"] != s["collection_seed"] + block[2] or rec["made_with"]["episodes"] != block[3]:
            raise CollectionError(f"{root} does not hold shard {s['index']}/{s['of']}'s episodes; collect it again")
    if first["spec"].get("heldout_annotations"):
        raise CollectionError("shards with --heldout_annotations cannot be merged (their annotation files are not)")
    return recs


def merge_shards(roots: list[str | Path], repo_id: str, root: str | Path) -> dict:
    """Join the shards at ``roots`` into the dataset ``repo_id`` at ``root`` (which must not exist)."""
    from lerobot.datasets.aggregate import aggregate_datasets

    from lerobot_advcurio.data.card import record_made_with
    from lerobot_advcurio.data.collect import SPEC_FILE, CollectionError, build_from_staging
    from lerobot_advcurio.data.folders import layout

    recs = check_shards([Path(r) for r in roots])
    root = Path(root).resolve()
    if root.exists():
        raise CollectionError(f"--root {root} exists; merge into a new folder")
    shard = recs[0][1]["made_with"]["shard"]
    lay = layout(root)

    def write(building: Path) -> dict:
        aggregate_datasets(
            repo_ids=[rec["spec"]["repo_id"] for _, rec in recs],
            aggr_repo_id=repo_id,
            roots=[r for r, _ in recs],
            aggr_root=building,
        )
        spec = {**recs[0][1]["spec"], "seed": shard["collection_seed"], "repo_id": repo_id}
        (building / SPEC_FILE).write_text(json.dumps({"spec": spec}, indent=2))
        return {}

    build_from_staging(lay, write)  # a marked build folder, swapped into place when complete
    episodes = shard["collection_episodes"]
    made = {k: v for k, v in recs[0][1]["made_with"].items() if k not in ("shard", "action_bounds")}
    made.update(
        episodes=episodes,
        episode_seeds=[shard["collection_seed"], shard["collection_seed"] + episodes - 1],
        merged_from=f"{len(recs)} shards",
    )
    record_made_with(root, made)
    return {"root": str(root), "repo_id": repo_id, "episodes": episodes, "shards": len(recs)}
