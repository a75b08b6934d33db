"""ONNX export of a whole :class:`ActorCritic` (preprocessed observation → logits, value)."""

from __future__ import annotations

import contextlib
import io
import logging
import warnings
from pathlib import Path

import torch

from visnav.models.policy import ActorCritic, PositionalPolicy
from visnav.models.pruning import example_inputs

#: names of the ONNX graph outputs
OUTPUT_NAMES = ("logits", "value")


def export_onnx(
    policy: ActorCritic,
    path: str | Path,
    inputs: tuple[torch.Tensor, ...] | None = None,
    dynamic_batch: bool = True,
    opset: int = 18,
    value_scale: float = 1.0,
) -> Path:
    """Exports ``policy`` to an ONNX file.

    The graph inputs are the policy's observation keys in space order — for visnav ``rgb``
    float32 (B,3,H,W), ``depth`` float32 (B,1,H,W), ``state`` float32 (B,8), plus ``flow`` /
    history keys when the policy was built with them — and the outputs are ``logits`` (B, n) and
    ``value`` (B,). Inputs are the *preprocessed* tensors: preprocessing stays in OpenCV.

    Args:
        policy: the (possibly pruned) policy; exported in eval mode, on CPU.
        path: destination ``.onnx`` file.
        inputs: example inputs in key order; random batch-1 tensors by default.
        dynamic_batch: make the batch dimension symbolic.
        opset: ONNX opset version.
        value_scale: the ``value`` output is the value head times this (``PolicyAgent.value_scale``
            gives the env's reward units for a run trained with a ``reward_scale``).

    Returns:
        The written path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    module = PositionalPolicy(policy, value_scale).eval()
    inputs = inputs if inputs is not None else example_inputs(policy)
    names = list(policy.layout.keys)
    dynamic_shapes = None
    if dynamic_batch:
        batch = torch.export.Dim("batch", min=1, max=4096)
        # forward(*tensors): torch.export sees one var-positional argument holding all inputs.
        dynamic_shapes = (tuple({0: batch} for _ in inputs),)
    # The exporter reports progress on stdout and emits warnings about its own internals; keep
    # callers' logs (and the CLI's JSON output) clean.
    onnx_logger = logging.getLogger("torch.onnx")
    previous_level = onnx_logger.level
    onnx_logger.setLevel(logging.ERROR)
    try:
        _export(module, inputs, names, opset, dynamic_shapes, path)
    finally:
        onnx_logger.setLevel(previous_level)
    return path


def _export(
    module: torch.nn.Module,
    inputs: tuple[torch.Tensor, ...],
    names: list[str],
    opset: int,
    dynamic_shapes: tuple | None,
    path: Path,
) -> None:
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        program = torch.onnx.export(
            module,
            inputs,
            input_names=names,
            output_names=list(OUTPUT_NAMES),
            opset_version=opset,
            dynamo=True,
            dynamic_shapes=dynamic_shapes,
            optimize=True,
            verbose=False,
        )
        program.save(str(path))
