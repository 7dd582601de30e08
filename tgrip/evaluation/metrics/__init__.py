"""Evaluation metrics (registered in METRICS) and their pure helper functions."""
from .bev_instance_metric import BEVInstanceMetric
from .bev_semantic_metric import BEVSemanticMetric
from .panoptic_functions import (match_instances, panoptic_quality, pooled_iou,
                                 semantic_window_stats, vpq_window_stats)

__all__ = [
    'BEVInstanceMetric', 'BEVSemanticMetric', 'match_instances',
    'panoptic_quality', 'pooled_iou', 'semantic_window_stats', 'vpq_window_stats'
]
