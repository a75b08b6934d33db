"""What `make run` and load_agent("pretrained") read ships inside the package (a non-editable install has it)."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import pytest

from visnav.config import load_yaml
from visnav.pretrained import recipe_path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = Path(str(resources.files("visnav")))


def test_pretrained_assets_are_package_resources():
    pretrained = resources.files("visnav") / "assets" / "pretrained"
    names = {entry.name for entry in pretrained.iterdir()}
    assert {"recipe.yaml", "MODEL_CARD.md"} <= names
    assert any(n.endswith(".safetensors") for n in names) and any(n.endswith(".json") for n in names)
    assert (resources.files("visnav") / "assets" / "suite_v1.json").is_file()
    assert Path(str(pretrained / "recipe.yaml")) == recipe_path()
    assert load_yaml(recipe_path())["env_id"] == "VisNav-Suite-v0"


def test_package_data_covers_every_data_file_in_the_package():
    patterns = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["visnav"]
    covered = {p for pattern in patterns for p in PACKAGE.glob(pattern) if p.is_file()}
    data_files = {p for p in PACKAGE.rglob("*")
                  if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts}
    assert data_files, "no data files found: is visnav imported from its source folder?"
    assert data_files <= covered, sorted(str(p.relative_to(PACKAGE)) for p in data_files - covered)


def test_repository_recipe_is_the_packaged_file():
    link = REPO / "configs" / "pretrained.yaml"
    if not link.exists():
        pytest.skip("not a source checkout")
    assert link.samefile(recipe_path())  # one copy: configs/ links to the packaged recipe
