"""Explained variance of a checkpoint's critic on its own sampled rollouts (experiment, not product)."""
import sys, json, torch, numpy as np
torch.set_num_threads(1)
from visnav.algos.torch_base import load_policy, obs_tensor
from visnav.algos.envs import make_vector_env
path = sys.argv[1]; T = 48000
policy, meta = load_policy(path); cfg = meta["config"]
envs = make_vector_env(cfg["env_id"], 16, cfg["env_kwargs"], "native")
obs, _ = envs.reset(seed=12345)
g = torch.Generator().manual_seed(0)
V, R, D, C = [], [], [], []
for t in range(T // 16):
    with torch.no_grad():
        logits, v = policy(obs_tensor(obs))
    a = torch.multinomial(torch.softmax(logits, -1), 1, generator=g).squeeze(-1).numpy()
    obs, r, term, trunc, info = envs.step(a)
    V.append(v.numpy()); R.append(r * cfg["reward_scale"]); D.append(term | trunc)
    C.append(np.array([bool(x) for x in info.get("collision", np.zeros(16))]) & term)
V, R, D, C = map(np.array, (V, R, D, C))
G = np.zeros_like(R); run = V[-1].copy()
for t in range(len(R) - 1, -1, -1):
    run = R[t] + cfg["gamma"] * (1 - D[t]) * run; G[t] = run
ok = slice(0, len(R) - 200)  # drop the tail, whose returns are bootstrapped
ev = 1 - np.var((G - V)[ok]) / np.var(G[ok])
# steps within 50 decisions before a collision
pre = np.zeros_like(D, dtype=bool)
for t, i in zip(*np.nonzero(C)):
    s = t
    while s >= 0 and s > t - 50 and not (D[s - 1, i] if s > 0 else True):
        pre[s, i] = True; s -= 1
    pre[t, i] = True
pre_ok = pre[ok]
print(json.dumps({"ev": float(ev), "collisions": int(C.sum()), "episodes": int(D.sum()),
                  "value_pre_collision": float(V[ok][pre_ok].mean()) if pre_ok.any() else None,
                  "return_pre_collision": float(G[ok][pre_ok].mean()) if pre_ok.any() else None,
                  "value_other": float(V[ok][~pre_ok].mean()), "return_other": float(G[ok][~pre_ok].mean()),
                  "ev_pre_collision": float(1 - np.var((G - V)[ok][pre_ok]) / np.var(G[ok][pre_ok])) if pre_ok.sum() > 2 else None}))
