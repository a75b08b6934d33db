"""Planner-labelled imitation for the torch learners (a DAgger-style warm start).

A policy learning from pixels alone spends most of a short budget discovering that the road goes
somewhere. The classical planner (:mod:`visnav.algos.planner`) knows the map, so it can label
every state the learner visits with a good action; the learner then minimises the cross-entropy
to those labels beside its own loss. States come from the learner's own driving (mixed with the
planner's with a probability β that falls to 0, as in DAgger — Ross et al. 2011), so the labels
cover the mistakes the learner actually makes, not only the planner's perfect trajectories.

Targets are either the planner's action (one-hot) or, with a temperature, a softmax over the
planner's cost of every first action (:attr:`ClassicalPlanner.last_action_costs`): near-ties
(straight vs. a slight turn on an open road differ by a few hundredths) then share the mass instead
of flipping a hard label at random, and an action the planner predicts to end in a collision gets
almost none — the learner is told which actions are fatal, not only which one the planner took
(distillation with soft targets, Hinton et al. 2015).

Labels need the privileged simulator state, so this works on visnav's native vector env only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from visnav.config import ConfigError, from_dict

if TYPE_CHECKING:
    from visnav.algos.planner import ClassicalPlanner, DecisionSnapshot, PlannerConfig


def labelling_planner(overrides: Mapping[str, Any] | None = None, memoryless: bool = False,
                      first_hold: int = 2) -> PlannerConfig:
    """The configuration of the planner that labels imitation states (see :class:`ExpertLabeller`'s arguments).

    Raises:
        ConfigError: an override names no :class:`~visnav.algos.planner.LocalPlannerConfig` setting (the
            message names it), has the wrong type, or is ``first_steps``, which ``first_hold`` sets.
    """
    from dataclasses import replace

    from visnav.algos.planner import LocalPlannerConfig, PlannerConfig

    overrides = dict(overrides or {})
    if "first_steps" in overrides:
        raise ConfigError("imitation_planner.first_steps: set it with the option imitation_first_hold")
    config = PlannerConfig(local=from_dict(LocalPlannerConfig, overrides, prefix="imitation_planner"))
    config = config.memoryless() if memoryless else config
    return replace(config, local=replace(config.local, first_steps=first_hold))


class ExpertLabeller:
    """The planner's action, and an imitation target, for every instance of a native visnav vector env.

    Args:
        envs: a :class:`visnav.envs.vector.VisNavVectorEnv` (or a wrapper of one).
        temperature: 0 = one-hot targets on the planner's action; > 0 = ``softmax(−(c − min c) / T)``
            over the planner's per-action costs ``c`` (cost units; a typical near-tie is ~0.05, a
            predicted collision ~1000).
        memoryless: label with the planner's :meth:`~visnav.algos.planner.PlannerConfig.memoryless`
            variant, so a label depends on the state only, not on the labeller's previous decisions
            (which the learner did not necessarily follow).
        first_hold: decision steps the planner holds the first action of every candidate
            (:attr:`~visnav.algos.planner.LocalPlannerConfig.first_steps`; 2 = as it drives).
        choice_weight: with soft targets, the share of the target put on the action the planner chose
            (``(1 − w)·softmax + w·one-hot``): where first-action costs nearly tie, the planner's choice,
            kept over decisions by its hysteresis, breaks the tie the way it drives; 0 = soft targets only.
        planner: overrides of the labelling planner's local-search settings (field name → value of
            :class:`~visnav.algos.planner.LocalPlannerConfig`, e.g. ``{"soft_dynamic": 1.6}``), applied
            before ``memoryless`` and ``first_hold``; ``None`` = the planner as it drives.
        regression: the targets are :func:`cost_logits` (what the logits regress, see :func:`imitation_loss`)
            instead of distributions; needs a temperature and no choice weight.

    Raises:
        ConfigError: the env is not visnav's native vector env, the temperature is negative, the
            choice weight is outside [0, 1], regression targets lack a temperature or have a choice weight,
            or an override is not a planner setting (see :func:`labelling_planner`).
    """

    def __init__(self, envs: Any, temperature: float = 0.0, memoryless: bool = False, first_hold: int = 2,
                 choice_weight: float = 0.0, planner: Mapping[str, Any] | None = None,
                 regression: bool = False) -> None:
        from visnav.algos.planner import BatchExpert

        sim = getattr(getattr(envs, "unwrapped", envs), "sim", None)
        if sim is None:
            raise ConfigError("imitation_steps: planner labels need a visnav env with native vectorization")
        if temperature < 0:
            raise ConfigError("imitation_temperature: must not be negative")
        if not 0.0 <= choice_weight <= 1.0:
            raise ConfigError(f"imitation_choice_weight: {choice_weight} is outside [0, 1]")
        if regression:
            check_cost_regression(temperature, choice_weight)
        self.regression = regression
        self.sim = sim
        self.choice_weight = choice_weight
        self.expert = BatchExpert(labelling_planner(planner, memoryless, first_hold))
        self.temperature = temperature
        self.costs: np.ndarray | None = None  # (N, 6) planner costs of the last call

    def __call__(self) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, targets)``: (N,) int64 planner actions and (N, 6) float32 target distributions.
        The planner's (N, 6) per-action costs of the same decision are kept in :attr:`costs`."""
        actions = self.expert.actions(self.sim)
        self.costs = self.expert.action_costs()
        return actions, self.targets(self.costs, actions)

    def targets(self, costs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(N, 6) float32 imitation targets of (N, 6) per-action ``costs`` whose planner chose ``actions``."""
        if self.regression:
            return cost_logits(costs, self.temperature)
        soft = soft_targets(costs, self.temperature) if self.temperature > 0 else None
        if soft is not None and self.choice_weight == 0:
            return soft
        chosen = np.zeros((len(actions), self.expert.n_actions), dtype=np.float32)
        chosen[np.arange(len(actions)), actions] = 1.0
        if soft is None:
            return chosen
        return ((1.0 - self.choice_weight) * soft + self.choice_weight * chosen).astype(np.float32)


@dataclass
class _Pending:
    """A labelled state waiting for the learner's next decisions (see :class:`HindsightRelabeller`)."""

    position: int
    """The state's place in the buffer's write order (its slot is ``position % capacity``)."""
    snapshot: DecisionSnapshot
    costs: np.ndarray
    choice: int
    actions: list[int]


class HindsightRelabeller:
    """Re-prices, in the replay buffer, the action the learner took in each labelled state by what it did next.

    A planner label prices every first action by the *planner's* best continuation after it: "straight now,
    swerve a moment later" is cheap because the planner would swerve. The learner, a reactive policy that sees
    a near-tie, often drives straight again, and again, until only braking is left. Here, ``steps`` decisions
    later, the cost of the action the learner took is replaced by the planner's cost of the learner's actual
    ``steps`` actions followed by the planner's best continuation
    (:meth:`~visnav.algos.planner.ClassicalPlanner.continuation_cost`), and the state's stored target and fatal
    mask are rebuilt from the new costs (AggreVaTe's cost-to-go of the learner, Ross & Bagnell 2014, with a
    planner roll-out instead of the learner's own after the prefix). States whose episode ends earlier are
    re-priced with the actions up to the end.

    Args:
        labeller: the labeller whose planners and target rule are used.
        buffer: the replay buffer holding the labelled states.
        steps: learner decisions per re-pricing (≥ 1).
        fatal_margin: the :func:`fatal_actions` margin of the rebuilt fatal masks.
    """

    def __init__(self, labeller: ExpertLabeller, buffer: LabelledBuffer, steps: int, fatal_margin: float) -> None:
        if steps < 1:
            raise ConfigError("imitation_hindsight_steps: must be at least 1 (0 = off)")
        self.labeller, self.buffer, self.steps, self.fatal_margin = labeller, buffer, steps, fatal_margin
        self._pending: list[list[_Pending]] = []
        self.relabelled = 0
        self.raised = 0

    def begin(self, actions: np.ndarray) -> None:
        """Remember the states just labelled and added to the buffer (the last ``len(actions)`` written, one
        per instance) with the planner's chosen ``actions``."""
        planners = self.labeller.expert.planners
        while len(self._pending) < len(actions):
            self._pending.append([])
        first = self.buffer.written - len(actions)
        for i, choice in enumerate(actions):
            self._pending[i].append(_Pending(first + i, planners[i].snapshot(), self.labeller.costs[i].copy(),
                                             int(choice), []))

    def step(self, actions: np.ndarray, done: np.ndarray) -> None:
        """Record the learner's executed ``actions`` and re-price the states that now have ``steps`` of them
        (all of an instance's where ``done``)."""
        planners = self.labeller.expert.planners
        for i, queue in enumerate(self._pending):
            for entry in queue:
                entry.actions.append(int(actions[i]))
            while queue and (done[i] or len(queue[0].actions) >= self.steps):
                self._relabel(planners[i], queue.pop(0))

    def _relabel(self, planner: ClassicalPlanner, entry: _Pending) -> None:
        if self.buffer.written - entry.position > self.buffer.capacity:
            return  # overwritten meanwhile
        costs = entry.costs.copy()
        before = costs[entry.actions[0]]
        costs[entry.actions[0]] = planner.continuation_cost(entry.actions, entry.snapshot)
        self.relabelled += 1
        self.raised += bool(costs[entry.actions[0]] > before + 1.0)
        target = self.labeller.targets(costs[None], np.array([entry.choice]))[0]
        self.buffer.relabel(entry.position % self.buffer.capacity, target,
                            fatal_actions(costs[None], self.fatal_margin)[0])


def takeover_mask(costs: np.ndarray, actions: np.ndarray, margin: float) -> np.ndarray:
    """(N,) bool: where the planner's cost of the chosen ``actions`` exceeds the cheapest action's by more
    than ``margin`` (the planner then intervenes; ``margin`` ≤ 0 = never)."""
    if margin <= 0:
        return np.zeros(len(actions), dtype=bool)
    chosen = costs[np.arange(len(actions)), actions]
    return chosen - costs.min(axis=1) > margin


def soft_targets(costs: np.ndarray, temperature: float) -> np.ndarray:
    """(N, A) float32 ``softmax(−(costs − row min) / temperature)`` (the cheapest action gets the most mass)."""
    z = -(costs - costs.min(axis=1, keepdims=True)) / temperature
    weights = np.exp(z)
    return (weights / weights.sum(axis=1, keepdims=True)).astype(np.float32)


def check_cost_regression(temperature: float, choice_weight: float = 0.0, sharp_weight: float = 0.0) -> None:
    """Raises a ConfigError unless cost-regression targets can be built with these settings (a temperature > 0,
    neither a choice weight nor a sharp weight, which only apply to distributions)."""
    if temperature <= 0 or choice_weight > 0 or sharp_weight > 0:
        raise ConfigError("imitation_objective: cost_regression needs imitation_temperature > 0 and neither "
                          "imitation_sharp_weight nor imitation_choice_weight")


def cost_logits(costs: np.ndarray, temperature: float) -> np.ndarray:
    """(N, A) float32 ``−log1p((costs − row min) / temperature)``: the logits a cost-regression policy learns.

    0 for the cheapest action; a near-tie of one temperature is −0.69, a predicted collision (~1000 at T 0.15)
    about −8.8, so a fatal action stays far below the rest without its cost's raw size ruling a squared loss.
    """
    return (-np.log1p((costs - costs.min(axis=1, keepdims=True)) / temperature)).astype(np.float32)


class LabelledBuffer:
    """A ring buffer of observations and their imitation targets, for replayed imitation minibatches.

    Images stay uint8 (a 64×64 RGB-D state costs 16 KiB), so 100k states take about 1.6 GiB.

    Args:
        capacity: states kept (the oldest are overwritten).
        example: one batched observation (dict of arrays, batch first) fixing keys, shapes and dtypes.
        n_actions: width of the target distributions.
    """

    def __init__(self, capacity: int, example: dict[str, np.ndarray], n_actions: int) -> None:
        if capacity < 1:
            raise ConfigError("imitation_buffer: must be at least 1")
        self.capacity = capacity
        self.obs = {k: np.empty((capacity, *v.shape[1:]), dtype=v.dtype) for k, v in example.items()}
        self.targets = np.empty((capacity, n_actions), dtype=np.float32)
        self.fatal = np.zeros((capacity, n_actions), dtype=bool)
        self.size = 0
        self.written = 0
        """States added so far (overwritten ones included)."""
        self._next = 0

    def add(self, obs: dict[str, np.ndarray], targets: np.ndarray, fatal: np.ndarray | None = None) -> np.ndarray:
        """Appends a batch of states, their (N, A) target distributions and (N, A) bool fatal actions
        (:func:`fatal_actions`; None = none marked); returns their (N,) slots."""
        n = len(targets)
        idx = (self._next + np.arange(n)) % self.capacity
        for k, v in obs.items():
            self.obs[k][idx] = v
        self.targets[idx] = targets
        self.fatal[idx] = False if fatal is None else fatal
        self._next = int((self._next + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)
        self.written += n
        return idx

    def relabel(self, index: int, target: np.ndarray, fatal: np.ndarray) -> None:
        """Replace the (A,) target and fatal mask of the state in slot ``index``."""
        self.targets[index] = target
        self.fatal[index] = fatal

    def sample(self, batch_size: int,
               rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor]:
        """A uniform minibatch ``(obs tensors, target tensor, fatal-action mask)``."""
        idx = rng.integers(0, self.size, size=min(batch_size, self.size))
        return ({k: torch.from_numpy(v[idx]) for k, v in self.obs.items()}, torch.from_numpy(self.targets[idx]),
                torch.from_numpy(self.fatal[idx]))


class LookaheadTargets:
    """Replaces each replayed state's target by the mean of its own and the next ``steps`` targets of its episode.

    A planner target prices the first action by the planner's best continuation, so a swerve the planner will
    need a moment later often costs next to nothing more when taken later, and the target at the moment the
    swerve should begin splits between straight and the turn (the "deferral" of docs/training.md, session 9).
    The targets of the states that follow along the learner's own path say where the planner ends up steering;
    averaging them in shifts mass onto the coming turn before it is urgent. The targets are also noisy from one
    decision to the next (consecutive targets differ by a total variation of ~0.2 on average), and the mean over
    a short window is a smoother function of the state. The average stops at the episode's end.

    The states are written to the buffer at once (so they are replayed at once with their own target) and their
    targets are replaced in place once ``steps`` more decisions have been labelled. Measured with β 0 (session 12,
    docs/training.md) it learned slower than the plain targets: the learner samples from a flat policy, so the
    next targets mostly correct its own next random moves.

    Args:
        buffer: the replay buffer the states were added to.
        steps: later decisions averaged in (≥ 1).
    """

    def __init__(self, buffer: LabelledBuffer, steps: int) -> None:
        if steps < 1:
            raise ConfigError("imitation_lookahead: must be at least 1 (0 = off)")
        self.buffer, self.steps = buffer, steps
        self._pending: list[_Window] = []  # oldest first, one per labelled decision; the oldest has waited longest

    def add(self, slots: np.ndarray, targets: np.ndarray) -> None:
        """Record the (N,) buffer ``slots`` just written with their (N, A) ``targets``, one per instance, and add
        these targets to the states of the same episodes still waiting."""
        for window in self._pending:
            window.total[window.alive] += targets[window.alive]
            window.count[window.alive] += 1
        self._pending.append(_Window(slots.copy(), self.buffer.written - len(slots), targets.astype(np.float64),
                                     np.ones(len(slots)), np.ones(len(slots), dtype=bool)))
        if len(self._pending) > self.steps:  # the oldest has now seen its ``steps`` later decisions
            self._finish(self._pending.pop(0))

    def end(self, done: np.ndarray) -> None:
        """The instances where ``done`` start a new episode: their later targets are not averaged in."""
        for window in self._pending:
            window.alive &= ~done

    def _finish(self, window: _Window) -> None:
        if self.buffer.written - window.position > self.buffer.capacity:
            return  # overwritten meanwhile
        self.buffer.targets[window.slots] = (window.total / window.count[:, None]).astype(np.float32)


@dataclass
class _Window:
    """One labelled decision's states waiting in :class:`LookaheadTargets` for their later targets."""

    slots: np.ndarray
    """(N,) buffer slots of the states."""
    position: int
    """The first state's place in the buffer's write order."""
    total: np.ndarray
    """(N, A) sum of the targets averaged in so far."""
    count: np.ndarray
    """(N,) how many targets that sum holds."""
    alive: np.ndarray
    """(N,) bool: the instance's episode has not ended since."""


class PhotometricJitter:
    """Random photometric changes to the ``rgb`` image of replayed minibatches (data augmentation).

    The suite's test split holds (layout, obstacle, lighting) combinations never seen in training, so a
    policy that recognises obstacles by their colour under the training light drives into them under a new
    one. Jittering brightness, contrast and colour balance, and now and then removing the colour image
    altogether (flat grey), pushes the policy to rely on what lighting does not change: the depth image and
    the shapes in the colour one (image augmentation as in RAD, Laskin et al. 2020). Depth and vector keys
    are left alone.

    Args:
        strength: ``s`` of the log-uniform factors, per sample: brightness ``exp(U(−s, s))``, contrast about the
            image mean ``exp(U(−s/2, s/2))``, per-channel gain ``exp(U(−s/3, s/3))``; 0 = none of these.
        dropout: probability that a sample's colour image is replaced by flat grey (its mean).

    Raises:
        ConfigError: a negative strength or a dropout outside [0, 1].
    """

    def __init__(self, strength: float, dropout: float = 0.0) -> None:
        if strength < 0:
            raise ConfigError("imitation_augment: must not be negative")
        if not 0.0 <= dropout <= 1.0:
            raise ConfigError("imitation_rgb_dropout: must be in [0, 1]")
        self.strength = strength
        self.dropout = dropout

    @property
    def active(self) -> bool:
        """Whether a call changes anything."""
        return self.strength > 0 or self.dropout > 0

    def __call__(self, obs: dict[str, torch.Tensor], rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """``obs`` with its channel-first uint8 ``rgb`` (B, 3, H, W) jittered (other keys unchanged)."""
        rgb = obs.get("rgb")
        if not self.active or rgb is None or rgb.dtype != torch.uint8 or rgb.ndim != 4 or rgb.shape[1] != 3:
            return obs
        n, s = rgb.shape[0], self.strength
        x = rgb.float()
        mean = x.mean(dim=(1, 2, 3), keepdim=True)
        contrast = torch.from_numpy(np.exp(rng.uniform(-s / 2, s / 2, (n, 1, 1, 1)))).float()
        gain = np.exp(rng.uniform(-s, s, (n, 1, 1, 1)) + rng.uniform(-s / 3, s / 3, (n, 3, 1, 1)))
        x = ((x - mean) * contrast + mean) * torch.from_numpy(gain).float()
        drop = torch.from_numpy(rng.random(n) < self.dropout)
        if drop.any():
            x[drop] = mean[drop].expand(-1, 3, *x.shape[2:])
        return {**obs, "rgb": x.round_().clamp_(0, 255).to(torch.uint8)}


def fatal_actions(costs: np.ndarray, margin: float) -> np.ndarray:
    """(N, A) bool: the actions whose planner cost exceeds the row's cheapest by more than ``margin``
    (with the planner's costs, a predicted collision or trap; the cheapest action is never fatal)."""
    return costs - costs.min(axis=1, keepdims=True) > margin


def imitation_loss(logits: torch.Tensor, targets: torch.Tensor, fatal: torch.Tensor | None = None,
                   fatal_coef: float = 0.0, sharp_weight: float = 0.0, regression: bool = False) -> torch.Tensor:
    """Mean cross-entropy of the policy's logits to (N, A) target distributions (one-hot: the expert's actions),
    plus ``fatal_coef`` times the unlikelihood ``−log(1 − π(fatal))`` of the (N, A) bool ``fatal`` actions.

    The cross-entropy pushes an action's probability down only by as much as it exceeds its (near-zero)
    target, which in a state with one safe action among several near-tied fatal ones leaves real mass on
    the fatal ones; the unlikelihood term (Welleck et al. 2020) grows without bound as that mass nears 1.
    Every row must keep at least one action that is not fatal (:func:`fatal_actions` guarantees it).

    With ``sharp_weight`` w > 0 the cross-entropy is a weighted mean whose row weights grow linearly from 1
    (a uniform target) to 1 + w (a one-hot one) with the target's largest probability: the few states where
    the planner is sure (one action clearly best) count more than the many near-ties of an open road.

    With ``regression`` the targets are :func:`cost_logits` and the loss is half the mean squared error between
    them and the logits, both centred over the actions (a softmax ignores a common shift). A squared loss
    learns the conditional mean, so where the camera cannot tell states apart the logits become minus the
    *expected* cost of each action and their arg-max is the action of least expected cost, while the
    cross-entropy learns the mean soft target, whose arg-max is the action most often near the best even if it
    is fatal in some of those states. ``sharp_weight`` does not apply to it.
    """
    log_probs = torch.log_softmax(logits, dim=1)
    if regression:
        error = logits - targets
        loss = 0.5 * (error - error.mean(dim=1, keepdim=True)).pow(2).mean()
    else:
        loss = _cross_entropy(log_probs, targets, sharp_weight)
    if fatal is not None and fatal_coef > 0:
        log_safe = torch.logsumexp(log_probs.masked_fill(fatal, float("-inf")), dim=1)  # log(1 − π(fatal))
        loss = loss - fatal_coef * log_safe.mean()
    return loss


def _cross_entropy(log_probs: torch.Tensor, targets: torch.Tensor, sharp_weight: float) -> torch.Tensor:
    """The (weighted) mean cross-entropy of :func:`imitation_loss`."""
    cross_entropy = -(targets * log_probs).sum(dim=1)
    if sharp_weight > 0:
        uniform = 1.0 / targets.shape[1]
        weights = 1.0 + sharp_weight * (targets.max(dim=1).values - uniform) / (1.0 - uniform)
        return (weights * cross_entropy).sum() / weights.sum()
    return cross_entropy.mean()
