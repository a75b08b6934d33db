"""``visnav bench model``: size, FLOPs, latency and memory of the policy networks (the paper's Table 9).

For every encoder (as a whole actor-critic policy: encoder + 264-d fusion + actor + critic) at
64×64 and 128×128, plus the pruned ``res_attn_lite`` (ratio 0.5, the deployable model):

* parameters, FLOPs of one batch-1 forward (``torch.utils.flop_counter``: 2 per multiply-add),
  float32 weight size in MB (10^6 bytes);
* batch-1 latency on one CPU thread in PyTorch (eager, ``no_grad``) and in ONNX Runtime
  (``intra_op_num_threads=1``): median and p95 over ``runs`` calls after a warm-up;
* the peak RSS of a fresh process that loads the ONNX model and runs inference (what an
  embedded deployment would hold, ONNX Runtime itself included);

and the per-frame cost of the perception front-end (preprocessing with undistortion, median,
CLAHE, depth fill/filter; plus DIS flow features); and, for the shipped pretrained policy, the ONNX
file size and ORT latency of each weight format ``visnav export --weights`` offers.
"""

from __future__ import annotations

import copy
import datetime
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import onnxruntime
import torch
from gymnasium import spaces
from torch.utils.flop_counter import FlopCounterMode

from visnav.agents import load_agent
from visnav.deploy import OnnxPolicy, export_onnx
from visnav.deploy.onnx_export import DEFAULT_WEIGHTS, WEIGHT_FORMATS
from visnav.models import build_policy, visnav_observation_space
from visnav.models.pruning import count_params, example_inputs, prune_policy
from visnav.perception import FlowConfig, PerceptionPipeline, PreprocessConfig
from visnav.sim.camera import CameraConfig

ENCODERS = ("paper_cnn", "res_attn", "res_attn_lite", "transformer")
RESOLUTIONS = ((64, 64), (128, 128))
PRUNE_RATIO = 0.5
LATENCY_TARGET_MS = 1.0
WEIGHT_TARGET_MB = 1.0

# A deployment process imports only numpy and onnxruntime (not torch, not the simulator), so
# the RSS figure is what a robot would hold: runtime + model + activations.
_RSS_SCRIPT = """
import sys
import numpy as np
import onnxruntime as ort
options = ort.SessionOptions()
options.intra_op_num_threads = 1
options.inter_op_num_threads = 1
def high_water_kib():
    # VmHWM, not ru_maxrss: Linux carries the parent's peak RSS over fork+exec into ru_maxrss.
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
before = high_water_kib()
session = ort.InferenceSession(sys.argv[1], sess_options=options, providers=["CPUExecutionProvider"])
h, w = int(sys.argv[2]), int(sys.argv[3])
rng = np.random.default_rng(0)
feed = {"rgb": rng.random((1, 3, h, w), dtype=np.float32), "depth": rng.random((1, 1, h, w), dtype=np.float32),
        "state": rng.random((1, 8), dtype=np.float32)}
for _ in range(50):
    session.run(None, feed)
print(before, high_water_kib())
"""


def latency_ms(fn, runs: int, warmup: int = 5) -> dict[str, float]:
    """Median and p95 wall-clock of ``fn()`` in ms over ``runs`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    samples = np.empty(runs)
    for i in range(runs):
        start = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - start
    return {"median_ms": float(np.median(samples) * 1e3), "p95_ms": float(np.percentile(samples, 95) * 1e3)}


def _inputs(height: int, width: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {
        "rgb": rng.random((1, 3, height, width), dtype=np.float32),
        "depth": rng.random((1, 1, height, width), dtype=np.float32),
        "state": rng.standard_normal((1, 8), dtype=np.float32),
    }


def _flops(policy: torch.nn.Module, obs: dict[str, torch.Tensor]) -> int:
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        policy(obs)
    return int(counter.get_total_flops())


def _peak_rss_mb(onnx_path: Path, height: int, width: int) -> tuple[float, float]:
    """(peak RSS after importing onnxruntime, peak RSS after inference) of a fresh process, MB."""
    out = subprocess.run(
        [sys.executable, "-c", _RSS_SCRIPT, str(onnx_path), str(height), str(width)],
        capture_output=True,
        text=True,
        check=True,
    )
    before, after = out.stdout.strip().splitlines()[-1].split()
    return int(before) / 1024.0, int(after) / 1024.0


def measure_policy(
    policy: torch.nn.Module, height: int, width: int, workdir: Path, runs: int, warmup: int
) -> dict[str, Any]:
    """All figures for one policy at one resolution."""
    policy.eval()
    obs_np = _inputs(height, width)
    obs_t = {k: torch.from_numpy(v) for k, v in obs_np.items()}
    params = count_params(policy)
    row: dict[str, Any] = {
        "params": params,
        "encoder_params": count_params(policy.encoder),
        "weight_mb": params * 4 / 1e6,
        "flops": _flops(policy, obs_t),
    }
    with torch.no_grad():
        row["torch"] = latency_ms(lambda: policy(obs_t), runs, warmup)
    path = export_onnx(policy, workdir / f"policy_{id(policy)}_{height}x{width}.onnx")
    row["onnx_file_mb"] = path.stat().st_size / 1e6
    ort_policy = OnnxPolicy(path, intra_op_threads=1)
    row["ort"] = latency_ms(lambda: ort_policy(obs_np), runs, warmup)
    row["runtime_rss_mb"], row["peak_rss_mb"] = _peak_rss_mb(path, height, width)
    return row


def measure_exports(policy: torch.nn.Module, workdir: Path, runs: int, warmup: int,
                    value_scale: float = 1.0) -> list[dict[str, Any]]:
    """File size and batch-1 ORT latency of ``policy``'s export in each of :data:`WEIGHT_FORMATS`.

    Args:
        policy: the policy to export (its observation layout gives the random inputs).
        workdir: folder for the ONNX files.
        runs: timed calls per latency figure.
        warmup: untimed calls before timing.
        value_scale: passed on to :func:`export_onnx` (as ``visnav export`` does).

    Returns:
        One row per format: ``weights``, ``onnx_file_mb`` (10^6 bytes) and ``ort`` (median / p95 ms).
    """
    policy.eval()
    torch.manual_seed(0)
    obs = {k: t.numpy() for k, t in zip(policy.layout.keys, example_inputs(policy), strict=True)}
    rows = []
    for weights in WEIGHT_FORMATS:
        path = export_onnx(policy, workdir / f"exported_{weights}.onnx", value_scale=value_scale, weights=weights)
        ort_policy = OnnxPolicy(path, intra_op_threads=1)
        rows.append({"weights": weights, "onnx_file_mb": path.stat().st_size / 1e6,
                     "ort": latency_ms(lambda ort_policy=ort_policy: ort_policy(obs), runs, warmup)})
    return rows


def measure_perception(height: int, width: int, runs: int, warmup: int) -> dict[str, Any]:
    """Per-frame preprocessing and preprocessing + flow latency on a moving synthetic scene."""
    rng = np.random.default_rng(0)
    base = cv2.GaussianBlur(rng.random((height + 64, width + 64, 3)).astype(np.float32), (0, 0), 2.0)
    base = cv2.normalize(base, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    frames = [np.ascontiguousarray(base[i : i + height, i : i + width].transpose(2, 0, 1)) for i in range(32)]
    depth = rng.integers(0, 256, (1, height, width), dtype=np.uint8)
    state = np.zeros(8, np.float32)
    camera = CameraConfig(width=width, height=height, k1=-0.2)
    out: dict[str, Any] = {}
    for label, flow in (("preprocess", None), ("preprocess_flow", FlowConfig())):
        pipeline = PerceptionPipeline(PreprocessConfig(), camera, flow)
        counter = iter(range(10**9))

        def step(pipeline=pipeline, counter=counter) -> None:
            pipeline({"rgb": frames[next(counter) % len(frames)], "depth": depth, "state": state})

        out[label] = latency_ms(step, runs, warmup)
    return out


def run(json_output: bool = False, runs: int = 200, warmup: int = 30) -> dict[str, Any]:
    """Measures every encoder and the pruned lite policy; prints a Markdown table unless ``json_output``.

    Args:
        json_output: return the figures without printing (the CLI prints the JSON).
        runs: timed calls per latency figure.
        warmup: untimed calls before timing.

    Returns:
        ``{"machine": ..., "models": [rows], "perception": {...}, "pretrained_exports": [rows],
        "targets": {...}}``.
    """
    import cv2

    torch.set_num_threads(1)
    cv2.setNumThreads(1)  # the perception figures are one-thread figures too
    torch.manual_seed(0)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        for height, width in RESOLUTIONS:
            space = visnav_observation_space(height, width)
            for name in ENCODERS:
                policy = build_policy(space, spaces.Discrete(6), encoder=name)
                rows.append(
                    {"model": name, "resolution": f"{width}x{height}"}
                    | measure_policy(policy, height, width, workdir, runs, warmup)
                )
                if name == "res_attn_lite":
                    pruned = copy.deepcopy(policy)
                    prune_policy(pruned, PRUNE_RATIO)
                    rows.append(
                        {"model": f"res_attn_lite pruned {PRUNE_RATIO}", "resolution": f"{width}x{height}"}
                        | measure_policy(pruned, height, width, workdir, runs, warmup)
                    )
        shipped = load_agent("pretrained")
        exports = measure_exports(shipped.policy, workdir, runs, warmup, value_scale=shipped.value_scale)
    perception = {f"{w}x{h}": measure_perception(h, w, runs, warmup) for h, w in RESOLUTIONS}
    deploy = next(r for r in rows if r["model"].startswith("res_attn_lite pruned") and r["resolution"] == "64x64")
    results = {
        "machine": machine_info(),
        "models": rows,
        "perception": perception,
        "pretrained_exports": exports,
        "targets": {
            "pruned_lite_ort_median_ms": deploy["ort"]["median_ms"],
            "pruned_lite_weight_mb": deploy["weight_mb"],
            "latency_ok": deploy["ort"]["median_ms"] <= LATENCY_TARGET_MS,
            "weight_ok": deploy["weight_mb"] <= WEIGHT_TARGET_MB,
            "pretrained_default_onnx_mb": next(r for r in exports if r["weights"] == DEFAULT_WEIGHTS)["onnx_file_mb"],
        },
    }
    if not json_output:
        print(to_markdown(results))
    return results


def machine_info() -> dict[str, Any]:
    """CPU model, date, Python, torch and ONNX Runtime versions, threads (1)."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "date": datetime.date.today().isoformat(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "onnxruntime": onnxruntime.__version__,
        "threads": 1,
    }


def to_markdown(results: dict[str, Any]) -> str:
    """The figures as Markdown tables."""
    m = results["machine"]
    lines = [
        f"CPU: {m['cpu']}; {m['date']}; torch {m['torch']}, onnxruntime {m['onnxruntime']}; batch 1, one thread.",
        "",
        "| model | input | params | FLOPs (M) | weights (MB) | torch median / p95 (ms) "
        "| ORT median / p95 (ms) | ORT process peak RSS (MB) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results["models"]:
        lines.append(
            f"| {r['model']} | {r['resolution']} | {r['params']:,} | {r['flops'] / 1e6:.1f} | {r['weight_mb']:.3f} "
            f"| {r['torch']['median_ms']:.3f} / {r['torch']['p95_ms']:.3f} "
            f"| {r['ort']['median_ms']:.3f} / {r['ort']['p95_ms']:.3f} | {r['peak_rss_mb']:.0f} |"
        )
    runtime = min(r["runtime_rss_mb"] for r in results["models"])
    lines += [
        "",
        f"Peak RSS: a fresh process importing only numpy + onnxruntime ({runtime:.0f} MB before loading a model), "
        "then loading the model and running 50 inferences.",
    ]
    lines += ["", "| perception per frame | input | median (ms) | p95 (ms) |", "|---|---|---:|---:|"]
    for res, figures in results["perception"].items():
        for label, t in figures.items():
            lines.append(f"| {label.replace('_', ' + ')} | {res} | {t['median_ms']:.3f} | {t['p95_ms']:.3f} |")
    lines += ["", "| pretrained policy, `visnav export --weights` | ONNX file (MB) | ORT median / p95 (ms) |",
              "|---|---:|---:|"]
    for r in results["pretrained_exports"]:
        default = " (default)" if r["weights"] == DEFAULT_WEIGHTS else ""
        lines.append(f"| {r['weights']}{default} | {r['onnx_file_mb']:.3f} "
                     f"| {r['ort']['median_ms']:.3f} / {r['ort']['p95_ms']:.3f} |")
    t = results["targets"]
    latency_verdict = "met" if t["latency_ok"] else "MISSED"
    weight_verdict = "met" if t["weight_ok"] else "MISSED"
    export_verdict = "met" if t["pretrained_default_onnx_mb"] <= WEIGHT_TARGET_MB else "MISSED"
    lines += [
        "",
        f"Deployable policy (res_attn_lite pruned {PRUNE_RATIO}, 64x64): ORT {t['pruned_lite_ort_median_ms']:.3f} ms "
        f"(target ≤ {LATENCY_TARGET_MS} ms: {latency_verdict}), "
        f"{t['pruned_lite_weight_mb']:.3f} MB (target ≤ {WEIGHT_TARGET_MB} MB: {weight_verdict}); "
        f"the pretrained policy's default export: {t['pretrained_default_onnx_mb']:.3f} MB "
        f"(target ≤ {WEIGHT_TARGET_MB} MB: {export_verdict}).",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(json.dumps(run(json_output=True), indent=2))
