"""visnav: vision-based RL navigation for small driving robots.

Importing the package registers the Gymnasium environment IDs (``VisNav-*-v0``).
"""

from visnav.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["__version__"]
