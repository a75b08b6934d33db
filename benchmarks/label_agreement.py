"""How sure is a policy where the planner is sure? Policy vs planner targets along the policy's own episodes.

The policy drives its greedy episodes on the sim test split (one per scenario, the training-time evaluation's
seeds) while the planner labels every state it reaches, exactly as the imitation warm start does (soft
targets at the given temperature). Reported: the entropy and largest probability of both distributions; in
the states where the target is sure (largest probability > 0.5 / > 0.9), the policy's mass on the target's
action; in the states where the target is sure of a turn, the mass each puts on that side and on the other,
and where the policy's greedy action goes; and, per kind of failure, the same in the 10–40 decisions before
the episode ended (where session 10 found the policy deferring, docs/training.md).

Example::

    python benchmarks/label_agreement.py visnav/assets/pretrained --episodes 200
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from visnav.algos.envs import finished_episodes
from visnav.algos.evaluation import Evaluator
from visnav.algos.imitation import ExpertLabeller
from visnav.algos.torch_base import load_policy, obs_tensor

#: turning side of each discrete action (left +1, right −1; straight and brake 0)
SIDE = np.array([0, 1, -1, 1, -1, 0])


def drive(path: str, episodes: int, temperature: float) -> dict[str, np.ndarray | list]:
    """Per decision (T, N): the policy's probabilities, the planner's targets and choice, the greedy action;
    per episode: its last decision, success and failure kind."""
    policy, meta = load_policy(path)
    env_kwargs = {**meta["config"]["env_kwargs"], "split": "test"}
    evaluator = Evaluator("VisNav-Suite-v0", env_kwargs, episodes, 1_000_000)
    env = evaluator.env
    labeller = ExpertLabeller(env, temperature)
    obs, _ = env.reset(seed=1_000_000, options={"instances": list(range(episodes))})
    probs, targets, actions, choices, ended = [], [], [], [], {}
    try:
        while len(ended) < episodes:
            with torch.no_grad():
                p = torch.softmax(policy(obs_tensor(obs))[0], 1).numpy()
            choice, target = labeller()
            choices.append(choice)
            probs.append(p)
            targets.append(target)
            actions.append(p.argmax(1))
            obs, _, _, _, info = env.step(actions[-1])
            for i, _, _, success in finished_episodes(info):
                final = info["final_info"][i]
                kind = final.get("collision_kind") or ("time-out" if final.get("timeout") else "other")
                ended.setdefault(i, (len(probs) - 1, bool(success), kind))
    finally:
        evaluator.close()
    order = range(episodes)
    return {"probs": np.stack(probs), "targets": np.stack(targets), "actions": np.stack(actions),
            "choices": np.stack(choices), "end": np.array([ended[i][0] for i in order]),
            "success": np.array([ended[i][1] for i in order]),
            "kind": [ended[i][2] for i in order]}


def entropy(q: np.ndarray) -> np.ndarray:
    return -(q * np.log(q + 1e-12)).sum(-1)


def report(d: dict) -> None:
    p_all, t_all, a_all, end = d["probs"], d["targets"], d["actions"], d["end"]
    steps = np.arange(p_all.shape[0])[:, None]
    alive = steps <= end[None]
    p, t, a = p_all[alive], t_all[alive], a_all[alive]
    mode = t.argmax(1)
    rows = np.arange(len(mode))
    print(f"success {100 * d['success'].mean():.1f} % over {len(end)} episodes, {alive.sum()} decisions")
    print(f"entropy: policy {entropy(p).mean():.2f}, target {entropy(t).mean():.2f} (uniform {np.log(6):.2f}); "
          f"largest probability: policy {p.max(1).mean():.2f}, target {t.max(1).mean():.2f}")
    for sure in (0.5, 0.9):
        s = t.max(1) > sure
        print(f"target > {sure} ({100 * s.mean():.1f} % of decisions): policy mass on its action "
              f"{p[rows, mode][s].mean():.2f} (target {t.max(1)[s].mean():.2f})")
    turn = (t.max(1) > 0.5) & (SIDE[mode] != 0)
    same, other = SIDE[None] == SIDE[mode][:, None], SIDE[None] == -SIDE[mode][:, None]
    print(f"target > 0.5 on a turn ({100 * turn.mean():.1f} %): mass on that side / the other — policy "
          f"{(p * same).sum(1)[turn].mean():.2f} / {(p * other).sum(1)[turn].mean():.2f}, target "
          f"{(t * same).sum(1)[turn].mean():.2f} / {(t * other).sum(1)[turn].mean():.2f}; greedy action "
          f"straight {np.mean(a[turn] == 0):.0%}, that side {np.mean(SIDE[a[turn]] == SIDE[mode[turn]]):.0%}, "
          f"the other {np.mean(SIDE[a[turn]] == -SIDE[mode[turn]]):.0%}, brake {np.mean(a[turn] == 5):.0%}")
    won = alive & d["success"][None]
    print(f"greedy straight in successful episodes: policy {np.mean(a_all[won] == 0):.0%}, "
          f"planner's choice {np.mean(d['choices'][won] == 0):.0%}")
    print("10–40 decisions before a failure's end, by kind:")
    for kind in sorted(set(k for k, ok in zip(d["kind"], d["success"], strict=True) if not ok)):
        eps = [i for i, (k, ok) in enumerate(zip(d["kind"], d["success"], strict=True)) if not ok and k == kind]
        cells = [(s, i) for i in eps for s in range(max(0, end[i] - 40), max(0, end[i] - 10))]
        if not cells:
            continue
        s, i = np.array(cells).T
        pw, tw, aw = p_all[s, i], t_all[s, i], a_all[s, i]
        mw = tw.argmax(1)
        print(f"  {kind:15s} {len(eps):3d} episodes: entropy policy {entropy(pw).mean():.2f} / target "
              f"{entropy(tw).mean():.2f}, policy mass on the target's action {pw[np.arange(len(mw)), mw].mean():.2f} "
              f"(target {tw.max(1).mean():.2f}), greedy agreement {np.mean(aw == mw):.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", help="an improved-reinforce checkpoint, run folder or visnav/assets/pretrained")
    parser.add_argument("--episodes", type=int, default=200, help="test scenarios (the first N)")
    parser.add_argument("--temperature", type=float, default=0.15, help="of the planner's soft targets")
    args = parser.parse_args()
    torch.set_num_threads(1)
    start = time.perf_counter()
    report(drive(args.checkpoint, args.episodes, args.temperature))
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
