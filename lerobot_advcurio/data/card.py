"""The dataset card of a collected dataset: LeRobot's card, filled from the collection's own record.

A collection records what made it in ``meta/advcurio_collection.json``: under ``spec`` what a resume
must match, under ``made_with`` how the data were made (random or curious, the checkpoint by its
content id and the dataset it was trained on, the resolved CEM budget and objective, the sim domain
or the env and its settings, the episode seeds, the plugin and LeRobot versions, the action-bounds
counts). :func:`write_card` renders that record into ``README.md`` beside the dataset with LeRobot's
own ``create_lerobot_dataset_card``; :func:`card_arguments` gives ``push_to_hub`` the same
arguments, so the card on the Hub is the local one. Nothing in either holds a local path.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

CARD_FILE = "README.md"
LICENSE = "apache-2.0"
PAPER = "https://arxiv.org/abs/2003.06082"
CITATION = """@article{bucher2020adversarial,
  title   = {An Adversarial Objective for Scalable Exploration},
  author  = {Bucher, Bernadette and Schmeckpeper, Karl and Matni, Nikolai and Daniilidis, Kostas},
  journal = {arXiv preprint arXiv:2003.06082},
  year    = {2020}
}"""
BASE_TAGS = ("advcurio",)  # LeRobot adds its own "LeRobot"


def tags(made_with: dict, extra: list[str] | tuple[str, ...] = ()) -> list[str]:
    """The card's tags (after LeRobot's own): ``advcurio``, ``curiosity`` for curious data, the env
    or the sim, then ``extra``."""
    out = list(BASE_TAGS)
    if made_with.get("kind") == "curious":
        out.append("curiosity")
    source = made_with.get("source", {})
    out.append(source.get("env_type") or "advcurio-sim")
    out += [t for t in extra if t not in out]
    return out


def description(made_with: dict) -> str:
    """The card's description, one bullet per fact of the record."""
    kind = made_with.get("kind", "?")
    source = made_with.get("source", {})
    where = (
        f"the LeRobot env `{source['env_type']}` (settings: `{json.dumps(source.get('env', {}), sort_keys=True)}`)"
        if source.get("env_type")
        else f"the lerobot-advcurio bin-arm simulator, domain {source.get('sim_domain')} "
        f"(robot type `{source.get('robot_type')}`)"
    )
    lines = [
        f"Robot data collected with lerobot-advcurio (the LeRobot plugin `lerobot_policy_advcurio`) "
        f"{made_with.get('plugin_version')} on LeRobot {made_with.get('lerobot_version')}: "
        f"{made_with.get('episodes')} episodes of up to {made_with.get('episode_length')} steps from {where}.",
        "",
    ]
    if kind == "curious":
        p = made_with["planner"]
        lines += [
            "- **How:** curious. Each action chunk was chosen by a cross-entropy-method planner to maximise the "
            f"`{p['objective']}` objective: the actions whose futures, predicted by the checkpoint's video model, "
            "its discriminator finds least realistic (adversarial curiosity, Bucher et al.).",
            f"- **Checkpoint:** `{made_with.get('checkpoint')}` (content id of its config and weights), trained on "
            f"`{made_with.get('trained_on')}`.",
            f"- **Planner:** {p['cem_samples']} samples x {p['cem_iterations']} iterations, {p['cem_elites']} elites, "
            f"horizon {p['horizon']}, replanning every {p['replan_interval']} steps.",
        ]
    elif kind == "random":
        lines.append(f"- **How:** random actions ({made_with.get('random_actions')}).")
    else:
        lines.append(f"- **How:** `{kind}` (a scripted policy reading the simulator's object poses).")
    if "tasks" in made_with:
        texts = ", ".join(f"`{t}`" if t else "(empty)" for t in made_with["tasks"])
        lines.append(f"- **Task text of the frames:** {texts}.")
    first, last = made_with.get("episode_seeds", [None, None])
    lines.append(f"- **Seeds:** episode i is seeded with {first} + i (episodes seeded {first} to {last}).")
    bounds = made_with.get("action_bounds", {})
    if bounds:
        lines.append(
            f"- **Action bounds** (the env's action space; episodes the last run wrote): "
            f"{bounds.get('outside', 'not counted')} commanded actions outside them, "
            f"{bounds.get('at_bounds', 'not counted')} exactly on them (clipped onto the edge)."
        )
    return "\n".join(lines)


def card_arguments(made_with: dict, extra_tags: list[str] | tuple[str, ...] = ()) -> dict:
    """What ``LeRobotDataset.push_to_hub`` and ``create_lerobot_dataset_card`` take to make the card."""
    return {
        "tags": tags(made_with, extra_tags),
        "license": LICENSE,
        "dataset_description": description(made_with),
        "url": PAPER,
        "paper": PAPER,
        "citation_bibtex": CITATION,
    }


def apply_cem_overrides(config, samples: int | None, iterations: int | None) -> None:
    """A command's ``--cem_samples`` / ``--cem_iterations`` on a loaded advcurio config."""
    if samples is not None:
        config.cem_samples = samples
        config.cem_elites = min(config.cem_elites, samples)
    if iterations is not None:
        config.cem_iterations = iterations


def planner_settings(policy_path: str | Path, samples: int | None = None, iterations: int | None = None) -> dict:
    """Every setting the curious planner uses, resolved: the checkpoint's, then the overrides."""
    from lerobot.configs.policies import PreTrainedConfig

    config = PreTrainedConfig.from_pretrained(policy_path)
    apply_cem_overrides(config, samples, iterations)
    return {
        "objective": config.planning_objective,
        "cem_samples": config.cem_samples,
        "cem_iterations": config.cem_iterations,
        "cem_elites": config.cem_elites,
        "horizon": config.horizon,
        "replan_interval": config.replan_interval,
        "action_repeat": config.action_repeat,
    }


def collection_record(
    kind: str,
    *,
    episodes: int,
    episode_length: int,
    seed: int,
    summary: dict,
    sim_domain: str | None = None,
    env: tuple[str, dict] | None = None,
    policy_path: str | Path | None = None,
    cem: tuple[int | None, int | None] = (None, None),
) -> dict:
    """How a dataset was made (its record's ``made_with``): every setting resolved, no local path.
    ``env``: the env type and its settings, for env data; else ``sim_domain``."""
    from importlib.metadata import version

    record: dict = {
        "kind": kind,
        "episodes": episodes,
        "episode_length": episode_length,
        "episode_seeds": [seed, seed + episodes - 1],
        "plugin_version": version("lerobot_policy_advcurio"),
        "lerobot_version": version("lerobot"),
    }
    if env is not None:
        record["source"] = {"env_type": env[0], "env": {k: _no_local_path(v) for k, v in env[1].items()}}
        if kind == "random":
            record["random_actions"] = "uniform in the env's action bounds"
    else:
        from lerobot_advcurio.sim.domains import get_domain

        record["source"] = {"sim_domain": sim_domain, "robot_type": get_domain(sim_domain).robot_type}
        if kind == "random":
            record["random_actions"] = "RoboNet's Gaussian end-effector deltas, with autograsp"
    if kind == "curious":
        from lerobot_advcurio.data.collect import checkpoint_id

        record["checkpoint"] = checkpoint_id(policy_path)
        record["trained_on"] = _trained_on(Path(policy_path))
        record["planner"] = planner_settings(policy_path, *cem)
    counts = {
        k: summary[key]
        for k, key in (("outside", "actions_outside_bounds"), ("at_bounds", "actions_at_bounds"))
        if key in summary
    }
    if counts:
        record["action_bounds"] = counts
    return record


def _no_local_path(value):
    """An env setting as the card may publish it: a local path becomes ``<local path>``."""
    if isinstance(value, str) and (value.startswith(("/", "~")) or os.getcwd() in value):
        return "<local path>"
    return value


def _trained_on(checkpoint: Path) -> str:
    """The repo id of the dataset the checkpoint was trained on, from its ``train_config.json``."""
    try:
        return str(json.loads((checkpoint / "train_config.json").read_text())["dataset"]["repo_id"])
    except (OSError, ValueError, KeyError, TypeError):
        return "unknown (the checkpoint has no train_config.json naming its dataset)"


def read_made_with(root: Path) -> dict:
    from lerobot_advcurio.data.collect import SPEC_FILE

    record = json.loads((Path(root) / SPEC_FILE).read_text())
    return record.get("made_with", {})


def record_made_with(root: Path, made_with: dict) -> None:
    """Add ``made_with`` to the dataset's collection record (atomically: whole or as before)."""
    from lerobot_advcurio.data.collect import SPEC_FILE

    path = Path(root) / SPEC_FILE
    record = json.loads(path.read_text())
    record["made_with"] = made_with
    _write_atomic(path, json.dumps(record, indent=2))


def dataset_card_arguments(root: Path, repo_id: str, extra_tags: list[str] | tuple[str, ...] = ()) -> tuple:
    """LeRobot's metadata of the dataset at ``root`` and the card's arguments from its record (with
    the task texts the frames record): what both the local card and a push use."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    made_with = read_made_with(root)
    if meta.tasks is not None:
        made_with = {**made_with, "tasks": [str(t) for t in meta.tasks.index]}
    return meta, card_arguments(made_with, extra_tags)


def render_card(root: Path, repo_id: str, extra_tags: list[str] | tuple[str, ...] = ()) -> str:
    """The card text for the dataset at ``root``, from its record and LeRobot's metadata."""
    from lerobot.datasets.utils import create_lerobot_dataset_card

    meta, args = dataset_card_arguments(root, repo_id, extra_tags)
    return str(create_lerobot_dataset_card(dataset_info=meta.info, repo_id=repo_id, **args))


def write_card(root: Path, repo_id: str, extra_tags: list[str] | tuple[str, ...] = ()) -> Path:
    """``README.md`` beside the dataset: the card the Hub shows, readable offline."""
    path = Path(root) / CARD_FILE
    _write_atomic(path, render_card(root, repo_id, extra_tags))
    return path


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` whole or not at all; a file that already holds it is left untouched."""
    if path.is_file() and path.read_text() == text:
        return
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
