"""ONNX export of a whole :class:`ActorCritic` (preprocessed observation → logits, value).

The weights can be stored in three formats (:data:`WEIGHT_FORMATS`); all three take and give float32:

* ``fp32``: the exported graph as is (exact up to float rounding).
* ``fp16``: every float weight tensor stored as float16 and cast back to float32 by a ``Cast`` node in
  front of its consumers, so the graph computes in float32 with weights rounded to 11 significant bits
  and the file is about half the size; ONNX Runtime folds the casts at session start, so inference costs
  what the fp32 graph costs.
* ``int8``: ONNX Runtime's dynamic quantisation (:func:`onnxruntime.quantization.quantize_dynamic`):
  int8 weights with a per-tensor scale, activations quantised to uint8 per call (``ConvInteger`` /
  ``MatMulInteger``); about a quarter of the fp32 size, the largest accuracy cost.
"""

from __future__ import annotations

import contextlib
import io
import logging
import warnings
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper

from visnav.models.policy import ActorCritic, PositionalPolicy
from visnav.models.pruning import example_inputs

#: names of the ONNX graph outputs
OUTPUT_NAMES = ("logits", "value")
#: how :func:`export_onnx` can store the weights (see the module docstring), smallest file first
WEIGHT_FORMATS = ("int8", "fp16", "fp32")
#: the format ``visnav export`` writes unless told otherwise: the smallest whose NSR on the sim test
#: split is within 0.5 point of the fp32 export's for the shipped policy (docs/models.md, 'Deployment')
DEFAULT_WEIGHTS = "int8"


def export_onnx(
    policy: ActorCritic,
    path: str | Path,
    inputs: tuple[torch.Tensor, ...] | None = None,
    dynamic_batch: bool = True,
    opset: int = 18,
    value_scale: float = 1.0,
    weights: str = "fp32",
) -> Path:
    """Exports ``policy`` to an ONNX file.

    The graph inputs are the policy's observation keys in space order — for visnav ``rgb``
    float32 (B,3,H,W), ``depth`` float32 (B,1,H,W), ``state`` float32 (B,8), plus ``flow`` /
    history keys when the policy was built with them — and the outputs are ``logits`` (B, n) and
    ``value`` (B,). Inputs are the *preprocessed* tensors: preprocessing stays in OpenCV. The file
    holds no per-node debug metadata (the exporter's stack traces, with the exporting machine's paths).

    Args:
        policy: the (possibly pruned) policy; exported in eval mode, on CPU.
        path: destination ``.onnx`` file.
        inputs: example inputs in key order; random batch-1 tensors by default.
        dynamic_batch: make the batch dimension symbolic.
        opset: ONNX opset version.
        value_scale: the ``value`` output is the value head times this (``PolicyAgent.value_scale``
            gives the env's reward units for a run trained with a ``reward_scale``).
        weights: storage format of the weights, one of :data:`WEIGHT_FORMATS`.

    Returns:
        The written path.

    Raises:
        ValueError: an unknown ``weights`` format.
    """
    if weights not in WEIGHT_FORMATS:
        raise ValueError(f"weights={weights!r}: expected one of {', '.join(WEIGHT_FORMATS)}")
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
    model = onnx.load(str(path))
    # The exporter annotates every node with its Python stack trace (paths of the exporting machine),
    # FX node and module scope: debug text that a deployment never reads, a fifth of a small model's
    # file (0.29 of 1.59 MB for res_attn_lite).
    for node in model.graph.node:
        del node.metadata_props[:]
    if weights == "fp16":
        half_weights(model)
    onnx.save(model, str(path))
    if weights == "int8":
        _quantize_int8(path)
    return path


def half_weights(model: onnx.ModelProto) -> int:
    """Stores ``model``'s float32 weight tensors as float16, each cast back to float32 in the graph.

    Each such initializer ``w`` becomes ``w_fp16`` plus a ``Cast(to=FLOAT)`` node whose output is named
    ``w``, so every consumer still reads a float32 tensor. Scalars (constants of the graph's arithmetic,
    e.g. the 1/255 image scale) and tensors with a value beyond float16's range keep float32.

    Args:
        model: an ONNX model, changed in place.

    Returns:
        The number of tensors converted.
    """
    graph = model.graph
    fp16_max = float(np.finfo(np.float16).max)
    casts, kept, converted = [], [], 0
    for init in graph.initializer:
        if init.data_type != onnx.TensorProto.FLOAT or int(np.prod(init.dims)) < 2:
            kept.append(init)
            continue
        array = numpy_helper.to_array(init)
        if not np.all(np.abs(array) <= fp16_max):
            kept.append(init)
            continue
        half_name = f"{init.name}_fp16"
        kept.append(numpy_helper.from_array(array.astype(np.float16), half_name))
        casts.append(onnx.helper.make_node("Cast", [half_name], [init.name], name=f"{init.name}_to_fp32",
                                           to=onnx.TensorProto.FLOAT))
        converted += 1
    del graph.initializer[:]
    graph.initializer.extend(kept)
    # the casts go first: a graph's nodes must be in topological order
    nodes = casts + list(graph.node)
    del graph.node[:]
    graph.node.extend(nodes)
    onnx.checker.check_model(model)
    return converted


def _quantize_int8(path: Path) -> None:
    """Replaces the fp32 model at ``path`` by its dynamically quantised (int8 weights) version."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    fp32 = path.with_name(f"{path.stem}.fp32.tmp.onnx")
    path.replace(fp32)
    qlogger = logging.getLogger()
    previous_level = qlogger.level
    # the quantiser logs a pre-processing advice on the root logger at WARNING for every model; the
    # exported graph is already shape-inferred and optimised, so the advice does not apply
    qlogger.setLevel(logging.ERROR)
    try:
        quantize_dynamic(fp32, path, weight_type=QuantType.QInt8)
    finally:
        qlogger.setLevel(previous_level)
        fp32.unlink()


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
