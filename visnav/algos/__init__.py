"""Learning algorithms: the paper's improved REINFORCE, classic REINFORCE and SB3 baselines.

Each algorithm is one module with a ``Config`` dataclass and ``train(cfg, run)``; train them with
:func:`visnav.train.train` or ``visnav train --algo NAME``. This package's ``__init__`` stays free of
heavy imports so that the CLI can list the algorithms cheaply.
"""

from __future__ import annotations

#: algorithm name → module in visnav.algos
ALGORITHMS = {
    "improved-reinforce": "visnav.algos.improved_reinforce",
    "reinforce": "visnav.algos.reinforce",
    "ppo": "visnav.algos.ppo",
    "sac": "visnav.algos.sac",
    "ddpg": "visnav.algos.ddpg",
    "dqn": "visnav.algos.dqn",
    "transformer-ppo": "visnav.algos.transformer_ppo",
}


def available_algorithms() -> list[str]:
    """Names ``visnav train --algo`` accepts."""
    return list(ALGORITHMS)


__all__ = ["ALGORITHMS", "available_algorithms"]
