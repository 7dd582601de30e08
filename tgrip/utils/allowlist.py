"""The one allowlist of globals that this project's loaders let a pickle name.

A pickle (an info file, a ``.pth`` checkpoint) can name any importable function and have the
unpickler call it. Every loader here resolves globals through this module only:

- numpy's array, scalar and dtype constructors under the numpy 1 *and* numpy 2 module names
  (``numpy.core.*`` / ``numpy._core.*``), including ``_frombuffer`` (arrays pickled with
  protocol 5), so a file written with either numpy and any protocol loads with either;
- for info files: ``_codecs.encode`` (bytes in protocol 0-2 pickles) and plain containers;
- for checkpoints: inert stand-ins for the parts of old mmengine checkpoints that named
  ``builtins.getattr`` (history buffers, scheduler annealing functions); see
  :mod:`tgrip.utils.checkpoint.safe_form`;
- for the authors' PyTorch-Lightning checkpoints (:mod:`tgrip.official.reader`): inert
  stand-ins for the hyper-parameter and callback containers stored beside the tensors
  (:data:`INERT_GLOBAL_PREFIXES`, :func:`inert_globals`); any other global is refused.

None of these runs code of the file's choosing.
"""
import builtins
import codecs
import collections
import pickle
from typing import Any, Dict, Iterable, List, Tuple

import numpy as np

__all__ = ['numpy_globals', 'checkpoint_globals', 'pickle_globals', 'inert_globals',
           'INERT_GLOBAL_PREFIXES', 'Dropped', 'DROPPED', 'LegacyHistoryBuffer',
           'LegacySchedulerRef', 'InertStandIn']


class Dropped:
    """What a legacy ``getattr`` of an old mmengine checkpoint resolves to; removed after load."""


DROPPED = Dropped()


class LegacyHistoryBuffer:
    """Inert stand-in for ``mmengine.logging.HistoryBuffer`` (no ``__setstate__``)."""


class LegacySchedulerRef:
    """Inert stand-in for a param-scheduler class (not callable)."""

    def __init__(self, name: str):
        self.name = name


_HISTORY_STATS = ('min', 'max', 'current', 'mean')


def _legacy_getattr(obj, name):
    """``builtins.getattr`` as an old mmengine checkpoint uses it, and nothing else."""
    if (obj is LegacyHistoryBuffer and name in _HISTORY_STATS) or (
            isinstance(obj, LegacySchedulerRef) and isinstance(name, str)
            and name.startswith('_annealing_')):
        return DROPPED
    raise pickle.UnpicklingError(f'Unsupported global: getattr({obj!r}, {name!r}) (only the '
                                 'lookups of old mmengine history buffers / schedulers are '
                                 'allowed)')


def _frombuffer(buf, dtype, shape, order):
    """numpy's protocol-5 array constructor (``numpy.core.numeric._frombuffer``), restated so
    that it resolves under both numpy module names."""
    return np.frombuffer(buf, dtype=dtype).reshape(shape, order=order)


_NUMPY = None


def numpy_globals() -> List[Tuple[Any, str]]:
    """``(object, 'module.name')`` for numpy's pickling globals under both module names."""
    global _NUMPY
    if _NUMPY is None:
        try:
            from numpy._core import multiarray
        except ImportError:  # numpy < 1.26 has only numpy.core
            from numpy.core import multiarray
        out = []
        for mod in ('numpy.core', 'numpy._core'):
            out += [(multiarray._reconstruct, f'{mod}.multiarray._reconstruct'),
                    (multiarray.scalar, f'{mod}.multiarray.scalar'),
                    (_frombuffer, f'{mod}.numeric._frombuffer')]
        out += [(np.ndarray, 'numpy.ndarray'), (np.dtype, 'numpy.dtype')]
        dtypes = getattr(np, 'dtypes', None)  # numpy >= 1.25: one class per dtype
        if dtypes is not None:
            out += [(getattr(dtypes, n), f'numpy.dtypes.{n}') for n in dir(dtypes)
                    if n.endswith('DType') and isinstance(getattr(dtypes, n), type)]
        _NUMPY = out
    return list(_NUMPY)


_CHECKPOINT = None


def checkpoint_globals() -> List[Tuple[Any, str]]:
    """What a weights-only ``torch.load`` of a tgrip / mmengine checkpoint may resolve beyond
    torch's tensor globals: numpy, and the legacy mmengine stand-ins."""
    global _CHECKPOINT
    if _CHECKPOINT is None:
        out = [(_legacy_getattr, 'builtins.getattr'), (_legacy_getattr, '__builtin__.getattr'),
               (LegacyHistoryBuffer, 'mmengine.logging.history_buffer.HistoryBuffer')]
        import mmengine.optim.scheduler as schedulers
        from mmengine.optim.scheduler.param_scheduler import _ParamScheduler
        for value in vars(schedulers).values():
            if isinstance(value, type) and issubclass(value, _ParamScheduler):
                name = f'{value.__module__}.{value.__qualname__}'
                out.append((LegacySchedulerRef(name), name))
        _CHECKPOINT = numpy_globals() + out
    return list(_CHECKPOINT)


_PICKLE = None


def pickle_globals() -> Dict[str, Any]:
    """``{'module.name': object}`` an info-file pickle may resolve: numpy, the bytes helper of
    protocols 0-2 and plain containers."""
    global _PICKLE
    if _PICKLE is None:
        out = {name: obj for obj, name in numpy_globals()}
        out.update({'_codecs.encode': codecs.encode,
                    'collections.OrderedDict': collections.OrderedDict})
        for kind in ('set', 'frozenset', 'bytearray', 'complex', 'slice', 'range'):
            out[f'builtins.{kind}'] = out[f'__builtin__.{kind}'] = getattr(builtins, kind)
        _PICKLE = out
    return dict(_PICKLE)


# Globals tolerated (as inert stand-ins) outside the tensors of a Lightning checkpoint: the
# containers of hyper-parameters and callback states. Their real code is never imported or run.
INERT_GLOBAL_PREFIXES = (
    'omegaconf.', 'functools.partial', 'torch.optim.', 'typing.', 'pathlib.', 'argparse.Namespace',
    'collections.', 'lightning.', 'lightning_fabric.', 'pytorch_lightning.', 'hydra.',
    'numpy.core.multiarray.scalar', 'numpy._core.multiarray.scalar', 'numpy.dtype',
    'numpy.dtypes.', 'numpy.core.multiarray._reconstruct', 'numpy._core.multiarray._reconstruct',
    'numpy.ndarray', 'builtins.set', 'builtins.frozenset', 'builtins.slice', 'datetime.',
    'tgrip.', 'torchmetrics.', 'enum.',
)


class InertStandIn:
    """Stand-in for a tolerated non-tensor global: accepts any construction or state, keeps
    none of it and never calls the original."""

    def __init__(self, *args, **kwargs):
        pass

    def __call__(self, *args, **kwargs):
        return InertStandIn()

    def __setstate__(self, state):
        pass

    def __setitem__(self, key, value):
        pass

    def append(self, value):
        pass

    def extend(self, values):
        pass


def inert_globals(names: Iterable[str]) -> Tuple[List[Tuple[Any, str]], List[str]]:
    """The globals a foreign checkpoint names (``torch.serialization.
    get_unsafe_globals_in_checkpoint``), split by :data:`INERT_GLOBAL_PREFIXES`.

    Returns:
        tuple: (``(stand-in class, 'module.name')`` for every name, to pass as
        ``safe_torch_load(extra_allowed=...)``; the names outside the prefixes, which the caller
        must refuse). The stand-ins replace the allowlist's entries of the same name: a real
        numpy constructor fed a stand-in argument would crash in C.
    """
    names = list(names)
    refused = [n for n in names if not n.startswith(INERT_GLOBAL_PREFIXES)]
    stand_ins = [(type(n.rsplit('.', 1)[-1], (InertStandIn, ), {}), n) for n in names]
    return stand_ins, refused
