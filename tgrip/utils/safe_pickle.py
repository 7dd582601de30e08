"""Pickle files that cannot run code: an unpickler that resolves numpy's array globals only.

The info files (``tgrip_infos_*.pkl``) are plain pickles of dicts, lists, strings, numbers and
numpy arrays. ``pickle.load`` would call any global a file names; this loader refuses every
global except numpy's array / scalar / dtype constructors (numpy 1 and 2 module names), the
bytes helper ``_codecs.encode`` and plain containers.
"""
import pickle
from typing import Any

__all__ = ['safe_pickle_load', 'UnsafePickleError']


class UnsafePickleError(pickle.UnpicklingError):
    """The pickle names a global outside the allowlist."""


_ALLOWED = None


def _allowed() -> dict:
    global _ALLOWED
    if _ALLOWED is None:
        import builtins
        import codecs
        import collections

        from .checkpoint import allowed_globals
        _ALLOWED = {name: obj for obj, name in allowed_globals() if name.startswith('numpy')}
        # bytes in protocol-2 pickles, and plain containers: none of them runs code
        _ALLOWED.update({'_codecs.encode': codecs.encode,
                         'collections.OrderedDict': collections.OrderedDict})
        for kind in ('set', 'frozenset', 'bytearray', 'complex', 'slice', 'range'):
            _ALLOWED[f'builtins.{kind}'] = _ALLOWED[f'__builtin__.{kind}'] = getattr(builtins,
                                                                                   kind)
    return _ALLOWED


class _NumpyOnlyUnpickler(pickle.Unpickler):

    def find_class(self, module: str, name: str):
        obj = _allowed().get(f'{module}.{name}')
        if obj is None:
            raise UnsafePickleError(f'global {module}.{name} is not allowed')
        return obj


def safe_pickle_load(path: str) -> Any:
    """``pickle.load`` of ``path`` with only numpy's globals allowed.

    Raises:
        UnsafePickleError: the file needs another global (named, with the file).
        EOFError / pickle.UnpicklingError: truncated or not a pickle (as ``pickle.load``).
    """
    with open(path, 'rb') as f:
        try:
            return _NumpyOnlyUnpickler(f).load()
        except UnsafePickleError as exc:
            raise UnsafePickleError(f'"{path}" refused: {exc} (loading it could run code)'
                                    ) from None
