"""The pretrained policy shipped with visnav (``visnav.load_agent("pretrained")``, ``--pretrained``).

It lives in ``visnav/assets/pretrained/``, inside the package so that an installed (non-editable)
visnav has it: one checkpoint (``step_*.safetensors`` + ``.json``, the format of
:mod:`visnav.algos.checkpoint`), ``MODEL_CARD.md`` (recipe, budget, seed, metrics) and
``recipe.yaml``, the ``visnav train`` config it was trained with (:func:`recipe_path`).
"""

from __future__ import annotations

from pathlib import Path

from visnav.algos.checkpoint import CheckpointError, latest_checkpoint

PRETRAINED_DIR = Path(__file__).parent / "assets" / "pretrained"
PRETRAINED_NAME = "pretrained"
RECIPE_FILE = "recipe.yaml"


def pretrained_checkpoint() -> Path:
    """The folder of the shipped checkpoint.

    Raises:
        visnav.algos.checkpoint.CheckpointError: this install holds no pretrained checkpoint.
    """
    if latest_checkpoint(PRETRAINED_DIR) is None:
        raise CheckpointError(f"no pretrained checkpoint in {PRETRAINED_DIR} (see README, 'Pretrained policy')")
    return PRETRAINED_DIR


def recipe_path() -> Path:
    """The shipped recipe: the ``visnav train --algo improved-reinforce`` config of the pretrained policy.

    Its keys are the trained run's config (the seed aside); ``load_yaml(recipe_path())`` reads it.
    """
    return PRETRAINED_DIR / RECIPE_FILE


def resolve(path: str | Path) -> Path:
    """``path`` itself, or the shipped checkpoint's folder when ``path`` is ``"pretrained"``."""
    return pretrained_checkpoint() if str(path) == PRETRAINED_NAME else Path(path)
