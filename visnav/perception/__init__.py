"""Perception front-end: OpenCV preprocessing, DIS optical-flow features, frame history."""

from visnav.envs.flow_features import FLOW_KEY
from visnav.envs.optical_flow import DenseFlow, FlowConfig, FlowFeatureExtractor, to_gray
from visnav.perception.config import PreprocessConfig
from visnav.perception.history import FrameHistory
from visnav.perception.image_ops import Undistorter
from visnav.perception.pipeline import DEPTH_HISTORY_KEY, RGB_HISTORY_KEY, PerceptionPipeline
from visnav.perception.preprocess import Preprocessor
from visnav.perception.vector_wrapper import PerceptionVectorWrapper
from visnav.perception.wrapper import PerceptionWrapper, find_camera

__all__ = [
    "DEPTH_HISTORY_KEY",
    "FLOW_KEY",
    "RGB_HISTORY_KEY",
    "DenseFlow",
    "FlowConfig",
    "FlowFeatureExtractor",
    "FrameHistory",
    "PerceptionPipeline",
    "PerceptionVectorWrapper",
    "PerceptionWrapper",
    "PreprocessConfig",
    "Preprocessor",
    "Undistorter",
    "find_camera",
    "to_gray",
]
