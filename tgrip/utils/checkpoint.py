"""Checkpoint files that cannot run code, are never half-written, and fit the model they load into.

Loading. A ``.pth`` is a pickle: unpickled without restriction it can call any function (a
crafted file passed to ``tools/test.py``, ``--resume`` or ``load_from`` would run code).
Everything here loads with ``torch.load(weights_only=True)`` and an explicit allowlist of the
globals an mmengine 0.10 checkpoint of this project holds besides tensors: numpy arrays, scalars
and dtypes (under the numpy 1 *and* numpy 2 module names, so a file written with either loads
with either). Nothing else is allowed; a refused file raises :class:`UnsafeCheckpointError`
naming the global and the file.

Two parts of an mmengine checkpoint would need ``builtins.getattr``, which no allowlist may hold
(it reaches any attribute of anything): the message hub's ``HistoryBuffer`` objects (their pickle
carries ``getattr(HistoryBuffer, 'min')`` ... and their ``__setstate__`` rewrites a class-level
table) and the param schedulers' ``anneal_func`` (``getattr(OneCycleParamScheduler,
'_annealing_cos')``). So :func:`to_safe_checkpoint` writes them as plain data (a history
buffer as its arrays; no function objects: a resumed scheduler keeps the function its config
built), and the loader rebuilds real ``HistoryBuffer`` objects. Files written before this (with
those globals) still load: the two class names resolve to inert stand-ins, and ``getattr`` to a
function that accepts exactly those lookups and returns a marker that is then dropped.

Saving. The Runner's checkpoints get their safe form, their finiteness check and their grid /
teacher record in ``CheckpointGuardHook.before_save_checkpoint`` and are written through the
atomic ``'atomic_local'`` file backend; :func:`atomic_save_checkpoint` does the same for a
checkpoint dict outside a Runner. :func:`register_checkpoint_io` registers the reader and the
backend with mmengine; the tools call it first.
"""
import glob
import io
import os.path as osp
import pickle
import re
import zipfile
from typing import Any, Callable, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from .allowlist import Dropped, LegacyHistoryBuffer, checkpoint_globals
from .atomic_write import atomic_write_bytes

__all__ = [
    'safe_torch_load', 'load_weights_file', 'load_local_checkpoint', 'atomic_save_checkpoint',
    'to_safe_checkpoint', 'register_checkpoint_io', 'checkpoint_problem',
    'find_resumable_checkpoint', 'check_state_dict_coverage', 'allowed_globals',
    'non_finite_tensors', 'check_finite_checkpoint', 'CheckpointError',
    'NonFiniteCheckpointError', 'UnsafeCheckpointError', 'CheckpointReadError',
    'CheckpointMismatchError'
]

AllowedGlobal = Union[Callable, Tuple[Any, str]]


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used."""


class UnsafeCheckpointError(CheckpointError, pickle.UnpicklingError):
    """The file needs a global outside the allowlist (loading it could run code)."""


class CheckpointReadError(CheckpointError):
    """The file is truncated, empty or not a torch checkpoint."""


class CheckpointMismatchError(CheckpointError, ValueError):
    """The checkpoint does not fit the model / config it is loaded into."""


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


def load_local_checkpoint(filename: str, map_location=None) -> dict:
    """A local checkpoint, loaded safely (:func:`safe_torch_load`); mmengine's loader signature."""
    return safe_torch_load(filename, map_location=map_location)


# -- plain-data form of the message hub / schedulers ----------------------------------------------
_BUFFER_MARK = '__tgrip_history_buffer__'


def _buffer_to_plain(buf) -> dict:
    return {_BUFFER_MARK: 1, 'log_history': np.asarray(buf._log_history),
            'count_history': np.asarray(buf._count_history), 'max_length': int(buf.max_length)}


def _plain_to_buffer(value):
    from mmengine.logging import HistoryBuffer
    if isinstance(value, dict) and value.get(_BUFFER_MARK):
        return HistoryBuffer(value['log_history'], value['count_history'], value['max_length'])
    if isinstance(value, LegacyHistoryBuffer):
        state = vars(value)
        return HistoryBuffer(state.get('_log_history', []), state.get('_count_history', []),
                             state.get('max_length', 1000000))
    return value


def _scheduler_states(ckpt: dict) -> List[dict]:
    states = ckpt.get('param_schedulers')
    if isinstance(states, dict):  # one list per optimizer
        return [s for group in states.values() for s in group if isinstance(s, dict)]
    return [s for s in (states or []) if isinstance(s, dict)]


def to_safe_checkpoint(checkpoint: dict) -> dict:
    """A shallow copy of an mmengine checkpoint that a weights-only load can read: history
    buffers as plain arrays, no function objects in the scheduler states."""
    from mmengine.logging import HistoryBuffer
    if not isinstance(checkpoint, dict):
        return checkpoint
    out = dict(checkpoint)
    hub = out.get('message_hub')
    if isinstance(hub, dict) and isinstance(hub.get('log_scalars'), dict):
        hub = dict(hub)
        hub['log_scalars'] = type(hub['log_scalars'])(
            (k, _buffer_to_plain(v) if isinstance(v, HistoryBuffer) else v)
            for k, v in hub['log_scalars'].items())
        out['message_hub'] = hub
    schedulers = out.get('param_schedulers')

    def clean(state):
        return {k: v for k, v in state.items() if not callable(v) or isinstance(v, torch.Tensor)
                } if isinstance(state, dict) else state

    if isinstance(schedulers, dict):
        out['param_schedulers'] = {n: [clean(s) for s in group] for n, group in schedulers.items()}
    elif isinstance(schedulers, list):
        out['param_schedulers'] = [clean(s) for s in schedulers]
    return out


def restore_mmengine_state(obj: Any) -> Any:
    """Real ``HistoryBuffer`` objects in the message hub; legacy markers dropped."""
    if not isinstance(obj, dict):
        return obj
    hub = obj.get('message_hub')
    if isinstance(hub, dict) and isinstance(hub.get('log_scalars'), dict):
        scalars = hub['log_scalars']
        for key in list(scalars):
            scalars[key] = _plain_to_buffer(scalars[key])
    for state in _scheduler_states(obj):
        for key in [k for k, v in state.items() if isinstance(v, Dropped)]:
            del state[key]
    return obj


# -- atomic writes --------------------------------------------------------------------------------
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


# -- finite values --------------------------------------------------------------------------------
class NonFiniteCheckpointError(CheckpointError, FloatingPointError):
    """A checkpoint about to be written (or resumed) holds NaN / inf tensors."""


def non_finite_tensors(obj: Any, prefix: str = '') -> List[str]:
    """Names of the floating-point tensors (anywhere in nested dicts / lists) with a NaN / inf."""
    out = []
    if isinstance(obj, torch.Tensor):
        if obj.is_floating_point() and obj.numel() and not bool(torch.isfinite(obj).all()):
            out.append(prefix or '<tensor>')
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out += non_finite_tensors(v, f'{prefix}.{k}' if prefix else str(k))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            out += non_finite_tensors(v, f'{prefix}[{i}]')
    return out


def check_finite_checkpoint(checkpoint: dict, filename: str = '<checkpoint>') -> None:
    """Raise :class:`NonFiniteCheckpointError` when the weights or optimizer state of
    ``checkpoint`` hold a NaN / inf (names the first tensors)."""
    bad = non_finite_tensors({k: checkpoint.get(k) for k in ('state_dict', 'optimizer')
                              if isinstance(checkpoint, dict) and k in checkpoint})
    if bad:
        raise NonFiniteCheckpointError(
            f'checkpoint "{filename}" not written: {len(bad)} tensors hold NaN / inf values '
            f'(e.g. {bad[:5]}); the run diverged')


# -- integrity and resume -------------------------------------------------------------------------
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


_STEP_RE = re.compile(r'(?:epoch|iter)_(\d+)\.pth$')


def _resume_problem(path: str) -> Optional[str]:
    """Why ``path`` cannot be resumed from: unreadable, or NaN / inf weights (a file of a run
    that diverged before non-finite checkpoints were refused), else None."""
    problem = checkpoint_problem(path)
    if problem is not None:
        return problem
    try:
        ckpt = safe_torch_load(path, map_location='cpu')
    except CheckpointError as exc:
        return str(exc)
    bad = non_finite_tensors(ckpt.get('state_dict') if isinstance(ckpt, dict) else None)
    return f'{len(bad)} weights hold NaN / inf (e.g. {bad[:3]})' if bad else None


def find_resumable_checkpoint(work_dir: str, log: Callable[[str], None] = print) -> Optional[str]:
    """The checkpoint ``--resume auto`` continues from, or None when there is none at all.

    mmengine's ``last_checkpoint`` pointer first; when it is missing or names a broken file or
    one with non-finite weights, the newest good ``epoch_*.pth`` / ``iter_*.pth`` (said through
    ``log``).

    Raises:
        CheckpointReadError: the folder has checkpoints but none is usable (each named with
            its problem), instead of silently starting a new run.
    """
    if not osp.isdir(work_dir):
        return None
    from mmengine.runner import find_latest_checkpoint
    pointer = osp.join(work_dir, 'last_checkpoint')
    latest = find_latest_checkpoint(work_dir) if osp.isfile(pointer) else None
    broken = []
    if latest:
        problem = _resume_problem(latest)
        if problem is None:
            return latest
        broken.append((latest, problem))
    found = [p for p in glob.glob(osp.join(work_dir, '*.pth')) if _STEP_RE.search(p)]
    found.sort(key=lambda p: (int(_STEP_RE.search(p).group(1)), osp.getmtime(p)), reverse=True)
    for path in found:
        if latest and osp.abspath(path) == osp.abspath(latest):
            continue
        problem = _resume_problem(path)
        if problem is None:
            if broken:
                log(f'--resume: {broken[0][0]} (named by last_checkpoint) cannot be used: '
                    f'{broken[0][1]}; resuming from {path} instead')
            elif latest is None:
                log(f'--resume: no last_checkpoint in {work_dir}; resuming from {path}, the '
                    'newest readable checkpoint')
            return path
        broken.append((path, problem))
    if broken:
        listing = '\n'.join(f'  {p}: {why}' for p, why in broken)
        raise CheckpointReadError(
            f'--resume: {work_dir} has checkpoints but none can be read or resumed from:\n{listing}\nRemove '
            'them to start a new run, or pass --resume PATH of a good checkpoint.')
    return None


# -- does a state dict fit the model --------------------------------------------------------------
def check_state_dict_coverage(model: torch.nn.Module, state_dict: dict, filename: str = '',
                              tolerated_prefixes: Sequence[str] = (),
                              log: Optional[Callable[[str], None]] = None) -> None:
    """Refuse a state dict that does not cover ``model``.

    Tolerated (logged only): missing or unexpected keys under ``tolerated_prefixes`` (for TGRIP
    the training-only parts: semantic head, loss modules, learned loss weights, so stage 1 ->
    stage 2 initialisation and testing without the semantic head work), and a ``module.``
    prefix. Anything else missing or unexpected, and any shape mismatch, raises
    :class:`CheckpointMismatchError` with the counts and the first keys of each kind.
    """
    if not isinstance(state_dict, dict):
        raise CheckpointMismatchError(f'checkpoint "{filename}" holds no state dict '
                                      f'({type(state_dict).__name__})')
    state = {(k[len('module.'):] if k.startswith('module.') else k): v
             for k, v in state_dict.items()}
    own = model.state_dict()
    prefixes = tuple(tolerated_prefixes)
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [f'{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(own[k].shape)}'
              for k in own if k in state and hasattr(state[k], 'shape')
              and tuple(state[k].shape) != tuple(own[k].shape)]

    def split(keys):
        bad = [k for k in keys if not (prefixes and k.startswith(prefixes))]
        return bad, len(keys) - len(bad)

    bad_missing, ok_missing = split(missing)
    bad_unexpected, ok_unexpected = split(unexpected)
    if log is not None and (missing or unexpected):
        log(f'checkpoint "{filename}": {len(missing)} missing keys ({ok_missing} tolerated, '
            f'under {prefixes}), {len(unexpected)} unexpected ({ok_unexpected} tolerated); '
            f'missing e.g. {missing[:5]}, unexpected e.g. {unexpected[:5]}')
    if bad_missing or bad_unexpected or shapes:
        covered = len(own) - len(missing)
        raise CheckpointMismatchError(
            f'checkpoint "{filename}" does not fit the model: it covers {covered} of the model\'s '
            f'{len(own)} tensors; {len(bad_missing)} missing (e.g. {bad_missing[:8]}), '
            f'{len(bad_unexpected)} unexpected (e.g. {bad_unexpected[:8]}), {len(shapes)} of '
            f'another shape (e.g. {shapes[:4]}). Tolerated are only keys under {prefixes}. Is '
            'it a checkpoint of this model and config?')


# -- mmengine integration -------------------------------------------------------------------------
def register_checkpoint_io() -> None:
    """Register this module's reader as mmengine's ``CheckpointLoader`` scheme for local paths
    (every ``load_from`` / ``--resume`` / ``load_checkpoint`` is then weights-only) and the
    ``'atomic_local'`` file backend (:mod:`tgrip.utils.atomic_local_backend`) that the checkpoint
    hook writes through. Both are mmengine's registration points; idempotent."""
    from mmengine.runner.checkpoint import CheckpointLoader

    from . import atomic_local_backend  # noqa: F401  (registers the backend)
    CheckpointLoader.register_scheme(prefixes='', loader=load_local_checkpoint, force=True)
