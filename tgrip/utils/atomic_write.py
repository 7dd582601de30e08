"""Atomic file writes: a temporary file beside the target, fsync, then ``os.replace`` (atomic on
one file system). A killed or failing write never leaves a truncated file under the final name;
on any error the temporary file is removed."""
import os
import os.path as osp
from typing import BinaryIO, Callable

__all__ = ['atomic_write', 'atomic_write_bytes']


def atomic_write(path: str, write: Callable[[BinaryIO], object], prefix: str = '.') -> None:
    """Call ``write(file)`` on ``<prefix><name>.tmp-<pid>`` beside ``path`` (folder created if
    missing), fsync, rename onto ``path``."""
    path = str(path)
    folder, name = osp.split(osp.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = osp.join(folder, f'{prefix}{name}.tmp-{os.getpid()}')
    try:
        with open(tmp, 'wb') as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if osp.exists(tmp):
            os.remove(tmp)
        raise


def atomic_write_bytes(path: str, data: bytes, prefix: str = '.') -> None:
    """:func:`atomic_write` of ``data``."""
    atomic_write(path, lambda f: f.write(data), prefix)
