"""Table 9 on this machine: parameters, FLOPs, weight size, latency and peak memory of trained agents.

* ``params`` / ``weight_mb``: parameters of the network the agent acts with (float32 bytes, 10^6 B = 1 MB);
* ``flops_m``: FLOPs of one ``agent.act`` on one observation (``torch.utils.flop_counter``, 2 per
  multiply-add), in millions;
* ``act_median_ms`` / ``act_p95_ms``: wall clock of ``agent.act(raw observation)`` (conversion +
  forward), batch 1, one torch thread;
* ``ort_*`` (improved-reinforce / reinforce policies only): the policy exported to ONNX and run by
  ONNX Runtime on one thread, and the peak RSS of a fresh process that imports only numpy +
  onnxruntime, loads the model and runs 50 inferences (what a robot would hold);
* ``torch_peak_rss_mb``: the peak RSS of a fresh Python process that runs ``visnav.load_agent`` (which
  builds one env to read the spaces) and 50 ``act`` calls.
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from visnav.agents import PolicyAgent, load_agent
from visnav.bench.model import latency_ms, machine_info
from visnav.deploy import OnnxPolicy, export_onnx
from visnav.envs.config import env_config_from_kwargs
from visnav.envs.observations import observation_space

_HWM = """
def high_water_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
"""

# what a torch deployment holds: visnav.load_agent and an observation of the agent's env, built here as
# observation_for does, because importing this module would also load ONNX and count it
_TORCH_RSS = _HWM + """
import sys
import numpy as np
import torch
torch.set_num_threads(1)
import visnav
from visnav.envs.config import env_config_from_kwargs
from visnav.envs.observations import observation_space
agent = visnav.load_agent(sys.argv[1])
space = observation_space(env_config_from_kwargs("suite", dict(agent.env_kwargs)))
space.seed(0)
obs = {k: np.asarray(v) for k, v in space.sample().items()}
for _ in range(50):
    agent.act(obs)
print(high_water_mb())
"""

_ORT_RSS = _HWM + """
import sys
import numpy as np
import onnxruntime as ort
options = ort.SessionOptions()
options.intra_op_num_threads = 1
options.inter_op_num_threads = 1
session = ort.InferenceSession(sys.argv[1], sess_options=options, providers=["CPUExecutionProvider"])
feed = {i.name: np.zeros([d if isinstance(d, int) else 1 for d in i.shape], np.float32) for i in session.get_inputs()}
for _ in range(50):
    session.run(None, feed)
print(high_water_mb())
"""


def _subprocess_mb(script: str, *args: str) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=True, env=env)
    return float(out.stdout.strip().splitlines()[-1])


def observation_for(agent: Any, seed: int = 0) -> dict[str, np.ndarray]:
    """A random raw observation of the env the agent was trained on (its observation keys and camera)."""
    space = observation_space(env_config_from_kwargs("suite", dict(agent.env_kwargs)))
    space.seed(seed)
    return {k: np.asarray(v) for k, v in space.sample().items()}


def measure_agent(checkpoint: str | Path, runs: int = 100, torch_rss: bool = True) -> dict[str, Any]:
    """Every Table 9 figure of the agent saved at ``checkpoint`` (see the module docstring)."""
    torch.set_num_threads(1)
    agent = load_agent(checkpoint)
    cfg = agent.meta.get("config", {})
    h = int(agent.env_kwargs.get("height", 64))
    w = int(agent.env_kwargs.get("width", 64))
    obs = observation_for(agent)
    net = agent.policy
    params = sum(p.numel() for p in net.parameters())
    row: dict[str, Any] = {"algo": agent.meta.get("algo"), "encoder": cfg.get("encoder"), "resolution": f"{w}x{h}",
                           "params": int(params),
                           "weight_mb": sum(p.numel() * p.element_size() for p in net.parameters()) / 1e6}
    counter = FlopCounterMode(display=False)
    with counter:
        agent.act(obs)
    row["flops_m"] = counter.get_total_flops() / 1e6
    act = latency_ms(lambda: agent.act(obs), runs)
    row["act_median_ms"], row["act_p95_ms"] = act["median_ms"], act["p95_ms"]
    if isinstance(agent, PolicyAgent):
        with tempfile.TemporaryDirectory() as tmp:
            path = export_onnx(agent.policy, Path(tmp) / "policy.onnx")
            ort_policy = OnnxPolicy(path, intra_op_threads=1)
            feed = {k: v[None].astype(np.float32) for k, v in obs.items()}
            ort = latency_ms(lambda: ort_policy(feed), runs)
            row["ort_median_ms"], row["ort_p95_ms"] = ort["median_ms"], ort["p95_ms"]
            row["ort_peak_rss_mb"] = _subprocess_mb(_ORT_RSS, str(path), str(h), str(w))
    if torch_rss:
        row["torch_peak_rss_mb"] = _subprocess_mb(_TORCH_RSS, str(checkpoint), str(h), str(w))
    return row


def machine() -> dict[str, Any]:
    """CPU model, cores, Python/torch/ONNX Runtime versions and the date (``visnav bench model``'s record)."""
    return {**machine_info(), "cores": os.cpu_count(), "date": datetime.datetime.now().isoformat(timespec="seconds"),
            "platform": platform.platform()}
