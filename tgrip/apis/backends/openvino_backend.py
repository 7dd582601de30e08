"""OpenVINO (CPU plugin) backend."""
from typing import Dict, List

import numpy as np

from tgrip.registry import RUNTIME_BACKENDS

from .runtime_backend import BackendError, RuntimeBackend

__all__ = ['OpenVINOBackend']


@RUNTIME_BACKENDS.register_module()
class OpenVINOBackend(RuntimeBackend):
    """Exported graphs on OpenVINO's CPU plugin, read straight from the ONNX files, float32
    inference precision (the plugin would otherwise pick bf16 on CPUs with AMX / AVX-512 BF16),
    ``num_threads`` inference threads, latency hint. See :class:`RuntimeBackend`."""

    name = 'openvino'

    def _load(self, path: str):
        try:
            import openvino as ov
        except ImportError as err:
            raise BackendError('openvino is not installed: pip install -e .[deploy]') from err
        config = {'INFERENCE_NUM_THREADS': self.num_threads, 'INFERENCE_PRECISION_HINT': 'f32',
                  'PERFORMANCE_HINT': 'LATENCY', 'NUM_STREAMS': 1}
        return ov.Core().compile_model(path, 'CPU', config)

    def _run(self, graph, feeds: Dict[str, np.ndarray]) -> List[np.ndarray]:
        wanted = {name for port in graph.inputs for name in port.get_names()}
        result = graph({k: v for k, v in feeds.items() if k in wanted})
        return [np.asarray(result[port]) for port in graph.outputs]
