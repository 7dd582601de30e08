"""ONNX Runtime (CPU execution provider) backend."""
from typing import Dict, List

import numpy as np

from tgrip.registry import RUNTIME_BACKENDS

from .runtime_backend import BackendError, RuntimeBackend

__all__ = ['OnnxRuntimeBackend']


@RUNTIME_BACKENDS.register_module()
class OnnxRuntimeBackend(RuntimeBackend):
    """Exported graphs on ONNX Runtime's CPU execution provider (all graph optimisations on,
    ``num_threads`` intra-op threads, one inter-op thread). See :class:`RuntimeBackend`."""

    name = 'onnxruntime'

    def _load(self, path: str):
        try:
            import onnxruntime as ort
        except ImportError as err:
            raise BackendError('onnxruntime is not installed: pip install -e .[deploy]') from err
        options = ort.SessionOptions()
        options.intra_op_num_threads = self.num_threads
        options.inter_op_num_threads = 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        return ort.InferenceSession(path, options, providers=['CPUExecutionProvider'])

    def _run(self, graph, feeds: Dict[str, np.ndarray]) -> List[np.ndarray]:
        wanted = {i.name for i in graph.get_inputs()}  # the exporter drops unused inputs
        return graph.run(None, {k: v for k, v in feeds.items() if k in wanted})
