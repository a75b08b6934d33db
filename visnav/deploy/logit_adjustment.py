"""Post-hoc logit adjustment: take the policy's average preference for each action out of its greedy choice.

An imitator of soft targets learns an output that is close to uniform wherever the planner's first-action
costs nearly tie (docs/research-log.md), and its arg-max then falls on the action it favours
on average — straight — where the planner would already drift aside. Logit adjustment (Menon et al. 2021,
"Long-tail learning via logit adjustment") removes a learned class prior from a classifier's scores:
``logits(a) − τ · log π̄(a)``, with π̄ the policy's mean action distribution over the states it drives
itself. The shift is the same for every state, so it is folded into the bias of the actor's output layer: the
adjusted checkpoint is an ordinary one, and ``visnav evaluate``, ``visnav export`` (ONNX) and
``visnav.load_agent`` all drive the adjusted policy at no extra cost.

π̄ and the choice of τ come from the suite's *training* split only (greedy episodes, one per scenario, through
the one evaluation loop, :class:`visnav.eval.runner.Evaluator`), so the test split stays untouched by the
selection (other envs: the run's own env, on the training-time evaluation's instances).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from visnav.algos.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from visnav.algos.torch_base import load_policy, obs_tensor
from visnav.config import ConfigError
from visnav.eval.runner import EVAL_SEED, ActAgent, Evaluator

#: Seed of the greedy episodes (every evaluation's, so these figures compare with the training-time and
#: ``visnav evaluate`` figures of the same scenarios).
EPISODE_SEED = EVAL_SEED
#: The env whose scenarios are split into training and test sets.
SUITE_ENV = "VisNav-Suite-v0"


def actor_output_bias_key(tensors: dict[str, torch.Tensor]) -> str:
    """The name of the actor's output-layer bias among a checkpoint's tensors (``policy/actor.<last>.bias``)."""
    found = [(int(m.group(1)), k) for k in tensors if (m := re.fullmatch(r"policy/actor\.(\d+)\.bias", k))]
    if not found:
        raise CheckpointError("the checkpoint has no actor output layer (policy/actor.<i>.bias)")
    return max(found)[1]


def greedy_success(policy: torch.nn.Module, env_id: str, env_kwargs: dict[str, Any], episodes: int,
                   shift: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Greedy success of ``policy`` (its logits plus ``shift``), one episode on each of ``episodes`` instances.

    On the suite the instances are the first ``episodes`` scenarios of ``env_kwargs["split"]``.

    Returns:
        ``(each instance's success flag, the mean softmax of the unshifted policy over every decision driven)``.
    """
    offset = torch.zeros(1) if shift is None else torch.as_tensor(shift, dtype=torch.float32)
    total, count = 0.0, 0

    def act(obs) -> np.ndarray:
        nonlocal total, count
        with torch.no_grad():
            logits = policy(obs_tensor(obs))[0]
        total = total + torch.softmax(logits, 1).sum(0).double()
        count += logits.shape[0]
        return (logits + offset).argmax(1).numpy()

    evaluator = Evaluator(env_id, env_kwargs, episodes, EPISODE_SEED)
    try:
        flags = [episode.success for episode in evaluator.run(ActAgent(act))]
    finally:
        evaluator.close()
    if None in flags:
        raise CheckpointError(f"{env_id} reports no success flag for every episode; cannot compare adjustments")
    return np.array(flags, dtype=bool), (total / count).numpy()


def paired_p_value(a: np.ndarray, b: np.ndarray) -> float:
    """Exact McNemar p-value (two-sided) that two success vectors on the same instances differ."""
    from statsmodels.stats.contingency_tables import mcnemar

    table = [[int(np.sum(a & b)), int(np.sum(a & ~b))], [int(np.sum(~a & b)), int(np.sum(~a & ~b))]]
    return float(mcnemar(table, exact=True).pvalue)


def adjustment(prior: np.ndarray, tau: float) -> np.ndarray:
    """The shift ``−τ · log π̄`` added to the logits (centred, so the logits keep their mean)."""
    shift = -tau * np.log(np.asarray(prior, dtype=np.float64))
    return (shift - shift.mean()).astype(np.float32)


def adjust_checkpoint(checkpoint: str | Path, out_dir: str | Path, taus: list[float], episodes: int = 800,
                      alpha: float = 0.05, progress: Any = None, trust_env_module: bool = False) -> dict[str, Any]:
    """Estimates the policy's action prior, picks τ on the training split, writes the adjusted checkpoint.

    Args:
        checkpoint: an ``improved-reinforce`` / ``reinforce`` checkpoint (compressed or not) with discrete actions.
        out_dir: folder for the adjusted checkpoint (one ``step_*.safetensors`` + ``.json`` pair).
        taus: candidate strengths; with more than one, each is driven on the training split and the one
            with the highest success is kept (the smallest among equals). 0 means no adjustment; when 0 is
            a candidate, the best one replaces it only if it succeeds on significantly more scenarios
            (exact McNemar test on the same scenarios, p < ``alpha``), so noise does not pick a shift.
        episodes: training-split scenarios (the first N; the suite has 800) for the prior and each candidate.
        alpha: significance level of that test.
        progress: called with a one-line message after each evaluation (e.g. ``print``).
        trust_env_module: allow a checkpoint whose ``env_id`` is ``module:EnvId`` outside visnav to import that
            module (see :func:`visnav.algos.checkpoint.load_checkpoint`).

    Returns:
        A summary: the prior, every candidate's training-split success, the chosen τ, the written path.
    """
    if not taus or any(t < 0 for t in taus):
        raise ConfigError(f"taus must be a non-empty list of values >= 0, got {taus}")
    source = Path(checkpoint)
    folders = {source.resolve(), (source / "checkpoints").resolve()} if source.is_dir() else {source.resolve().parent}
    if Path(out_dir).resolve() in folders:
        raise ConfigError(f"--out {out_dir} would overwrite the checkpoint it adjusts; choose another folder")
    tensors, meta = load_checkpoint(checkpoint, trust_env_module)
    if "logit_adjustment" in meta:
        done = meta["logit_adjustment"]["tau"]
        raise CheckpointError(f"checkpoint {checkpoint} is already logit-adjusted (tau {done})")
    key = actor_output_bias_key(tensors)
    policy, _ = load_policy(checkpoint, trust_env_module)
    env_id = meta["config"]["env_id"]
    env_kwargs = dict(meta["config"].get("env_kwargs") or {})
    mode = env_kwargs.get("action_mode") or (env_kwargs.get("action") or {}).get("mode", "discrete")
    if mode != "discrete":
        raise CheckpointError(f"logit adjustment needs discrete actions; the run used action mode {mode!r}")
    if env_id == SUITE_ENV:
        env_kwargs["split"] = "train"
    flags = {}
    flags[0.0], prior = greedy_success(policy, env_id, env_kwargs, episodes)
    if progress:
        progress(f"tau 0: training-split success {100 * flags[0.0].mean():.1f} %; prior {np.round(prior, 3).tolist()}")
    if np.any(prior <= 0):
        raise ValueError("an action never has probability above 0; the prior cannot be taken out")
    for tau in sorted(set(taus) - {0.0}):
        flags[tau] = greedy_success(policy, env_id, env_kwargs, episodes, shift=adjustment(prior, tau))[0]
        if progress:
            progress(f"tau {tau:g}: training-split success {100 * flags[tau].mean():.1f} %")
    success = {t: float(f.mean()) for t, f in flags.items()}
    best = max(success[t] for t in set(taus))
    tau = min(t for t in set(taus) if success[t] == best)
    p_value = paired_p_value(flags[tau], flags[0.0]) if 0.0 in taus and tau != 0.0 else None
    if p_value is not None and p_value >= alpha:
        tau = 0.0
    weights = {k: v for k, v in tensors.items() if k.startswith("policy/")}
    bias = weights[key]
    weights[key] = (bias.float() + torch.from_numpy(adjustment(prior, tau))).to(bias.dtype)
    record = {"tau": tau, "prior": prior.tolist(), "env_id": env_id, "episodes": episodes,
              "split": env_kwargs.get("split"),
              "seed": EPISODE_SEED, "train_success": {f"{t:g}": success[t] for t in sorted(success)},
              "p_value_vs_0": p_value, "alpha": alpha,
              "source": str(checkpoint)}
    keep = {k: v for k, v in meta.items() if k in ("algo", "config", "compressed")}  # no optimizer: not resumable
    path = save_checkpoint(out_dir, int(meta.get("step", 0)), weights, {**keep, "logit_adjustment": record}, keep=1)
    return {**record, "checkpoint": str(path)}

