"""Inference APIs (mmdet3d ``apis/inference.py`` style): build a model from a config and a
checkpoint, and run it on a stream of frames."""
from .inference import init_model, load_model_weights, scene_frame_infos
from .stream_result import StreamResult
from .streaming_predictor import (StreamingPredictor, forward_from_img_feats,
                                  frame_pipeline_cfg)

__all__ = ['init_model', 'load_model_weights', 'StreamingPredictor', 'StreamResult',
           'frame_pipeline_cfg', 'scene_frame_infos',
           'forward_from_img_feats']
