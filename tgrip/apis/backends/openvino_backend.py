"""OpenVINO (CPU plugin) backend."""
from typing import Dict, List, Optional

import numpy as np

from tgrip.registry import RUNTIME_BACKENDS

from .runtime_backend import BackendError, RuntimeBackend

__all__ = ['OpenVINOBackend']


@RUNTIME_BACKENDS.register_module()
class OpenVINOBackend(RuntimeBackend):
    """Exported graphs on OpenVINO's CPU plugin, read straight from the ONNX files,
    ``num_threads`` inference threads, latency hint. See :class:`RuntimeBackend`.

    Args:
        graph_dir, num_threads: as :class:`RuntimeBackend`.
        precision (str): the plugin's inference precision: ``'f32'`` (default; the plugin would
            otherwise pick bf16 on CPUs with AMX / AVX-512 BF16) or ``'bf16'``
            (``--backend openvino-bf16``; outputs off by up to 0.3 of their std, 0.02 - 0.04 on
            average, see docs/deployment.md; on CPUs without native bf16 the plugin keeps f32).
    """

    name = 'openvino'
    PRECISIONS = ('f32', 'bf16')

    def __init__(self, graph_dir: str, num_threads: Optional[int] = None,
                 precision: str = 'f32'):
        if precision not in self.PRECISIONS:
            raise BackendError(f'OpenVINOBackend: precision must be one of {self.PRECISIONS}, '
                               f'got {precision!r}')
        self.precision = precision
        super().__init__(graph_dir, num_threads)

    def _load(self, path: str):
        try:
            import openvino as ov
        except ImportError as err:
            raise BackendError('openvino is not installed: pip install -e .[deploy]') from err
        config = {'INFERENCE_NUM_THREADS': self.num_threads,
                  'INFERENCE_PRECISION_HINT': self.precision,
                  'PERFORMANCE_HINT': 'LATENCY', 'NUM_STREAMS': 1}
        return ov.Core().compile_model(path, 'CPU', config)

    def _run(self, graph, feeds: Dict[str, np.ndarray]) -> List[np.ndarray]:
        wanted = {name for port in graph.inputs for name in port.get_names()}
        result = graph({k: v for k, v in feeds.items() if k in wanted})
        return [np.asarray(result[port]) for port in graph.outputs]
