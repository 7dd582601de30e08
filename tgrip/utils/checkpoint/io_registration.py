"""This package's reader and writer, registered at mmengine's extension points.

- :func:`load_local_checkpoint` is mmengine's ``CheckpointLoader`` scheme for local paths, so
  every ``load_from`` / ``--resume`` / ``load_checkpoint`` is weights-only;
- the ``'atomic_local'`` file backend (:mod:`.atomic_local_backend`) is what the checkpoint hook
  writes through (``backend_args``, set by :func:`tgrip.engine.add_checkpoint_guard`);
- what goes into a checkpoint (safe form, finiteness, grid / teacher record) is decided by
  ``tgrip.engine.CheckpointGuardHook.before_save_checkpoint``.

Nothing of mmengine is patched; both registrations go through mmengine's own registries.
"""
from .safe_load import safe_torch_load

__all__ = ['load_local_checkpoint', 'register_checkpoint_io']


def load_local_checkpoint(filename: str, map_location=None) -> dict:
    """A local checkpoint, loaded safely (:func:`safe_torch_load`); mmengine's loader signature."""
    return safe_torch_load(filename, map_location=map_location)


def register_checkpoint_io() -> None:
    """Register :func:`load_local_checkpoint` as mmengine's ``CheckpointLoader`` scheme for local
    paths and the ``'atomic_local'`` file backend (:mod:`.atomic_local_backend`). The tools call
    it first; idempotent."""
    from mmengine.runner.checkpoint import CheckpointLoader

    from . import atomic_local_backend  # noqa: F401  (registers the backend)
    CheckpointLoader.register_scheme(prefixes='', loader=load_local_checkpoint, force=True)
