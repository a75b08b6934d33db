"""``visnav export``: a trained policy as ONNX (inputs: the observation tensors as float32 —
images in the scale the policy was trained on, 0–255 for raw-observation policies, which divide
by 255 inside the graph; outputs: action logits and the value in the env's reward units)."""

from __future__ import annotations

import argparse
from pathlib import Path

from visnav.commands import CLIError, add_policy_source, int_range, load_agent_arg, writing_to


def _opset(text: str) -> int:
    """``--opset``: an opset the installed onnx knows (the exporter writes its own default for any other)."""
    import onnx  # lazy: only when --opset is given (~1 s)

    return int_range(1, onnx.defs.onnx_opset_version())(text)


def _run(args: argparse.Namespace) -> None:
    import onnx

    from visnav.deploy.onnx_export import export_onnx

    agent = load_agent_arg(args)
    out = Path(args.out)
    if out.suffix != ".onnx":
        raise CLIError(f"--out must name a .onnx file, got {out}")
    with writing_to("--out", out):  # a file in the way, a place that cannot be written, a full disk
        path = export_onnx(agent.policy, out, opset=args.opset, value_scale=getattr(agent, "value_scale", 1.0),
                           weights=args.weights)
    # the exporter converts to an older opset when it can and otherwise keeps its own, saying so only in a log
    written = next(o.version for o in onnx.load(str(path)).opset_import if o.domain in ("", "ai.onnx"))
    if written != args.opset:
        path.unlink()
        raise CLIError(f"--opset {args.opset}: this policy cannot be exported in it (the exporter fell back to "
                       f"{written}; {path} removed)")
    print(f"wrote {path} ({path.stat().st_size / 1e6:.3f} MB, {args.weights} weights)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export a trained policy to ONNX",
                       description="Export the whole policy (preprocessed RGB-D + state → action logits, value) "
                                   "to ONNX for ONNX Runtime (see docs/models.md, 'Deployment').")
    add_policy_source(p, "improved-reinforce / reinforce checkpoint file or run folder")
    p.add_argument("--out", required=True, help="ONNX file to write")
    p.add_argument("--opset", type=_opset, default=18, help="ONNX opset version (default 18)")
    # the choices are spelled out here: importing visnav.deploy.onnx_export would load torch for every visnav call
    p.add_argument("--weights", choices=["int8", "fp16", "fp32"], default="int8",
                   help="how the weights are stored (inputs and outputs are float32 in every case): int8 = ONNX "
                        "Runtime dynamic quantisation (default: the smallest file, 0.32 MB for the shipped policy, "
                        "same NSR on the sim test split, 97%% of its actions the same as fp32's); fp16 = float16 "
                        "weights cast to float32 in the graph (half the fp32 file); fp32 = the exact graph "
                        "(docs/models.md, 'Deployment')")
    p.set_defaults(func=_run)
