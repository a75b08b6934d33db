"""The pretrained policy shipped with visnav (``visnav.load_agent("pretrained")``, ``--pretrained``).

It lives in ``visnav/assets/pretrained/``: one checkpoint (``step_*.safetensors`` + ``.json``, the
format of :mod:`visnav.algos.checkpoint`) and ``MODEL_CARD.md`` (recipe, budget, seed, metrics).
"""

from __future__ import annotations

from pathlib import Path

PRETRAINED_DIR = Path(__file__).parent / "assets" / "pretrained"
PRETRAINED_NAME = "pretrained"


def pretrained_checkpoint() -> Path:
    """The folder of the shipped checkpoint.

    Raises:
        visnav.algos.checkpoint.CheckpointError: this install holds no pretrained checkpoint.
    """
    from visnav.algos.checkpoint import CheckpointError, latest_checkpoint

    if latest_checkpoint(PRETRAINED_DIR) is None:
        raise CheckpointError(f"no pretrained checkpoint in {PRETRAINED_DIR} (see README, 'Pretrained policy')")
    return PRETRAINED_DIR


def resolve(path: str | Path) -> Path:
    """``path`` itself, or the shipped checkpoint's folder when ``path`` is ``"pretrained"``."""
    return pretrained_checkpoint() if str(path) == PRETRAINED_NAME else Path(path)
