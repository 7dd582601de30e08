"""Runtime backends for exported graphs, selected by name (``--backend``)."""
from typing import Optional

from tgrip.registry import RUNTIME_BACKENDS

from .onnxruntime_backend import OnnxRuntimeBackend
from .openvino_backend import OpenVINOBackend
from .runtime_backend import BackendError, RuntimeBackend

__all__ = ['RuntimeBackend', 'OnnxRuntimeBackend', 'OpenVINOBackend', 'BackendError',
           'BACKEND_NAMES', 'build_backend']

# --backend value -> registered class and its arguments; 'torch' is the eager model itself
BACKEND_NAMES = {'onnxruntime': dict(type='OnnxRuntimeBackend'),
                 'openvino': dict(type='OpenVINOBackend'),
                 'openvino-bf16': dict(type='OpenVINOBackend', precision='bf16')}


def build_backend(name: str, graph_dir: str, num_threads: Optional[int] = None) -> RuntimeBackend:
    """The runtime backend ``name`` (a key of :data:`BACKEND_NAMES`) on ``graph_dir``."""
    if name not in BACKEND_NAMES:
        raise ValueError(f'unknown backend {name!r}; choose from torch, '
                         f'{", ".join(BACKEND_NAMES)}')
    return RUNTIME_BACKENDS.build(dict(BACKEND_NAMES[name], graph_dir=graph_dir,
                                       num_threads=num_threads))
