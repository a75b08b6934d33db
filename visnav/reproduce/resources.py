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

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

_HWM = """
def high_water_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
"""

_TORCH_RSS = _HWM + """
import sys
import numpy as np
import torch
torch.set_num_threads(1)
import visnav
agent = visnav.load_agent(sys.argv[1])
h, w = int(sys.argv[2]), int(sys.argv[3])
obs = {"rgb": np.zeros((3, h, w), np.uint8), "depth": np.zeros((1, h, w), np.uint8), "state": np.zeros(8, np.float32)}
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
h, w = int(sys.argv[2]), int(sys.argv[3])
feed = {"rgb": np.zeros((1, 3, h, w), np.float32), "depth": np.zeros((1, 1, h, w), np.float32),
        "state": np.zeros((1, 8), np.float32)}
for _ in range(50):
    session.run(None, feed)
print(high_water_mb())
"""


def _subprocess_mb(script: str, *args: str) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=True, env=env)
    return float(out.stdout.strip().splitlines()[-1])


def _timings(fn, runs: int, warmup: int = 5) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    samples = np.empty(runs)
    for i in range(runs):
        start = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - start
    return float(np.median(samples) * 1e3), float(np.percentile(samples, 95) * 1e3)


def observation(height: int, width: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A random raw observation of the visnav layout (rgb, depth uint8; state float32)."""
    rng = np.random.default_rng(seed)
    return {"rgb": rng.integers(0, 256, (3, height, width), dtype=np.uint8),
            "depth": rng.integers(0, 256, (1, height, width), dtype=np.uint8),
            "state": rng.standard_normal(8).astype(np.float32)}


def measure_agent(checkpoint: str | Path, runs: int = 100, torch_rss: bool = True) -> dict[str, Any]:
    """Every Table 9 figure of the agent saved at ``checkpoint`` (see the module docstring)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from visnav.agents import PolicyAgent, load_agent

    torch.set_num_threads(1)
    agent = load_agent(checkpoint)
    cfg = agent.meta.get("config", {})
    h = int(agent.env_kwargs.get("height", 64))
    w = int(agent.env_kwargs.get("width", 64))
    obs = observation(h, w)
    net = agent.policy
    params = sum(p.numel() for p in net.parameters())
    row: dict[str, Any] = {"algo": agent.meta.get("algo"), "encoder": cfg.get("encoder"), "resolution": f"{w}x{h}",
                           "params": int(params),
                           "weight_mb": sum(p.numel() * p.element_size() for p in net.parameters()) / 1e6}
    counter = FlopCounterMode(display=False)
    with counter:
        agent.act(obs)
    row["flops_m"] = counter.get_total_flops() / 1e6
    row["act_median_ms"], row["act_p95_ms"] = _timings(lambda: agent.act(obs), runs)
    if isinstance(agent, PolicyAgent):
        from visnav.deploy import OnnxPolicy, export_onnx

        with tempfile.TemporaryDirectory() as tmp:
            path = export_onnx(agent.policy, Path(tmp) / "policy.onnx")
            ort_policy = OnnxPolicy(path, intra_op_threads=1)
            feed = {k: v[None].astype(np.float32) for k, v in obs.items()}
            row["ort_median_ms"], row["ort_p95_ms"] = _timings(lambda: ort_policy(feed), runs)
            row["ort_peak_rss_mb"] = _subprocess_mb(_ORT_RSS, str(path), str(h), str(w))
    if torch_rss:
        row["torch_peak_rss_mb"] = _subprocess_mb(_TORCH_RSS, str(checkpoint), str(h), str(w))
    return row


def machine() -> dict[str, Any]:
    """CPU model, cores, Python/torch versions and the date."""
    import datetime
    import platform

    import torch

    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "date": datetime.datetime.now().isoformat(timespec="seconds"),
            "python": platform.python_version(), "torch": torch.__version__, "platform": platform.platform()}
