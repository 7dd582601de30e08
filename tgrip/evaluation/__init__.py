"""Evaluation: the BEV IoU / VPQ metric on the predicted instance maps.

Importing this package registers the metrics (the METRICS registry's location). The
post-processing that makes the instance maps is model inference
(:mod:`tgrip.models.utils.instance_postprocess`).
"""
from . import metrics
from .metrics import *  # noqa: F401,F403

__all__ = metrics.__all__
