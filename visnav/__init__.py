"""visnav: vision-based RL navigation for small driving robots.

Importing the package registers the Gymnasium environment IDs (``VisNav-*-v0``).
"""

from visnav.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["__version__", "load_agent"]


def __getattr__(name: str):
    # lazy: ``import visnav`` must stay light (no torch) for env users
    if name == "load_agent":
        from visnav.agents import load_agent

        return load_agent
    raise AttributeError(f"module 'visnav' has no attribute {name!r}")
