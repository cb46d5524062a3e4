"""The dataset card: written beside every collected dataset from the collection's own record, the same
card a push uploads, every planner setting resolved, and no local path in it."""

from __future__ import annotations

import json

import pytest
from fixture_paths import TINY_CHECKPOINT
from lerobot.datasets.utils import create_lerobot_dataset_card

from lerobot_advcurio.cli import collect as collect_cli
from lerobot_advcurio.data.card import CITATION, PAPER, read_made_with


def _walk(obj, path="made_with"):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _walk(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _walk(v, f"{path}[{i}]")
    else:
        yield path, obj


@pytest.fixture(scope="module")
def curious(tmp_path_factory):
    root = tmp_path_factory.mktemp("card") / "curious"
    args = [
        "--domain=B",
        "--policy=curious",
        f"--policy_path={TINY_CHECKPOINT}",
        "--cem_samples=8",
        "--episodes=2",
        "--episode_length=6",
        "--seed=40",
        "--repo_id=someone/curious_test",
        f"--root={root}",
        "--tags=[pushing,test]",
        "--task=push the objects around",
        "--progress=false",
    ]
    collect_cli.main(args)
    return root, args


def test_the_card_says_how_where_and_with_what_the_data_were_made(curious):
    root, _ = curious
    made = read_made_with(root)
    config = json.loads((TINY_CHECKPOINT / "config.json").read_text())
    assert made["kind"] == "curious" and made["source"] == {"sim_domain": "B", "robot_type": "advcurio_baxter_sim"}
    assert made["planner"]["cem_samples"] == 8  # the command's override
    assert made["planner"]["cem_iterations"] == config["cem_iterations"] or config["cem_iterations"] is None
    assert made["planner"]["horizon"] == config["horizon"]
    assert made["planner"]["replan_interval"] == config["replan_interval"]
    assert made["episode_seeds"] == [40, 41] and made["episodes"] == 2
    assert made["checkpoint"].startswith("sha256:")
    unresolved = [path for path, value in _walk(made) if value is None]
    assert not unresolved, f"settings left unresolved in the record: {unresolved}"
    spec = json.loads((root / "meta" / "advcurio_collection.json").read_text())["spec"]
    assert "None" not in spec["policy"], spec["policy"]  # the resume key names the resolved budget too

    card = (root / "README.md").read_text()
    p = made["planner"]
    assert f"{p['cem_samples']} samples x {p['cem_iterations']} iterations, {p['cem_elites']} elites" in card
    assert f"horizon {p['horizon']}, replanning every {p['replan_interval']} steps" in card
    assert made["checkpoint"] in card and "domain B" in card and "seeded 40 to 41" in card
    assert "Task text of the frames:** `push the objects around`" in card
    assert f"objective `{p['objective']}`" not in card and f"`{p['objective']}` objective" in card
    for tag in ("LeRobot", "advcurio", "curiosity", "advcurio-sim", "pushing", "test"):
        assert f"- {tag}\n" in card, tag
    assert PAPER in card and CITATION.splitlines()[0] in card
    assert "[More Information Needed]" not in card
    assert str(root.parent) not in card and str(TINY_CHECKPOINT) not in card  # no local path
    assert str(TINY_CHECKPOINT) not in json.dumps(made)


def test_a_push_uploads_the_card_written_beside_the_dataset(curious, monkeypatch):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, args = curious
    pushed = {}

    def fake_push(self, **kwargs):  # what LeRobot's push would turn into the Hub card
        pushed.update(kwargs)

    monkeypatch.setattr(LeRobotDataset, "push_to_hub", fake_push)
    cfg = collect_cli.parse(collect_cli.CollectConfig, "advcurio-collect", [*args, "--private=true"])
    collect_cli.push("someone/curious_test", root, cfg)
    assert pushed.pop("private") is True
    ds = LeRobotDataset("someone/curious_test", root=root, video_backend="pyav")
    hub_card = str(create_lerobot_dataset_card(dataset_info=ds.meta.info, repo_id="someone/curious_test", **pushed))
    assert hub_card == (root / "README.md").read_text()


def test_no_empty_images_folder_is_left(curious):
    root, _ = curious
    assert not (root / "images").exists() or any(p.is_file() for p in (root / "images").rglob("*"))


def test_the_task_flag_sets_the_frames_task(curious):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _ = curious
    ds = LeRobotDataset("someone/curious_test", root=root, video_backend="pyav")
    assert list(ds.meta.tasks.index) == ["push the objects around"]
    assert ds[0]["task"] == "push the objects around"
