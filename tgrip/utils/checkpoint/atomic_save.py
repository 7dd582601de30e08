"""Checkpoint writes that never leave a half-written file under the final name.

The Runner's checkpoints are written through the ``'atomic_local'`` file backend
(:mod:`.atomic_local_backend`); :func:`atomic_save_checkpoint` writes a checkpoint dict outside a
Runner the same way, after the same finiteness check and in the same safe form.
"""
import io
from typing import Any

import torch

from ..atomic_write import atomic_write_bytes
from .finite import check_finite_checkpoint
from .safe_form import to_safe_checkpoint

__all__ = ['atomic_save_checkpoint', 'atomic_torch_save']


def atomic_save_checkpoint(checkpoint: dict, filename: str) -> None:
    """A checkpoint dict written outside a Runner as the Runner's are: refused when it holds
    NaN / inf (:class:`NonFiniteCheckpointError`), in the form a weights-only load reads
    (:func:`to_safe_checkpoint`), atomically (:func:`atomic_torch_save`)."""
    check_finite_checkpoint(checkpoint, filename)
    atomic_torch_save(to_safe_checkpoint(checkpoint), filename)


def atomic_torch_save(obj: Any, filename: str) -> None:
    """``torch.save(obj, filename)`` through a temporary file and a rename."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(filename, buffer.getvalue())
