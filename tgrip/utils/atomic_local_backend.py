"""A local file backend for mmengine whose writes are atomic: a killed or disk-full save never
leaves a truncated file under the final name.

Registered with mmengine's file-backend registry as ``'atomic_local'``; the tools give the
checkpoint hook ``backend_args=dict(backend='atomic_local')``
(:func:`tgrip.engine.add_checkpoint_guard`), so the Runner's checkpoints, the best checkpoint
and the ``last_checkpoint`` pointer are all written through :meth:`AtomicLocalBackend.put`.
"""
import os
import os.path as osp
from pathlib import Path
from typing import Union

from mmengine.fileio.backends import LocalBackend, register_backend

__all__ = ['AtomicLocalBackend', 'atomic_write_bytes', 'BACKEND_NAME']

BACKEND_NAME = 'atomic_local'


def atomic_write_bytes(data: bytes, filepath: Union[str, Path]) -> None:
    """Write ``data`` as ``.<name>.tmp-<pid>`` beside ``filepath``, fsync, then rename
    (``os.replace``: atomic on one file system). On any error the temporary file is removed and
    the final name is untouched."""
    filepath = str(filepath)
    folder = osp.dirname(osp.abspath(filepath))
    os.makedirs(folder, exist_ok=True)
    tmp = osp.join(folder, f'.{osp.basename(filepath)}.tmp-{os.getpid()}')
    try:
        with open(tmp, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, filepath)
    except BaseException:
        if osp.exists(tmp):
            os.remove(tmp)
        raise


class AtomicLocalBackend(LocalBackend):
    """mmengine's ``LocalBackend`` with atomic ``put`` / ``put_text``."""

    def put(self, obj: bytes, filepath: Union[str, Path]) -> None:
        atomic_write_bytes(obj, filepath)

    def put_text(self, obj: str, filepath: Union[str, Path], encoding: str = 'utf-8') -> None:
        atomic_write_bytes(obj.encode(encoding), filepath)


register_backend(BACKEND_NAME, AtomicLocalBackend, force=True)
