"""Runtime backends for exported graphs, selected by name (``--backend``)."""
from typing import Optional

from tgrip.registry import RUNTIME_BACKENDS

from .onnxruntime_backend import OnnxRuntimeBackend
from .openvino_backend import OpenVINOBackend
from .runtime_backend import BackendError, RuntimeBackend

__all__ = ['RuntimeBackend', 'OnnxRuntimeBackend', 'OpenVINOBackend', 'BackendError',
           'BACKEND_NAMES', 'build_backend']

# --backend value -> registered class; 'torch' is the eager model itself (no backend)
BACKEND_NAMES = dict(onnxruntime='OnnxRuntimeBackend', openvino='OpenVINOBackend')


def build_backend(name: str, graph_dir: str, num_threads: Optional[int] = None) -> RuntimeBackend:
    """The runtime backend ``name`` (``'onnxruntime'`` / ``'openvino'``) on ``graph_dir``."""
    if name not in BACKEND_NAMES:
        raise ValueError(f'unknown backend {name!r}; choose from torch, '
                         f'{", ".join(BACKEND_NAMES)}')
    return RUNTIME_BACKENDS.build(dict(type=BACKEND_NAMES[name], graph_dir=graph_dir,
                                       num_threads=num_threads))
