"""A local file backend for mmengine whose writes are atomic: a killed or disk-full save never
leaves a truncated file under the final name.

Registered with mmengine's file-backend registry as ``'atomic_local'``; the tools give the
checkpoint hook ``backend_args=dict(backend='atomic_local')``
(:func:`tgrip.engine.add_checkpoint_guard`), so the Runner's checkpoints, the best checkpoint
and the ``last_checkpoint`` pointer are all written through :meth:`AtomicLocalBackend.put`.
"""
from pathlib import Path
from typing import Union

from mmengine.fileio.backends import LocalBackend, register_backend

from ..atomic_write import atomic_write_bytes

__all__ = ['AtomicLocalBackend', 'BACKEND_NAME']

BACKEND_NAME = 'atomic_local'


class AtomicLocalBackend(LocalBackend):
    """mmengine's ``LocalBackend`` with atomic ``put`` / ``put_text``."""

    def put(self, obj: bytes, filepath: Union[str, Path]) -> None:
        atomic_write_bytes(filepath, obj)

    def put_text(self, obj: str, filepath: Union[str, Path], encoding: str = 'utf-8') -> None:
        atomic_write_bytes(filepath, obj.encode(encoding))


register_backend(BACKEND_NAME, AtomicLocalBackend, force=True)
