"""Checkpoint and weight files loaded without running code.

A ``.pth`` is a pickle: unpickled without restriction it can call any function (a crafted file
passed to ``tools/test.py``, ``--resume`` or ``load_from`` would run code). Everything here loads
with ``torch.load(weights_only=True)`` and the allowlist of :mod:`tgrip.utils.allowlist`: the
globals an mmengine 0.10 checkpoint of this project holds besides tensors (numpy arrays, scalars
and dtypes under the numpy 1 *and* numpy 2 module names, so a file written with either loads with
either; the inert stand-ins of old mmengine history buffers and schedulers, see
:mod:`.safe_form`). Nothing else is allowed; a refused file raises
:class:`UnsafeCheckpointError` naming the global and the file.
"""
import os.path as osp
import pickle
import re
import zipfile
from typing import Any, Callable, Iterable, List, Optional, Tuple, Union

import torch

from ..allowlist import checkpoint_globals
from .errors import CheckpointReadError, UnsafeCheckpointError
from .safe_form import restore_mmengine_state

__all__ = ['safe_torch_load', 'load_weights_file', 'allowed_globals', 'checkpoint_problem']

AllowedGlobal = Union[Callable, Tuple[Any, str]]


def allowed_globals() -> List[Tuple[Any, str]]:
    """The allowlist: ``(object, 'module.name')`` pairs (beyond torch's own tensor globals);
    :func:`tgrip.utils.allowlist.checkpoint_globals`."""
    return checkpoint_globals()


_GLOBAL_RE = re.compile(r'GLOBAL (\S+)|unsupported GLOBAL (\S+)|unrecognized function (.+?)(?:$|\n)'
                        r'|getattr\((.+?)\) \(only')


def _refused_global(message: str) -> str:
    match = _GLOBAL_RE.search(message)
    if not match:
        return 'an object outside the allowlist'
    return next(g for g in match.groups() if g)


def safe_torch_load(path: str, map_location=None,
                    extra_allowed: Iterable[AllowedGlobal] = ()) -> Any:
    """``torch.load(path, weights_only=True)`` with this project's allowlist.

    Args:
        path (str): a local file.
        map_location: as for ``torch.load``.
        extra_allowed: more globals to allow for this load: objects (allowed under their
            ``__module__.__qualname__``) or ``(object, 'module.name')`` pairs.

    Returns:
        the loaded object, with old mmengine history buffers rebuilt (see the module docstring).

    Raises:
        FileNotFoundError: no such file.
        UnsafeCheckpointError: the file needs a global outside the allowlist (named, with the
            file).
        CheckpointReadError: the file is truncated, empty or not a torch file.
    """
    path = osp.expanduser(str(path))
    if not osp.isfile(path):
        raise FileNotFoundError(f'checkpoint file "{path}" does not exist')
    extra = [e if isinstance(e, tuple) else (e, f'{e.__module__}.{e.__qualname__}')
             for e in extra_allowed]
    # an extra entry replaces the allowlist's entry of the same name (the authors' reader stands
    # numpy in as inert: a real numpy constructor fed a stand-in argument would crash in C)
    replaced = {name for _, name in extra}
    allowed = [(obj, name) for obj, name in allowed_globals() if name not in replaced] + extra
    try:
        with torch.serialization.safe_globals(allowed):
            obj = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        problem = checkpoint_problem(path)
        if problem is not None:
            raise CheckpointReadError(f'checkpoint "{path}" cannot be read: {problem}') from None
        name = _refused_global(str(exc))
        raise UnsafeCheckpointError(
            f'checkpoint "{path}" refused: it needs the global {name}, which is not on the '
            'allowlist of a weights-only load (loading it could run code). Checkpoints written '
            'by tgrip / mmengine never need it; load only files from a source you trust.'
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        problem = checkpoint_problem(path) or str(exc).splitlines()[0]
        raise CheckpointReadError(f'checkpoint "{path}" cannot be read: {problem}') from None
    return restore_mmengine_state(obj)


def load_weights_file(path: str, map_location='cpu') -> Any:
    """A pretrained-weights file: ``.safetensors`` (no code by design) or a torch file through
    :func:`safe_torch_load`. The one loader of backbone / teacher weight files."""
    path = osp.expanduser(str(path))
    if path.endswith('.safetensors'):
        if not osp.isfile(path):
            raise FileNotFoundError(f'weights file "{path}" does not exist')
        from safetensors.torch import load_file
        try:
            return load_file(path, device=str(map_location or 'cpu'))
        except Exception as exc:  # noqa: BLE001 (safetensors raises its own error types)
            raise CheckpointReadError(f'weights file "{path}" cannot be read: {exc}') from None
    return safe_torch_load(path, map_location=map_location)


def checkpoint_problem(path: str) -> Optional[str]:
    """Why ``path`` is not a readable torch checkpoint (cheap: the zip directory), or None."""
    if not osp.isfile(path):
        return 'no such file'
    size = osp.getsize(path)
    if size == 0:
        return 'the file is empty (0 bytes)'
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
    except (zipfile.BadZipFile, OSError) as exc:
        return (f'truncated or not a torch file ({size} bytes; {exc}); it was probably cut off '
                'while being written')
    if not any(n.endswith('data.pkl') for n in names):
        return 'a zip file without data.pkl (not a torch checkpoint)'
    return None
