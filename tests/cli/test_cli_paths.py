"""Where the CLIs put a dataset when no root is given: the recipes' and the examples' folder."""

from __future__ import annotations

import json
from pathlib import Path

from fixture_paths import ROOT

from lerobot_advcurio.cli.collect import CollectConfig
from lerobot_advcurio.cli.convert_robonet import ConvertRoboNetConfig
from lerobot_advcurio.data.lerobot_io import default_root


def test_the_default_dataset_root_is_the_one_the_recipes_and_examples_use():
    """The default was outputs/datasets/<repo_id>, i.e. outputs/datasets/local/advcurio_a_random,
    a folder no recipe or example pointed at (they use outputs/datasets/advcurio_a_random)."""
    assert CollectConfig(domain="A", policy="random").resolved() == (
        "local/advcurio_a_random",
        Path("outputs/datasets/advcurio_a_random"),
    )
    assert ConvertRoboNetConfig(src="robonet", robot="sawyer").resolved()[1] == Path("outputs/datasets/robonet_sawyer")
    recipes = sorted((ROOT / "datasets_cfg").glob("*.json"))
    assert recipes
    for recipe in recipes:
        r = json.loads(recipe.read_text())
        assert default_root(r["repo_id"]) == Path(r["root"]), recipe.name
    assert CollectConfig(domain="B", policy="random", root="elsewhere").resolved()[1] == Path("elsewhere")
