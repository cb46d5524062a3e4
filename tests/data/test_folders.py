"""The writers' own folders: what is never deleted, swaps into a mount point, and stale staging after a kill.

advcurio-collect stages episodes in ``<root>.partial`` and both writers build in ``<root>.building``
and park the previous dataset in ``<root>.old``. These tests check that a folder at one of those paths
that the tool did not make is refused and kept, that ``--root`` may be a mount point (which cannot
be renamed) or a path with ``..``, and that a finished dataset next to the staging folder a killed
cleanup left behind is recognised.
"""

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_advcurio.data.collect import CollectionError, CollectionSpec, collect, prepare
from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.sim.env import BinArmEnv

REPO_ID = "local/folders"
STEPS = 3


def spec(seed: int = 1) -> CollectionSpec:
    return CollectionSpec("A", "random", seed, (48, 64), False, STEPS, True, REPO_ID)


@pytest.fixture(scope="module")
def env():
    e = BinArmEnv("A", episode_length=STEPS)
    yield e
    e.close()


def run_collect(env, root: Path, episodes: int, resume: bool = False) -> dict:
    return collect(env, RandomPolicy(1), spec(), root, episodes, resume=resume, progress=False)


def actions(root: Path) -> np.ndarray:
    ds = LeRobotDataset(REPO_ID, root=root, video_backend="pyav")
    return np.stack([ds.hf_dataset[i]["action"].numpy() for i in range(len(ds.hf_dataset))])


def fake_dataset(root: Path) -> None:
    """Enough of a dataset for the writers' checks (meta/info.json)."""
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps({"total_episodes": 1, "features": {}}))


def keep(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "IMPORTANT.txt").write_text("keep")
    return folder / "IMPORTANT.txt"


# ----------------------------------------------------------------------------------------------
# folders the tool did not make are never deleted


@pytest.mark.parametrize(
    "suffix,dataset_at_root,resume",
    [
        (".old", True, False),  # the run refuses (dataset exists), but used to delete .old first
        (".old", True, True),
        (".partial", False, True),  # a .partial without episodes used to be dropped on resume
        (".building", False, False),
    ],
)
def test_collect_never_deletes_a_folder_it_did_not_make(tmp_path, suffix, dataset_at_root, resume):
    root = tmp_path / "ds"
    if dataset_at_root:
        fake_dataset(root)
    precious = keep(tmp_path / f"ds{suffix}")
    with pytest.raises(CollectionError, match=rf"ds\{suffix} is in the way .* not made by lerobot-advcurio"):
        prepare(root, spec(), 2, resume=resume)
    assert precious.read_text() == "keep"


@pytest.mark.parametrize("suffix", [".old", ".building"])
def test_convert_never_deletes_a_folder_it_did_not_make(tmp_path, suffix):
    from lerobot_advcurio.data.robonet import ConversionError, ConvertSpec, prepare as convert_prepare

    src = tmp_path / "src"
    src.mkdir()
    (src / "traj.hdf5").write_bytes(b"")  # prepare only lists the files
    root = tmp_path / "ds"
    precious = keep(tmp_path / f"ds{suffix}")
    with pytest.raises(ConversionError, match=r"not made by lerobot-advcurio"):
        convert_prepare(src, root, REPO_ID, ConvertSpec())
    assert precious.read_text() == "keep"


# ----------------------------------------------------------------------------------------------
# --root as a mount point, or with ".."


def pretend_mount_point(monkeypatch, root: Path, detected: bool) -> None:
    """``root`` cannot be renamed (EBUSY, as a mount point); ``detected``: os.path.ismount says so."""
    real_replace, real_ismount = os.replace, os.path.ismount
    target = root.resolve()

    def replace(src, dst, *a, **k):
        if Path(src).resolve() == target:
            raise OSError(errno.EBUSY, "Device or resource busy", str(src))
        return real_replace(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)
    if detected:
        monkeypatch.setattr(os.path, "ismount", lambda p: Path(p).resolve() == target or real_ismount(p))


@pytest.mark.parametrize("detected", [True, False], ids=["ismount", "rename-fails"])
def test_collect_into_a_mount_point_builds_and_extends(env, tmp_path, monkeypatch, detected):
    reference = tmp_path / "reference"
    run_collect(env, reference, 2)
    mount = tmp_path / "volume"
    mount.mkdir()
    pretend_mount_point(monkeypatch, mount, detected)
    run_collect(env, mount, 1)
    summary = run_collect(env, mount, 2, resume=True)  # extending swaps the contents again
    assert summary["episodes"] == 2 and summary["new_episodes"] == 1
    assert np.array_equal(actions(mount), actions(reference))
    assert sorted(p.name for p in mount.iterdir()) == sorted(p.name for p in reference.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reference", "volume"]  # nothing left beside


def test_convert_into_a_mount_point_and_through_dotdot(tmp_path, monkeypatch):
    from test_robonet import write_robonet

    from lerobot_advcurio.data.robonet import ConvertSpec, convert

    src = tmp_path / "src"
    src.mkdir()
    write_robonet(src / "a.hdf5", T=4, encoding="jpg", image_format="RGB", adim=4)
    cspec = ConvertSpec(video=False)
    out = convert(src, tmp_path / "a" / "sub" / "..", REPO_ID, cspec, progress=False)
    assert Path(out["root"]) == tmp_path / "a" and (tmp_path / "a" / "meta" / "info.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "src"]

    mount = tmp_path / "volume"
    mount.mkdir()
    pretend_mount_point(monkeypatch, mount, detected=True)
    convert(src, mount, REPO_ID, cspec, progress=False)
    convert(src, mount, REPO_ID, cspec, overwrite=True, progress=False)
    assert sorted(p.name for p in mount.iterdir()) == sorted(p.name for p in (tmp_path / "a").iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "src", "volume"]


def test_convert_root_dot_is_the_current_folder(tmp_path, monkeypatch):
    from test_robonet import write_robonet

    from lerobot_advcurio.data.robonet import ConvertSpec, convert

    src = tmp_path / "src"
    src.mkdir()
    write_robonet(src / "a.hdf5", T=4, encoding="jpg", image_format="RGB", adim=4)
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    convert(src, Path("."), REPO_ID, ConvertSpec(video=False), progress=False)
    assert (here / "meta" / "info.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["here", "src"]


def test_a_killed_contents_swap_is_finished_by_the_next_run(env, tmp_path, monkeypatch):
    from lerobot_advcurio.data import folders

    reference = tmp_path / "reference"
    run_collect(env, reference, 2)
    mount = tmp_path / "volume"
    mount.mkdir()
    pretend_mount_point(monkeypatch, mount, detected=True)
    run_collect(env, mount, 1)
    real_move, moved = folders._move, []

    def dying_move(src, dst):  # the kill comes after the first new entry is in place
        if moved:
            raise KeyboardInterrupt
        moved.append(real_move(src, dst))

    monkeypatch.setattr(folders, "_move", dying_move)
    with pytest.raises(KeyboardInterrupt):
        run_collect(env, mount, 2, resume=True)
    monkeypatch.setattr(folders, "_move", real_move)
    assert (mount / ".advcurio-old").is_dir() and moved  # killed half way through the swap
    assert run_collect(env, mount, 2, resume=True)["up_to_date"]  # the swap is finished, nothing rebuilt
    assert np.array_equal(actions(mount), actions(reference))
    assert sorted(p.name for p in mount.iterdir()) == sorted(p.name for p in reference.iterdir())


# ----------------------------------------------------------------------------------------------
# a finished dataset plus stale staging


def test_finished_dataset_with_staging_left_by_a_killed_cleanup_resumes(env, tmp_path):
    root = tmp_path / "ds"
    run_collect(env, root, 2)
    before = actions(root)
    # the kill came while the staging folder was being deleted: an episode left, the manifest gone
    staging = tmp_path / "ds.partial"
    staging.mkdir()
    (staging / ".advcurio-owned").write_text('{"tool": "lerobot-advcurio", "role": "staging"}\n')
    np.savez(staging / "ep_000001.npz", action=np.zeros((STEPS, 5), np.float32))
    assert run_collect(env, root, 2, resume=True)["up_to_date"]
    assert not staging.exists()
    assert np.array_equal(actions(root), before)


def test_a_kill_while_deleting_the_staging_folder_leaves_a_resumable_state(env, tmp_path, monkeypatch):
    from lerobot_advcurio.data import folders

    root = tmp_path / "ds"
    real_delete, deleted = folders._delete, []

    def dying_delete(entry):
        if entry.parent.name == "ds.partial" and deleted:
            raise KeyboardInterrupt
        deleted.append(real_delete(entry))

    monkeypatch.setattr(folders, "_delete", dying_delete)
    with pytest.raises(KeyboardInterrupt):
        run_collect(env, root, 2)
    monkeypatch.setattr(folders, "_delete", real_delete)
    assert (tmp_path / "ds.partial").exists() and (root / "meta" / "info.json").is_file()
    assert run_collect(env, root, 2, resume=True)["up_to_date"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_experiment_collect_stage_cleans_stale_staging(tmp_path):
    from lerobot_advcurio.experiments.transfer.experiment import Experiment, ExperimentConfig
    from lerobot_advcurio.experiments.transfer.stages.collection import collect

    exp = Experiment(ExperimentConfig(preset="tiny", output_dir=str(tmp_path / "exp"), progress=False))
    first = collect(exp, "b_control", "B", "random", 1, first_episode_seed=5)
    staging = Path(first["root"] + ".partial")
    staging.mkdir()
    (staging / ".advcurio-owned").write_text('{"tool": "lerobot-advcurio", "role": "staging"}\n')
    np.savez(staging / "ep_000000.npz", action=np.zeros((2, 5), np.float32))
    again = collect(exp, "b_control", "B", "random", 1, first_episode_seed=5)
    assert again["episodes"] == 1 and not staging.exists()
