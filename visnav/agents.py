"""Agents that act on one raw observation as the env returns it (``load_agent``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import DDPG, DQN, PPO, SAC

from visnav.algos.checkpoint import CheckpointError, load_checkpoint, module_state, require_config
from visnav.algos.envs import as_dict_obs, make_vector_env
from visnav.algos.sb3_base import policy_name, sb3_observation_space
from visnav.algos.torch_base import obs_tensor, policy_from_checkpoint
from visnav.config import ConfigError
from visnav.envs.decision import DecisionRule
from visnav.models.obs_layout import ObservationLayout
from visnav.models.sb3 import VisnavFeaturesExtractor
from visnav.pretrained import resolve
from visnav.sim.robot import ACTION_STEER_DEG, BRAKE_ACTION

# env options a trained policy depends on (its input); the rest may change at evaluation
POLICY_ENV_KEYS = ("width", "height", "hfov_deg", "k1", "k2", "observation_keys", "action_mode",
                   "camera")


def check_input(layout: ObservationLayout, obs: Any, env_kwargs: dict[str, Any], batched: bool = False) -> None:
    """Raises a ``ValueError`` that says how to make the right env when ``obs`` is not the agent's input.

    Args:
        layout: the policy's observation layout (keys and shapes it was trained on).
        obs: one raw observation (or a batch of them with ``batched``).
        env_kwargs: the agent's ``env_kwargs``, which the fix passes to ``gym.make``.
        batched: the arrays have a leading instance axis.
    """
    problems = layout.problems(as_dict_obs(obs), batched)
    if problems:
        kwargs = ", ".join(f"{k}={v!r}" for k, v in env_kwargs.items())
        raise ValueError(f"observation does not fit the agent ({'; '.join(problems)}): make the env as the agent "
                         f"was trained, gym.make(ID, **agent.env_kwargs), here gym.make(ID{', ' if kwargs else ''}"
                         f"{kwargs})")


class PolicyAgent:
    """A trained actor-critic policy (improved-reinforce / reinforce checkpoints).

    It drives by its decision rule (:mod:`visnav.envs.decision`): the run's ``decision_rule`` unless
    ``decision`` overrides it. With ``interpolation`` the agent is ``continuous``: ``act`` returns the
    interpolation action mode's score vector, ``env_kwargs`` select that mode, and
    ``discrete_action(command)`` is the most probable action (recorded for the discrete metrics).

    Args:
        policy: the :class:`visnav.models.ActorCritic`.
        env_kwargs: the env options the policy was trained with (camera, observation keys).
        meta: the checkpoint's metadata.
        decision: the decision rule; ``None`` = the one in ``meta["config"]`` (arg-max if it names none).

    Every method taking observations raises ``ValueError`` naming the missing keys and wrong shapes, and
    the ``gym.make(ID, **agent.env_kwargs)`` that gives the right ones, when they are not the policy's input.
    """

    def __init__(self, policy: Any, env_kwargs: dict[str, Any], meta: dict[str, Any],
                 decision: DecisionRule | None = None) -> None:
        self.policy = policy
        self.decision = decision or DecisionRule.from_config(meta.get("config") or {})
        self.continuous = self.decision.continuous
        self.env_kwargs = self.decision.env_kwargs({k: v for k, v in env_kwargs.items() if k in POLICY_ENV_KEYS})
        self.meta = meta
        self._last: tuple[Any, float] | None = None  # (observation object, raw value) of the last act()
        self._last_batch: tuple[Any, np.ndarray] | None = None  # the same for the last act_batch()

    def reset(self) -> None:
        """The policy has no memory between steps."""

    def _batch(self, obs: dict[str, np.ndarray] | np.ndarray):
        check_input(self.policy.layout, obs, self.env_kwargs)
        return obs_tensor({k: np.asarray(v)[None] for k, v in as_dict_obs(obs).items()})

    def logits(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The actor's action logits (n_actions,) for one raw observation (what the decision rule reads)."""
        with torch.no_grad():
            return self.policy(self._batch(obs))[0][0].numpy()

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> int | np.ndarray:
        """The command for one raw observation: an action index, or the interpolation scores (see the class).

        ``deterministic=False`` samples a discrete action from the softmax (arg-max rule only).
        """
        if not deterministic and self.continuous:
            raise ValueError("the interpolation decision rule is deterministic; sample with decision 'argmax'")
        with torch.no_grad():
            logits, value = self.policy(self._batch(obs))
        # one forward pass gives both heads: value() of the same observation object reuses it
        self._last = (obs, float(value[0]))
        if not deterministic:
            return int(torch.distributions.Categorical(logits=logits).sample()[0])
        return self.decision.command(logits[0].numpy())

    def act_batch(self, obs: dict[str, np.ndarray], active: np.ndarray | None = None) -> np.ndarray:
        """Greedy commands for a batch of raw observations (each array with a leading instance axis).

        One forward pass for the whole batch: action indices (N,) or interpolation scores (N, 6) by the
        decision rule; ``active`` (the instances an evaluation still records) does not change them.
        :meth:`value_batch` of the same observation object reuses the pass.
        """
        del active
        check_input(self.policy.layout, obs, self.env_kwargs, batched=True)
        with torch.no_grad():
            logits, value = self.policy(obs_tensor(obs))
        self._last_batch = (obs, value.numpy().reshape(-1).astype(np.float64))
        return self.decision.commands(logits.numpy())

    def value_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """:meth:`value` for a batch (N,), reusing :meth:`act_batch`'s forward pass of the same observation."""
        if self.meta.get("algo") == "reinforce":
            return np.full(len(next(iter(obs.values()))), np.nan)
        if self._last_batch is not None and self._last_batch[0] is obs:
            raw = self._last_batch[1]
        else:
            check_input(self.policy.layout, obs, self.env_kwargs, batched=True)
            with torch.no_grad():
                raw = self.policy(obs_tensor(obs))[1].numpy().reshape(-1).astype(np.float64)
        return raw * self.value_scale

    def discrete_action(self, command: np.ndarray) -> int:
        """The discrete action recorded for a command (:meth:`DecisionRule.discrete_action`)."""
        return self.decision.discrete_action(command)

    def value(self, obs: dict[str, np.ndarray]) -> float:
        """The critic's V(s) in the env's reward units, or NaN for a policy without a critic.

        ``improved-reinforce`` trains its critic on rewards multiplied by the run's ``reward_scale``,
        so the value head is divided by it here: the result is comparable with the discounted return
        of the env's own rewards (the value metrics of :mod:`visnav.eval.metrics`). ``reinforce`` has
        no critic: it only trains the actor head against a state-independent moving average of the
        returns, so its value head keeps its initial weights and means nothing; it reports NaN.
        After ``act(obs)`` the value of that same observation object costs no second forward pass.
        """
        if self.meta.get("algo") == "reinforce":
            return float("nan")
        if self._last is not None and self._last[0] is obs:
            raw = self._last[1]
        else:
            with torch.no_grad():
                raw = float(self.policy(self._batch(obs))[1][0])
        return raw * self.value_scale

    @property
    def value_scale(self) -> float:
        """Factor from the value head to the env's reward units: ``1 / reward_scale`` of the run."""
        cfg = self.meta.get("config") or {}
        return 1.0 / float(cfg.get("reward_scale", 1.0) or 1.0)


SB3_ALGOS = ("ppo", "sac", "ddpg", "dqn", "transformer-ppo")
"""Algorithms trained with Stable-Baselines3 (checkpoints hold SB3 state dicts, see :mod:`visnav.algos.sb3_base`)."""

BRAKE_BELOW_MPS = 0.5
"""A continuous command slower than this (m/s) counts as the discrete ``brake`` action."""


def nearest_discrete_action(command: np.ndarray, max_speed: float = 4.0) -> int:
    """The discrete action (0..5) closest to a continuous ``(steering, speed)`` command in [-1, 1]².

    The command is a steering angle ``command[0]·30°`` (positive = left) and a speed
    ``(command[1] + 1)/2 · max_speed``. Below :data:`BRAKE_BELOW_MPS` it is ``brake`` (5); otherwise
    the discrete action with the nearest steering angle (0°, ±15°, ±30°). Used to *record* what a
    continuous-control policy did in the terms of the discrete metrics (stability, decision accuracy);
    the continuous command itself is what the env executes.
    """

    a = np.clip(np.asarray(command, dtype=np.float64).reshape(-1), -1.0, 1.0)
    if (a[1] + 1.0) * 0.5 * max_speed < BRAKE_BELOW_MPS:
        return BRAKE_ACTION
    steer = a[0] * 30.0
    candidates = ACTION_STEER_DEG[:BRAKE_ACTION]
    return int(np.argmin(np.abs(candidates - steer)))


class SB3Agent:
    """A Stable-Baselines3 policy (``ppo``, ``sac``, ``ddpg``, ``dqn``, ``transformer-ppo`` checkpoints).

    ``act`` returns what the env's action space takes: an ``int`` for discrete policies (PPO, DQN,
    Transformer-PPO), a float32 ``(steering, speed)`` array in [-1, 1]² for SAC and DDPG
    (``continuous`` is then True; :meth:`discrete_action` maps such a command to the nearest of
    the 6 discrete actions for the discrete metrics).

    ``value(obs)`` is the critic's estimate of the state's value under the greedy policy: PPO's
    ``V(s)``, DQN's ``max_a Q(s, a)``, SAC's ``min_i Q_i(s, μ(s))`` and DDPG's ``Q(s, μ(s))``.

    ``act`` and ``value`` raise ``ValueError`` as :class:`PolicyAgent`'s do on an observation that is not
    the policy's input.

    Args:
        policy: the SB3 policy module (``model.policy``), in eval mode.
        algo: the algorithm name.
        env_kwargs: the env options the policy was trained with.
        meta: the checkpoint's metadata.
        observation_space: the env's observation space (SB3's policy may hold it transposed, see
            :func:`visnav.algos.sb3_base.sb3_observation_space`).
    """

    def __init__(self, policy: Any, algo: str, env_kwargs: dict[str, Any], meta: dict[str, Any],
                 observation_space: spaces.Space) -> None:
        self.policy = policy
        self.algo = algo
        self.env_kwargs = {k: v for k, v in env_kwargs.items() if k in POLICY_ENV_KEYS}
        self.meta = meta
        self.continuous = isinstance(policy.action_space, spaces.Box)
        self._input = ObservationLayout.from_space(observation_space)  # for the keys and shapes it checks

    def reset(self) -> None:
        """The policy has no memory between steps."""

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> int | np.ndarray:
        """The policy's action for one raw observation (``int``, or a float32 array if continuous)."""
        check_input(self._input, obs, self.env_kwargs)
        with torch.no_grad():
            action, _ = self.policy.predict(obs, deterministic=deterministic)
        if self.continuous:
            return np.asarray(action, dtype=np.float32).reshape(self.policy.action_space.shape)
        return int(np.asarray(action).reshape(-1)[0])

    def discrete_action(self, command: np.ndarray) -> int:
        """The nearest discrete action of a continuous command (:func:`nearest_discrete_action`)."""
        trained = (self.meta.get("config") or {}).get("env_kwargs") or {}
        max_speed = float((trained.get("action") or {}).get("max_speed", 4.0))
        return nearest_discrete_action(command, max_speed)

    def value(self, obs: dict[str, np.ndarray]) -> float:
        """The critic's value of ``obs`` under the greedy policy (see the class docstring)."""
        policy = self.policy
        check_input(self._input, obs, self.env_kwargs)
        with torch.no_grad():
            tensor, _ = policy.obs_to_tensor(obs)
            if self.algo in ("ppo", "transformer-ppo"):
                return float(policy.predict_values(tensor).reshape(-1)[0])
            if self.algo == "dqn":
                return float(policy.q_net(tensor).max(dim=1).values[0])
            # SAC's actor samples unless told otherwise: μ(s) is its mean, and the value must not depend
            # on the global RNG (it made the records of a run depend on what else the process had run)
            action = policy.actor(tensor, deterministic=True) if self.algo == "sac" else policy.actor(tensor)
            q_values = torch.cat(policy.critic(tensor, action), dim=1)
            return float(q_values.min(dim=1).values[0])


def _sb3_policy_class(algo: str):
    return {"ppo": PPO, "transformer-ppo": PPO, "sac": SAC, "ddpg": DDPG, "dqn": DQN}[algo]


def load_sb3_agent(tensors: dict[str, Any], meta: dict[str, Any], where: str | Path = "") -> SB3Agent:
    """Rebuilds the policy of an SB3 checkpoint (as written by :func:`visnav.algos.sb3_base.save_model`).

    The policy network is rebuilt from the run's config exactly as ``train_sb3`` builds it (same
    policy class, features extractor, encoder, image keys and head widths, same spaces, channels-last
    images transposed as SB3 does) and its state dict is loaded; optimizers and replay buffers are not
    needed to act.

    Args:
        tensors: the checkpoint's tensors.
        meta: its sidecar.
        where: the checkpoint's path, for messages.

    Raises:
        visnav.algos.checkpoint.CheckpointError: the config lacks what the policy is built from, or the
            tensors do not fit the rebuilt policy.
    """

    algo, cfg = meta["algo"], require_config(meta, where, ("env_id", "encoder"))
    env = make_vector_env(cfg["env_id"], 1, cfg.get("env_kwargs") or {}, cfg.get("vectorization", "auto"))
    obs_space, act_space = env.single_observation_space, env.single_action_space
    env.close()
    algo_cls = _sb3_policy_class(algo)
    policy_cls = algo_cls.policy_aliases[policy_name(obs_space)]
    policy_kwargs = {"features_extractor_class": VisnavFeaturesExtractor,
                     "features_extractor_kwargs": {"encoder": cfg["encoder"], "image_keys": cfg.get("image_keys")},
                     "net_arch": list(cfg.get("net_arch") or (256, 128))}
    if algo == "ddpg":
        policy_kwargs["n_critics"] = 1  # as stable_baselines3.DDPG builds its TD3 policy
    policy = policy_cls(sb3_observation_space(obs_space), act_space, lambda _: float(cfg.get("learning_rate", 3e-4)),
                        **policy_kwargs)
    try:
        policy.load_state_dict(module_state("policy", tensors))
    except (RuntimeError, KeyError) as exc:
        raise CheckpointError(f"checkpoint does not fit the {algo} policy: {str(exc).splitlines()[0]}") from exc
    policy.set_training_mode(False)
    return SB3Agent(policy, algo, dict(cfg.get("env_kwargs") or {}), meta, obs_space)


def load_agent(path: str | Path, decision: DecisionRule | None = None, *,
               trust_env_module: bool = False) -> PolicyAgent | SB3Agent:
    """Load a trained agent from a checkpoint file or run folder.

    The checkpoint is data: loading it runs no code of its author's. Its config's ``env_id`` is looked
    up among the registered envs; an ``env_id`` ``module:EnvId`` with a module outside visnav is refused
    unless ``trust_env_module`` allows importing (running) that module.

    Args:
        path: a checkpoint (``.safetensors`` or its ``.json`` sidecar), a ``checkpoints/`` folder or
            a run folder (then its newest checkpoint), of any ``visnav train`` algorithm:
            ``improved-reinforce`` / ``reinforce`` give a :class:`PolicyAgent`; ``ppo``, ``sac``,
            ``ddpg``, ``dqn`` and ``transformer-ppo`` an :class:`SB3Agent`; or ``"pretrained"``, the
            policy shipped with visnav (:mod:`visnav.pretrained`).
        decision: decision rule of an actor-critic policy (improved-reinforce / reinforce); ``None`` = the
            one its run was configured with. SB3 agents keep their own (``ConfigError`` if one is given).
        trust_env_module: import the module of a ``module:EnvId`` env the checkpoint names (only for a
            checkpoint whose origin you trust).

    Raises:
        visnav.algos.checkpoint.CheckpointError: missing, truncated, corrupt, edited or incomplete checkpoint;
            an env module it names that is not trusted.
        visnav.config.ConfigError: a ``decision`` for an SB3 checkpoint.
    """

    p = resolve(path)
    if p.is_dir() and (p / "checkpoints").is_dir():
        p = p / "checkpoints"
    tensors, meta = load_checkpoint(p, trust_env_module)
    algo = meta.get("algo")
    if algo in SB3_ALGOS:
        if decision is not None:
            raise ConfigError(f"a decision rule applies to improved-reinforce / reinforce policies, not {algo}")
        return load_sb3_agent(tensors, meta, p)
    if algo not in ("improved-reinforce", "reinforce"):
        raise CheckpointError(f"checkpoint {p} is not an agent's: algo {algo!r} is not a visnav train algorithm")
    policy = policy_from_checkpoint(tensors, meta, p)
    return PolicyAgent(policy, dict(meta["config"].get("env_kwargs") or {}), meta, decision)
