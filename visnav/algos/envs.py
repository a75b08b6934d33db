"""Environment plumbing shared by the learners: env IDs, vector envs, finished-episode statistics.

Every learner sees a Gymnasium ``VectorEnv`` with **same-step autoreset**: when instance ``i``
ends, the returned observation already starts its next episode and the last one is in
``info["final_obs"][i]``. visnav's native batched env does this natively (one compiled call for
all instances); other envs are wrapped in ``SyncVectorEnv`` or ``AsyncVectorEnv`` with
``autoreset_mode=SAME_STEP`` and ``RecordEpisodeStatistics``.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from visnav.config import ConfigError
from visnav.envs.registration import register_envs
from visnav.models.obs_layout import SINGLE_KEY


def resolve_env_id(env_id: str) -> str:
    """Imports ``module`` of ``module:EnvId`` (so it registers its envs) and checks the ID is registered.

    Raises:
        ConfigError: the module cannot be imported or the ID is not registered.
    """
    register_envs()  # idempotent: the VisNav IDs also when visnav's root package was not imported
    if ":" in env_id:
        module, env_id = env_id.split(":", 1)
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ConfigError(f"env: cannot import module {module!r}: {exc}") from exc
    if env_id not in gym.registry:
        raise ConfigError(f"env: {env_id!r} is not a registered Gymnasium environment")
    return env_id


def is_visnav(env_id: str) -> bool:
    """Whether ``env_id`` is one of visnav's own environments."""
    return resolve_env_id(env_id).startswith("VisNav-")


def _native_same_step(env_id: str) -> bool:
    spec = gym.spec(env_id)
    if spec.vector_entry_point is None:
        return False
    entry = spec.vector_entry_point
    cls = gym.envs.registration.load_env_creator(entry) if isinstance(entry, str) else entry
    mode = getattr(cls, "metadata", {}).get("autoreset_mode")
    return mode in (AutoresetMode.SAME_STEP, AutoresetMode.SAME_STEP.value)


def make_vector_env(env_id: str, num_envs: int, env_kwargs: dict[str, Any] | None = None,
                    vectorization: str = "auto") -> VectorEnv:
    """A same-step-autoreset vector env of ``num_envs`` instances.

    Args:
        env_id: registered ID or ``module:EnvId``.
        num_envs: number of instances.
        env_kwargs: ``gymnasium.make`` keyword arguments.
        vectorization: ``auto`` (native when it autoresets on the same step, else ``sync``),
            ``native``, ``sync`` or ``async``.

    Raises:
        ConfigError: unknown env, or ``native`` asked for an env without a same-step native vector env.
    """
    env_id = resolve_env_id(env_id)
    kwargs = dict(env_kwargs or {})
    native = _native_same_step(env_id)
    if vectorization == "native" and not native:
        raise ConfigError(f"vectorization: {env_id} has no native same-step vector env; use sync or async")
    try:
        if vectorization == "native" or (vectorization == "auto" and native):
            return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
        mode = "async" if vectorization == "async" else "sync"
        return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode,
                            vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
                            wrappers=[gym.wrappers.RecordEpisodeStatistics], **kwargs)
    except TypeError as exc:  # an unknown kwarg of a third-party env
        raise ConfigError(f"env_kwargs: {exc}") from exc


def eval_env_kwargs(env_id: str, env_kwargs: dict[str, Any], eval_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Evaluation-env kwargs: the training kwargs, the suite's test split, then ``eval_kwargs``."""
    merged = dict(env_kwargs)
    if resolve_env_id(env_id) == "VisNav-Suite-v0":
        merged["split"] = "test"
    merged.update(eval_kwargs)
    return merged


def as_dict_obs(obs: Any) -> dict[str, np.ndarray]:
    """A Dict observation as is; a bare array as ``{"obs": array}`` (the policy's single-key layout)."""
    return obs if isinstance(obs, dict) else {SINGLE_KEY: obs}


def finished_episodes(info: dict[str, Any]) -> list[tuple[int, float, int, bool | None]]:
    """``(env index, return, length, success or None)`` of the episodes that ended in this step.

    Understands both layouts of ``info["final_info"]``: visnav's object array of per-instance dicts
    and Gymnasium's batched dict of arrays (with ``RecordEpisodeStatistics``).
    """
    if "final_info" not in info:
        return []
    final, mask = info["final_info"], info["_final_info"]
    out = []
    for i in np.flatnonzero(mask):
        if isinstance(final, dict):
            ep = final.get("episode")
            if ep is None:
                continue
            succ = None
            for key in ("is_success", "success"):
                if key in final and final.get(f"_{key}", mask)[i]:
                    succ = bool(final[key][i])
                    break
            out.append((int(i), float(ep["r"][i]), int(ep["l"][i]), succ))
        else:
            fi = final[i]
            succ = fi.get("is_success", fi.get("success"))
            out.append((int(i), float(fi["episode"]["r"]), int(fi["episode"]["l"]),
                        None if succ is None else bool(succ)))
    return out


def final_observations(info: dict[str, Any], indices: np.ndarray) -> dict[str, np.ndarray]:
    """The batched final observations (dict layout) of the instances ``indices``."""
    rows = [as_dict_obs(info["final_obs"][i]) for i in indices]
    return {k: np.stack([r[k] for r in rows]) for k in rows[0]}
