"""Deployment: ONNX export of the policy and ONNX Runtime inference.

``OnnxPolicy`` needs only numpy and onnxruntime; ``export_onnx`` (which needs torch) is imported
on first use, so a robot-side process does not pay for torch.
"""

from typing import Any

from visnav.deploy.agent import OnnxAgent
from visnav.deploy.ort_policy import OnnxPolicy, make_session

__all__ = ["OUTPUT_NAMES", "OnnxAgent", "OnnxPolicy", "export_onnx", "make_session"]


def __getattr__(name: str) -> Any:
    # lazy: the export needs torch, which a robot-side process (ONNX Runtime only) does not install or load
    if name in ("export_onnx", "OUTPUT_NAMES"):
        from visnav.deploy import onnx_export

        return getattr(onnx_export, name)
    raise AttributeError(f"module 'visnav.deploy' has no attribute {name!r}")
