"""How well can a policy fit the planner's labels? An offline diagnostic for the imitation warm start.

Three commands:

``collect``: a trained checkpoint drives the suite (greedy, with the planner's action executed
instead at a rate ``--mix``, as in the DAgger warm start) and every visited state is stored with
the planner's per-action costs: ``--train-steps`` decisions of 16 envs on the training split and
``--test-steps`` on the test split, into one ``.npz``.

``fit``: a fresh policy (any registered encoder) learns the soft targets of the training-split
states offline (the recipe's loss, temperature and optimiser); every quarter of ``--updates`` it
reports, on the first 4,000 fitted states, on the last 4,000 training-split states (held out) and
on the test-split states: the KL divergence to the targets, agreement with the planner's choice,
the share of greedy choices within 0.1 cost units of the cheapest ("near") and above 250 where the
cheapest is below 100 ("fatal"), and among the states where some action costs more than 250 above the
cheapest ("critical"), the share whose greedy choice is such an action ("critical_fatal").
``--checkpoint`` instead scores a trained policy on the same data (no fitting).

``noise``: how much the targets change between consecutive decisions of one episode (the label noise that
bounds any fit from below).

Example::

    python benchmarks/imitation_fit.py collect runs/pretrained_s2 --out /tmp/labels.npz
    python benchmarks/imitation_fit.py fit /tmp/labels.npz --encoder paper_cnn --updates 3000
    python benchmarks/imitation_fit.py fit /tmp/labels.npz --checkpoint runs/pretrained_s2
    python benchmarks/imitation_fit.py noise /tmp/labels.npz

The figures in docs/training.md ("What limits the imitation") come from these commands.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from visnav.algos.envs import make_vector_env
from visnav.algos.imitation import ExpertLabeller, fatal_actions, imitation_loss, soft_targets
from visnav.algos.torch_base import load_policy, make_policy, obs_tensor

KEYS = ("rgb", "depth", "state", "route")
N_ENVS = 16
HELD_OUT = 4000
FATAL = 250.0  # cost above the cheapest action's that marks an action fatal (a predicted collision or trap)


def collect(checkpoint: str, out: str, train_steps: int, test_steps: int, mix: float, temperature: float,
            seed: int, extra_keys: tuple[str, ...] = ()) -> None:
    """Drives ``checkpoint`` on both splits and saves states with the planner's action costs.

    ``extra_keys`` are observation keys stored beside the policy's own (e.g. the privileged ``objects``), so that
    ``fit --keys`` can ask how well the labels are predicted from information the camera does not give.
    """
    policy, meta = load_policy(checkpoint)
    env_kwargs = dict(meta["config"]["env_kwargs"])
    policy_keys = list(env_kwargs["observation_keys"])
    stored = list(dict.fromkeys([*KEYS, *extra_keys]))
    env_kwargs["observation_keys"] = list(dict.fromkeys([*policy_keys, *stored]))
    rng = np.random.default_rng(seed)
    data: dict[str, np.ndarray] = {}
    for split, steps, env_seed in (("train", train_steps, seed), ("test", test_steps, seed + 1)):
        envs = make_vector_env("VisNav-Suite-v0", N_ENVS, {**env_kwargs, "split": split})
        labeller = ExpertLabeller(envs, temperature)
        obs, _ = envs.reset(seed=env_seed)
        states: dict[str, list[np.ndarray]] = {k: [] for k in stored}
        costs, ended = [], []
        start = time.perf_counter()
        for _ in range(steps):
            with torch.no_grad():
                action = policy(obs_tensor({k: obs[k] for k in policy_keys}))[0].argmax(1).numpy()
            label, _ = labeller()
            for k in stored:
                states[k].append(obs[k].copy())
            costs.append(labeller.costs.copy())
            obs, _, terminated, truncated, _ = envs.step(np.where(rng.random(N_ENVS) < mix, label, action))
            ended.append(terminated | truncated)
        envs.close()
        print(f"{split}: {steps * N_ENVS} states in {time.perf_counter() - start:.0f} s", flush=True)
        data.update({f"{split}/{k}": np.concatenate(v) for k, v in states.items()})
        data[f"{split}/costs"] = np.concatenate(costs)
        data[f"{split}/done"] = np.concatenate(ended)  # the episode ended right after this state
    np.savez(out, **data)


def label_noise(data_path: str, temperature: float) -> None:
    """How much the soft targets change from one decision to the next along the driven paths.

    Rows of a collection are decision-major (16 instances per decision). For consecutive states of one
    episode (67 ms apart) it prints the mean KL divergence and total variation between their targets, how often
    the arg-max changes, and the KL of each target to the mean of its two neighbours' — a rough floor for any
    policy that is a smooth function of the state; then, for the states whose target puts > 0.9 on one action,
    the mass the targets 1, 2 and 5 decisions later put on that action.
    """
    data = np.load(data_path)
    for split in ("train", "test"):
        if f"{split}/done" not in data:
            raise SystemExit(f"{data_path} has no episode ends: collect it again with this version of the script")
        costs, done = data[f"{split}/costs"], data[f"{split}/done"]
        n = len(costs) // N_ENVS
        targets = soft_targets(costs[:n * N_ENVS], temperature).reshape(n, N_ENVS, -1).astype(np.float64)
        ended = done[:n * N_ENVS].reshape(n, N_ENVS)
        row = _noise_row(targets, ended)
        print(split, {k: round(float(v), 3) for k, v in row.items()}, flush=True)


def _noise_row(targets: np.ndarray, ended: np.ndarray) -> dict[str, float]:
    """The :func:`label_noise` figures of (decisions, instances, A) ``targets`` with their episode ends."""
    n = len(targets)
    log = np.log(np.clip(targets, 1e-12, None))

    def kl(p: np.ndarray, log_p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return (p * (log_p - np.log(np.clip(q, 1e-12, None)))).sum(-1)

    same = ~ended[:-1]  # state t and t + 1 belong to one episode
    both = same[:-1] & same[1:]
    argmax = targets.argmax(-1)
    row = {"entropy": -(targets * log).sum(-1).mean(),
           "kl_next": kl(targets[:-1], log[:-1], targets[1:])[same].mean(),
           "tv_next": 0.5 * np.abs(targets[1:] - targets[:-1]).sum(-1)[same].mean(),
           "argmax_kept": (argmax[1:] == argmax[:-1])[same].mean(),
           "kl_to_neighbours": kl(targets[1:-1], log[1:-1], 0.5 * (targets[:-2] + targets[2:]))[both].mean()}
    sure = targets.max(-1) > 0.9
    for lag in (1, 2, 5):
        alive = np.ones((n - lag, targets.shape[1]), dtype=bool)
        for j in range(lag):
            alive &= ~ended[j:n - lag + j]
        later = np.take_along_axis(targets[lag:], argmax[:-lag, :, None], -1)[..., 0]
        mask = sure[:-lag] & alive
        row[f"sure_mass_after_{lag}"] = later[mask].mean() if mask.any() else float("nan")
    return row


def scores(policy: torch.nn.Module, obs: dict[str, np.ndarray], costs: np.ndarray, temperature: float) -> dict:
    """KL to the soft targets, agreement, near and fatal shares of ``policy``'s greedy choices."""
    with torch.no_grad():
        logits = torch.cat([policy({k: torch.from_numpy(v[i:i + 512]) for k, v in obs.items()})[0]
                            for i in range(0, len(costs), 512)])
    targets = torch.from_numpy(soft_targets(costs, temperature))
    kl = (targets * (targets.clamp_min(1e-12).log() - torch.log_softmax(logits, 1))).sum(1).mean().item()
    greedy = logits.argmax(1).numpy()
    chosen = costs[np.arange(len(greedy)), greedy]
    best = costs.min(1)
    fatal = fatal_actions(costs, FATAL)
    critical = fatal.any(1)
    return {"kl": round(kl, 3), "agree": round(float((greedy == costs.argmin(1)).mean()), 3),
            "near": round(float((chosen - best < 0.1).mean()), 3),
            "fatal": round(float(((chosen > FATAL) & (best < 100)).mean()), 4),
            "critical_fatal": round(float(fatal[critical, greedy[critical]].mean()), 4)}


def fit(data_path: str, encoder: str, updates: int, lr: float, batch: int, temperature: float, seed: int,
        checkpoint: str | None, fatal_coef: float, keys: tuple[str, ...] = KEYS, fit_states: int = 0,
        aux_cost_coef: float = 0.0) -> None:
    """Fits a fresh policy on observation ``keys`` to the training-split targets (or scores ``checkpoint``),
    printing held-out scores. Without an image key the fresh policy is an MLP over the vector keys.

    ``fit_states`` > 0 fits only the first that many states (a learning curve over the amount of data);
    ``aux_cost_coef`` > 0 adds a linear head on the shared features that regresses every action's
    ``log1p((c − min c) / temperature)`` (mean squared error, that weight), an auxiliary task that only shapes the
    features the actor reads."""
    torch.set_num_threads(1)
    data = np.load(data_path)
    if checkpoint is not None:
        keys = KEYS
    missing = [k for k in keys if f"train/{k}" not in data]
    if missing:
        raise SystemExit(f"{data_path} holds no {', '.join(missing)} (collect it with --extra-keys)")
    train = {k: data[f"train/{k}"] for k in keys}
    test = {k: data[f"test/{k}"] for k in keys}
    train_costs, test_costs = data["train/costs"], data["test/costs"]
    n_fit = len(train_costs) - HELD_OUT
    n_fit = min(n_fit, fit_states) if fit_states > 0 else n_fit

    def part(obs: dict[str, np.ndarray], sl: slice) -> dict[str, np.ndarray]:
        return {k: v[sl] for k, v in obs.items()}

    def report(label: str) -> None:
        print(label, "fit", scores(policy, part(train, slice(0, HELD_OUT)), train_costs[:HELD_OUT], temperature),
              "held-out", scores(policy, part(train, slice(n_fit, None)), train_costs[n_fit:], temperature),
              "test", scores(policy, test, test_costs, temperature), flush=True)

    if checkpoint is not None:
        policy = load_policy(checkpoint)[0]
        report(checkpoint)
        return
    torch.manual_seed(seed)
    envs = make_vector_env("VisNav-Suite-v0", 1, {"split": "train", "observation_keys": list(keys)})
    policy = make_policy(envs.single_observation_space, envs.single_action_space, encoder, channels_last=True)
    envs.close()
    aux_head = torch.nn.Linear(policy.fused_dim, train_costs.shape[1]) if aux_cost_coef > 0 else None
    params = [*policy.parameters(), *(aux_head.parameters() if aux_head is not None else ())]
    optimizer = torch.optim.Adam(params, lr=lr, eps=1e-5)
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    for update in range(1, updates + 1):
        idx = rng.integers(0, n_fit, batch)
        features = policy.features({k: torch.from_numpy(v[idx]) for k, v in train.items()})
        costs = train_costs[idx]
        loss = imitation_loss(policy.actor(features), torch.from_numpy(soft_targets(costs, temperature)),
                              torch.from_numpy(fatal_actions(costs, FATAL)), fatal_coef)
        if aux_head is not None:
            excess = torch.from_numpy(np.log1p((costs - costs.min(1, keepdims=True)) / temperature)).float()
            loss = loss + aux_cost_coef * (aux_head(features) - excess).pow(2).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 10.0)
        optimizer.step()
        if update % max(1, updates // 4) == 0:
            name = encoder if policy.layout.images else "mlp"
            report(f"{name} update {update} ({time.perf_counter() - start:.0f} s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="drive a checkpoint and store planner-labelled states")
    c.add_argument("checkpoint", help="checkpoint file or run folder of an improved-reinforce run")
    c.add_argument("--out", required=True, help="output .npz")
    c.add_argument("--train-steps", type=int, default=2500, help="decisions of 16 envs on the training split")
    c.add_argument("--test-steps", type=int, default=700, help="decisions of 16 envs on the test split")
    c.add_argument("--mix", type=float, default=0.3, help="share of decisions where the planner's action is executed")
    c.add_argument("--temperature", type=float, default=0.15, help="soft-target temperature (cost units)")
    c.add_argument("--seed", type=int, default=123, help="env and mixing seed")
    c.add_argument("--extra-keys", default="", help="comma-separated observation keys stored beside rgb, depth, "
                   "state and route (e.g. objects, past_depth, scan)")
    f = sub.add_parser("fit", help="fit a fresh policy offline (or score a checkpoint) on collected states")
    f.add_argument("data", help="the .npz written by collect")
    f.add_argument("--encoder", default="paper_cnn", help="registered image encoder of the fresh policy")
    f.add_argument("--updates", type=int, default=3000, help="Adam updates")
    f.add_argument("--lr", type=float, default=5e-4, help="Adam learning rate")
    f.add_argument("--batch", type=int, default=128, help="minibatch size")
    f.add_argument("--temperature", type=float, default=0.15, help="soft-target temperature (cost units)")
    f.add_argument("--seed", type=int, default=0, help="initialisation and sampling seed")
    f.add_argument("--fatal-coef", type=float, default=0.0,
                   help="weight of the unlikelihood of fatal actions (the recipe's imitation_fatal_coef)")
    f.add_argument("--checkpoint", help="score this trained policy instead of fitting one")
    f.add_argument("--fit-states", type=int, default=0, help="fit only the first N training-split states (0 = all "
                   "but the held-out 4,000)")
    f.add_argument("--aux-cost-coef", type=float, default=0.0, help="weight of an auxiliary head regressing every "
                   "action's log1p(excess cost / temperature) from the shared features (0 = off)")
    f.add_argument("--keys", default=",".join(KEYS), help="comma-separated observation keys of the fresh policy "
                   "(without an image key it is an MLP, e.g. state,route,objects)")
    n = sub.add_parser("noise", help="how much the soft targets change between consecutive decisions")
    n.add_argument("data", help="the .npz written by collect")
    n.add_argument("--temperature", type=float, default=0.15, help="soft-target temperature (cost units)")
    args = parser.parse_args()
    if args.command == "noise":
        label_noise(args.data, args.temperature)
    elif args.command == "collect":
        collect(args.checkpoint, args.out, args.train_steps, args.test_steps, args.mix, args.temperature, args.seed,
                _key_list(args.extra_keys))
    else:
        fit(args.data, args.encoder, args.updates, args.lr, args.batch, args.temperature, args.seed, args.checkpoint,
            args.fatal_coef, _key_list(args.keys), args.fit_states, args.aux_cost_coef)


def _key_list(text: str) -> tuple[str, ...]:
    return tuple(k.strip() for k in text.split(",") if k.strip())


if __name__ == "__main__":
    main()
