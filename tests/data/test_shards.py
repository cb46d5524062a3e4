"""A collection in shards, joined by LeRobot's aggregation, equals one collection of the same seeds;
shards of different collections are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_advcurio.cli import collect as collect_cli
from lerobot_advcurio.data.shards import parse_shard

BASE = ["--domain=A", "--episodes=5", "--seed=7", "--episode_length=5", "--video=false", "--progress=false"]


def _collect(capsys, *args) -> tuple[int, str]:
    code = 0
    try:
        collect_cli.main([*BASE, *args])
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err.strip()


def _columns(root, repo_id):
    ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    table = ds.hf_dataset.with_format("numpy")
    cols = {k: np.asarray(table[k]) for k in ("action", "observation.state", "episode_index", "frame_index")}
    cols["frames"] = np.stack([np.asarray(ds[i]["observation.images.top"]) for i in range(len(ds))])
    return cols


def test_the_blocks_of_a_collection():
    assert [parse_shard(f"{i}/2", 5)[2:] for i in range(2)] == [(0, 2), (2, 3)]
    assert [parse_shard(f"{i}/3", 9)[2:] for i in range(3)] == [(0, 3), (3, 3), (6, 3)]
    for bad in ("2/2", "1", "a/b", "0/0", "0/6"):
        with pytest.raises(ValueError, match="--shard"):
            parse_shard(bad, 5)


@pytest.mark.slow
def test_two_merged_shards_equal_one_collection_and_other_collections_are_refused(tmp_path, capsys):
    whole, merged = tmp_path / "whole", tmp_path / "merged"
    shards = [tmp_path / f"shard{i}" for i in range(2)]
    assert _collect(capsys, "--repo_id=local/whole", f"--root={whole}") == (0, "")
    for i, root in enumerate(shards):
        assert _collect(capsys, f"--shard={i}/2", f"--repo_id=local/shard{i}", f"--root={root}")[0] == 0
    code, err = _collect(
        capsys,
        "--merge_shards=[" + ",".join(map(str, reversed(shards))) + "]",
        "--repo_id=local/merged",
        f"--root={merged}",
    )
    assert code == 0, err
    a, b = _columns(whole, "local/whole"), _columns(merged, "local/merged")
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    record = json.loads((merged / "meta" / "advcurio_collection.json").read_text())
    assert record["spec"]["seed"] == 7 and record["made_with"]["episode_seeds"] == [7, 11]
    assert "7 + i" in (merged / "README.md").read_text()  # its card describes the whole collection
    # a shard of another collection (another seed) is refused, in one line, and nothing is written
    other = tmp_path / "other"
    assert _collect(capsys, "--shard=1/2", "--seed=8", "--repo_id=local/other", f"--root={other}")[0] == 0
    code, err = _collect(
        capsys, f"--merge_shards=[{shards[0]},{other}]", "--repo_id=local/bad", f"--root={tmp_path / 'bad'}"
    )
    assert code == 2 and "other settings" in err and "\n" not in err, err
    assert not (tmp_path / "bad").exists() and not (tmp_path / "bad.building").exists()
    code, err = _collect(capsys, f"--merge_shards=[{shards[0]}]", f"--root={tmp_path / 'bad'}")
    assert code == 2 and "two or more" in err
