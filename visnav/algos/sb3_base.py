"""Shared base of the Stable-Baselines3 baselines (``ppo``, ``sac``, ``ddpg``, ``dqn``, ``transformer-ppo``).

* :class:`SB3VecEnv` lets SB3 drive the same same-step vector env as our learners (visnav's native
  batched env: no subprocesses), translating ``final_obs``/``final_info`` into SB3's per-env
  ``terminal_observation``, ``TimeLimit.truncated``, ``episode`` and ``is_success``.
* Our encoders are the features extractor (:class:`visnav.models.sb3.VisnavFeaturesExtractor`).
* :class:`_RunCallback` feeds the run's logger, evaluation and checkpoints; SB3's own ``train/*``
  values are forwarded as ``losses/*``.
* Checkpoints hold every SB3 state dict (policy and optimizers) flattened into safetensors; a
  resumed off-policy run starts with an empty replay buffer (buffers are not checkpointed: at
  64×64 one holds gigabytes).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.vec_env import VecTransposeImage
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from visnav.algos.checkpoint import CheckpointError, module_state, module_tensors, optimizer_from, optimizer_state
from visnav.algos.checkpoint import restore_rng as _restore_rng
from visnav.algos.config import CommonConfig
from visnav.algos.envs import finished_episodes, make_vector_env
from visnav.algos.run import Run
from visnav.config import ConfigError
from visnav.models.sb3 import VisnavFeaturesExtractor


@dataclass
class SB3Config(CommonConfig):
    """Options shared by the SB3 baselines."""

    learning_rate: float = 3e-4
    """Learning rate."""
    gamma: float = 0.99
    """Discount factor (paper: 0.99)."""
    batch_size: int = 64
    """Minibatch size (paper: 64 for every algorithm)."""
    net_arch: tuple[int, ...] = (256, 128)
    """Hidden widths of the policy/value (or Q) heads on the shared features (the paper's 256 → 128)."""


def continuous_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """visnav envs default to the continuous action mode for the continuous-control baselines."""
    if env_id.split(":")[-1].startswith("VisNav-") and "action_mode" not in env_kwargs:
        return {**env_kwargs, "action_mode": "continuous"}
    return env_kwargs


@dataclass
class ContinuousOffPolicyConfig(SB3Config):
    """Options shared by the continuous-control off-policy baselines (``sac``, ``ddpg``); visnav envs switch
    to the continuous action mode unless ``env_kwargs`` names one."""

    num_envs: int = 4
    """Parallel envs (each SB3 step collects one transition per env)."""
    buffer_size: int = 100_000
    """Replay transitions (3.3 GB at 64×64: obs and next obs are stored as uint8)."""
    learning_starts: int = 1_000
    """Env steps of random actions before learning."""
    tau: float = 0.005
    """Target-network Polyak coefficient."""
    train_freq: int = 4
    """Env steps (per env) between updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.env_kwargs = continuous_env_kwargs(self.env_id, self.env_kwargs)

    def off_policy_kwargs(self) -> dict[str, Any]:
        """The SB3 constructor arguments these fields set."""
        return {"buffer_size": self.buffer_size, "learning_starts": self.learning_starts,
                "batch_size": self.batch_size, "tau": self.tau, "train_freq": self.train_freq,
                "gradient_steps": self.gradient_steps}


class SB3VecEnv(VecEnv):
    """A Gymnasium same-step-autoreset ``VectorEnv`` as an SB3 ``VecEnv``."""

    def __init__(self, env: VectorEnv) -> None:
        self.env = env
        self.render_mode = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self):
        seeds = None if self._seeds[0] is None else list(self._seeds)
        obs, _ = self.env.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.env.step(self._actions)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i, ret, length, success in finished_episodes(info):
            infos[i]["episode"] = {"r": ret, "l": length, "t": 0.0}
            if success is not None:
                infos[i]["is_success"] = success
        if "final_obs" in info:
            for i in np.flatnonzero(info["_final_obs"]):
                infos[i]["terminal_observation"] = info["final_obs"][i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), terminated | truncated, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env, attr_name, None) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise NotImplementedError("SB3VecEnv does not forward env_method")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def policy_name(space: spaces.Space) -> str:
    """SB3 policy class name for an observation space."""
    if isinstance(space, spaces.Dict):
        return "MultiInputPolicy"
    return "CnnPolicy" if len(space.shape) in (2, 3) else "MlpPolicy"


def sb3_observation_space(space: spaces.Space) -> spaces.Space:
    """The observation space an SB3 model builds its policy on for an env of ``space``.

    SB3 wraps an env whose uint8 images are channels-last in ``VecTransposeImage`` (then every uint8
    image entry is transposed to channels-first), so the policy sees, and its features extractor lays
    out, the transposed space; a policy rebuilt from a checkpoint must be built on the same one.
    """

    def channels_last(sub: spaces.Space) -> bool:
        return is_image_space(sub) and not is_image_space_channels_first(sub)

    if isinstance(space, spaces.Dict):
        if not any(channels_last(sub) for sub in space.spaces.values()):
            return space
        transposed = copy.deepcopy(space)  # keeps the key order, as VecTransposeImage does
        for key, sub in space.spaces.items():
            if is_image_space(sub):
                transposed.spaces[key] = VecTransposeImage.transpose_space(sub, key)
        return transposed
    return VecTransposeImage.transpose_space(space) if channels_last(space) else space


def replay_bytes(space: spaces.Space, action_space: spaces.Space, buffer_size: int, n_envs: int = 1) -> int:
    """Bytes an SB3 replay buffer of ``buffer_size`` transitions takes (obs and next_obs both stored).

    visnav at 64×64: rgb 12,288 + depth 4,096 + state 32 B = 16,416 B per observation, so
    32.8 kB per transition: 100,000 transitions = 3.3 GB, the paper's 10⁶ = 33 GB.
    """
    subs = space.spaces.values() if isinstance(space, spaces.Dict) else [space]
    obs = sum(int(np.prod(s.shape)) * np.dtype(s.dtype).itemsize for s in subs)
    act = int(np.prod(action_space.shape or (1,))) * np.dtype(action_space.dtype).itemsize
    per_env = buffer_size // n_envs
    return per_env * n_envs * (2 * obs + act + 4 + 4 + 4)


def available_memory() -> int:
    """Available RAM in bytes (``MemAvailable`` on Linux, else free pages)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def check_replay_fits(env: VectorEnv, buffer_size: int, fraction: float = 0.8) -> None:
    """Raises ``ConfigError`` when the replay buffer would not fit in ``fraction`` of the available memory."""
    need = replay_bytes(env.single_observation_space, env.single_action_space, buffer_size, env.num_envs)
    have = available_memory()
    if need > fraction * have:
        raise ConfigError(f"buffer_size: {buffer_size} transitions need {need / 1e9:.1f} GB, "
                          f"only {have / 1e9:.1f} GB available; lower buffer_size or the resolution")


def silent_logger() -> Logger:
    """An SB3 logger that writes nothing: without one, ``learn`` makes a ``/tmp/SB3-<date>`` folder per model."""
    return Logger(folder=None, output_formats=[])


class _ForwardToRun(KVWriter):
    """SB3 logger output that forwards ``train/*`` values to the run as ``losses/*``."""

    def __init__(self, run: Run, model_ref: list[BaseAlgorithm]) -> None:
        self.run, self.model_ref = run, model_ref

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        step = self.model_ref[0].num_timesteps if self.model_ref else step
        for key, value in key_values.items():
            if key.startswith("train/") and isinstance(value, (int, float, np.floating)):
                self.run.logger.scalar("losses/" + key[len("train/"):], float(value), step)

    def close(self) -> None:
        pass


class _RunCallback(BaseCallback):
    """Episode statistics, progress, periodic evaluation and checkpoints inside ``model.learn``."""

    def __init__(self, run: Run, extra_meta) -> None:
        super().__init__()
        self.run, self.extra_meta = run, extra_meta

    def _on_step(self) -> bool:
        step = self.num_timesteps
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.run.logger.episode(info["episode"]["r"], info["episode"]["l"], info.get("is_success"))
        self.run.logger.progress(step)
        if self.run.log_due(step):
            self.run.logger.log_window(step)
        if self.run.eval_due(step):
            self.run.evaluate(step, deterministic(self.model))
        if self.run.ckpt_due(step):
            save_model(self.run, self.model, step, self.extra_meta(self.model))
        return True


def deterministic(model: BaseAlgorithm):
    """Greedy action function of an SB3 model for batched observations."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def save_model(run: Run, model: BaseAlgorithm, step: int, meta: dict[str, Any]):
    """Checkpoints every state dict of ``model`` (modules and optimizers)."""
    tensors: dict[str, torch.Tensor] = {}
    opt_meta: dict[str, Any] = {}
    for name, state in model.get_parameters().items():
        if "optimizer" in name:
            t, m = optimizer_state(name, state)
            tensors.update(t)
            opt_meta[name] = m
        else:
            tensors.update(module_tensors(name, state))
    return run.save(step, tensors, {"optimizers": opt_meta, "sb3": meta})


def restore_model(run: Run, model: BaseAlgorithm) -> dict[str, Any]:
    """Loads a checkpoint written by :func:`save_model` into ``model``; returns the SB3 counters."""
    tensors, meta = run.restored
    params: dict[str, dict[str, Any]] = {}
    for name in model.get_parameters():
        if name in meta["optimizers"]:
            params[name] = optimizer_from(name, tensors, meta["optimizers"][name])
        else:
            params[name] = module_state(name, tensors)
    try:
        model.set_parameters(params, exact_match=True)
    except (RuntimeError, KeyError, ValueError) as exc:
        raise CheckpointError(f"checkpoint does not fit this run: {str(exc).splitlines()[0]}") from exc
    _restore_rng(tensors, meta["rng"])
    return meta["sb3"]


def _counters(model: BaseAlgorithm) -> dict[str, Any]:
    return {"num_timesteps": int(model.num_timesteps), "episode_num": int(getattr(model, "_episode_num", 0)),
            "n_updates": int(getattr(model, "_n_updates", 0))}


def train_sb3(cfg: SB3Config, run: Run, algo_cls: type[BaseAlgorithm], algo_kwargs: dict[str, Any],
              encoder: str | None = None, replay_buffer_size: int | None = None) -> dict[str, Any]:
    """Trains an SB3 algorithm on ``cfg``'s env with our encoder as features extractor.

    Args:
        cfg: the algorithm's config.
        run: the run.
        algo_cls: SB3 algorithm class (or a subclass, e.g. our Double DQN).
        algo_kwargs: its hyperparameters (learning rate, clip range, ...).
        encoder: image encoder (default ``cfg.encoder``).
        replay_buffer_size: off-policy algorithms: checked against the available memory first.

    Returns:
        ``step``, ``eval`` (last greedy evaluation) and ``checkpoint``.
    """
    torch.set_num_threads(cfg.torch_threads)
    genv = make_vector_env(cfg.env_id, cfg.num_envs, cfg.env_kwargs, cfg.vectorization)
    if replay_buffer_size is not None:
        check_replay_fits(genv, replay_buffer_size)
    env = SB3VecEnv(genv)
    policy_kwargs = {"features_extractor_class": VisnavFeaturesExtractor,
                     "features_extractor_kwargs": {"encoder": encoder or cfg.encoder, "image_keys": cfg.image_keys},
                     "net_arch": list(cfg.net_arch)}
    model = algo_cls(policy_name(genv.single_observation_space), env, learning_rate=cfg.learning_rate,
                     gamma=cfg.gamma, policy_kwargs=policy_kwargs, seed=cfg.seed, device="cpu", verbose=0,
                     **algo_kwargs)
    model_ref = [model]
    model.set_logger(Logger(folder=None, output_formats=[_ForwardToRun(run, model_ref)]))
    if run.restored is not None:
        counters = restore_model(run, model)
        model.num_timesteps = counters["num_timesteps"]
        if hasattr(model, "_episode_num"):
            model._episode_num = counters["episode_num"]
        model._n_updates = counters["n_updates"]
        env.seed(run.env_seed)
    remaining = cfg.total_steps - run.start_step
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=_RunCallback(run, _counters),
                    reset_num_timesteps=run.restored is None, progress_bar=False)
    step = int(model.num_timesteps)
    model.logger.dump(step)  # the last train/* values (off-policy SB3 dumps only every few episodes)
    run.logger.log_window(step)
    result = run.evaluate(step, deterministic(model))
    path = save_model(run, model, step, _counters(model))
    env.close()
    return {"step": step, "eval": result, "checkpoint": str(path)}
