"""Deployment: ONNX export of the policy and ONNX Runtime inference."""

from visnav.deploy.onnx_export import OUTPUT_NAMES, export_onnx
from visnav.deploy.ort_policy import OnnxPolicy, make_session

__all__ = ["OUTPUT_NAMES", "OnnxPolicy", "export_onnx", "make_session"]
