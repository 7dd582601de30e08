"""Inference APIs (mmdet3d ``apis/inference.py`` style): build a model from a config and a
checkpoint, optimise it for inference, run it on a stream of frames, export it to ONNX and run
the graphs on a runtime backend."""
from .backends import (BACKEND_NAMES, BackendError, OnnxRuntimeBackend, OpenVINOBackend,
                       RuntimeBackend, build_backend)
from .deploy import (BACKENDS, attach_runtime_backend, build_export_model, export_from_config,
                     load_runtime_backend, pipeline_img_shape)
from .export_graph import ExportGraph
from .inference import init_model, load_model_weights, scene_frame_infos
from .onnx_export import ExportError, export_model_cfg, export_onnx, graph_domains
from .optimize import OPTIMIZATIONS, optimize_for_inference, optimize_options
from .stream_result import StreamResult
from .streaming_predictor import (StreamingPredictor, forward_from_img_feats,
                                  frame_pipeline_cfg)

__all__ = ['init_model', 'load_model_weights', 'StreamingPredictor', 'StreamResult',
           'frame_pipeline_cfg', 'scene_frame_infos',
           'forward_from_img_feats', 'ExportGraph', 'ExportError', 'export_model_cfg',
           'export_onnx', 'graph_domains', 'build_export_model', 'export_from_config',
           'pipeline_img_shape', 'attach_runtime_backend', 'BACKENDS', 'BACKEND_NAMES',
           'RuntimeBackend', 'OnnxRuntimeBackend', 'OpenVINOBackend', 'BackendError',
           'build_backend', 'load_runtime_backend', 'optimize_for_inference',
           'optimize_options', 'OPTIMIZATIONS']
