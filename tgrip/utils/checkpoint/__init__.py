"""Checkpoint files that cannot run code, are never half-written, and fit the model they load into.

One module per job:

- :mod:`.safe_load`: weights-only loading with the one allowlist (:mod:`tgrip.utils.allowlist`),
  for checkpoints and pretrained-weight files;
- :mod:`.safe_form`: the plain-data form of mmengine's message hub and schedulers, so that a
  weights-only load reads a Runner's checkpoint;
- :mod:`.finite`: no checkpoint with NaN / inf tensors is written;
- :mod:`.atomic_save` and :mod:`.atomic_local_backend`: writes through a temporary file and a
  rename;
- :mod:`.resume`: the checkpoint ``--resume auto`` continues from;
- :mod:`.coverage`: a state dict that does not cover the model is refused;
- :mod:`.io_registration`: the reader and the backend registered at mmengine's extension points
  (a ``CheckpointLoader`` scheme and a file backend; nothing of mmengine is patched).

The Runner's checkpoints get their safe form, their finiteness check and their grid / teacher
record in ``tgrip.engine.CheckpointGuardHook.before_save_checkpoint`` and are written through the
``'atomic_local'`` backend; :func:`register_checkpoint_io` registers reader and backend, and the
tools call it first.
"""
from .atomic_save import atomic_save_checkpoint, atomic_torch_save
from .coverage import check_state_dict_coverage
from .errors import (CheckpointError, CheckpointMismatchError, CheckpointReadError,
                     NonFiniteCheckpointError, UnsafeCheckpointError)
from .finite import check_finite_checkpoint, non_finite_tensors
from .io_registration import load_local_checkpoint, register_checkpoint_io
from .resume import find_resumable_checkpoint
from .safe_form import restore_mmengine_state, to_safe_checkpoint
from .safe_load import allowed_globals, checkpoint_problem, load_weights_file, safe_torch_load

__all__ = [
    'safe_torch_load', 'load_weights_file', 'load_local_checkpoint', 'atomic_save_checkpoint',
    'atomic_torch_save', 'to_safe_checkpoint', 'restore_mmengine_state', 'register_checkpoint_io',
    'checkpoint_problem', 'find_resumable_checkpoint', 'check_state_dict_coverage',
    'allowed_globals', 'non_finite_tensors', 'check_finite_checkpoint', 'CheckpointError',
    'NonFiniteCheckpointError', 'UnsafeCheckpointError', 'CheckpointReadError',
    'CheckpointMismatchError'
]
