"""Greedy vs temperature-sampled success of a checkpoint on sim/train (experiment, not product)."""
import sys, json, torch, numpy as np
torch.set_num_threads(1)
from visnav.algos.torch_base import load_policy, obs_tensor
from visnav.eval.runner import evaluate, ActAgent
path, temps = sys.argv[1], [float(t) for t in sys.argv[2].split(",")]
n = int(sys.argv[3]) if len(sys.argv) > 3 else 800
policy, meta = load_policy(path)
policy.eval()
kw = meta["config"]["env_kwargs"]
kw = {k: v for k, v in kw.items() if k != "split"}
for T in temps:
    g = torch.Generator().manual_seed(0)
    ents = []
    def act(obs):
        with torch.no_grad():
            logits, _ = policy(obs_tensor(obs))
        if T == 0:
            return logits.argmax(-1).numpy()
        p = torch.softmax(logits / T, -1)
        ents.append(float(-(p * p.clamp_min(1e-12).log()).sum(-1).mean()))
        return torch.multinomial(p, 1, generator=g).squeeze(-1).numpy()
    traces = evaluate(lambda env: ActAgent(act), "sim", "train", episodes=n, env_kwargs=kw, progress=False)
    outs = ["success" if t.success else "collision" if t.collision else "other" for t in traces]
    succ = np.mean([o == "success" for o in outs]) * 100
    coll = np.mean([o == "collision" for o in outs]) * 100
    print(json.dumps({"T": T, "success": succ, "collision": coll, "entropy": np.mean(ents) if ents else 0}), flush=True)
