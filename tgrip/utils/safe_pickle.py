"""Pickle files that cannot run code: the one loader of info files (``tgrip_infos_*.pkl``).

Info files are plain pickles of dicts, lists, strings, numbers and numpy arrays. ``pickle.load``
would call any global a file names; :func:`safe_pickle_load` resolves only the globals of
:func:`tgrip.utils.allowlist.pickle_globals` (numpy under both module names, any protocol 0-5)
and refuses every other one. :func:`load_info_file` adds the checks every reader of an info file
needs (not empty, not truncated, a ``data_list``), with errors that name the file.
"""
import io
import os.path as osp
import pickle
from typing import Any

from .allowlist import pickle_globals

__all__ = ['safe_pickle_load', 'safe_pickle_loads', 'load_info_file', 'UnsafePickleError']


class UnsafePickleError(pickle.UnpicklingError):
    """The pickle names a global outside the allowlist."""


class _AllowlistUnpickler(pickle.Unpickler):

    _allowed = None

    def find_class(self, module: str, name: str):
        if _AllowlistUnpickler._allowed is None:
            _AllowlistUnpickler._allowed = pickle_globals()
        obj = self._allowed.get(f'{module}.{name}')
        if obj is None:
            raise UnsafePickleError(f'global {module}.{name} is not allowed')
        return obj


def safe_pickle_loads(data: bytes, source: str = '<bytes>') -> Any:
    """``pickle.loads(data)`` with only the allowlisted globals (``source`` names it in errors).

    Raises:
        UnsafePickleError: the pickle needs another global (named, with ``source``).
        EOFError / pickle.UnpicklingError: truncated or not a pickle (as ``pickle.loads``).
    """
    try:
        return _AllowlistUnpickler(io.BytesIO(data)).load()
    except UnsafePickleError as exc:
        raise UnsafePickleError(f'"{source}" refused: {exc} (loading it could run code)'
                                ) from None


def safe_pickle_load(path: str) -> Any:
    """``pickle.load`` of the file ``path`` with only the allowlisted globals."""
    with open(path, 'rb') as f:
        try:
            return _AllowlistUnpickler(f).load()
        except UnsafePickleError as exc:
            raise UnsafePickleError(f'"{path}" refused: {exc} (loading it could run code)'
                                    ) from None


def load_info_file(path: str, what: str = 'info file') -> dict:
    """A TGRIP info file (``{'metainfo': ..., 'data_list': [...]}``), read without running code.

    Args:
        path (str): the ``.pkl`` written by ``tools/create_data.py`` (or by the user's script,
            any pickle protocol, numpy 1 or 2).
        what (str): how errors name the file (e.g. ``'info file (split train)'``).

    Raises:
        FileNotFoundError: no such file.
        UnsafePickleError: the file names a global outside the allowlist.
        ValueError: empty, truncated, not a pickle, no ``data_list`` or no samples.
    """
    hint = 'recreate it with `python tools/create_data.py`'
    if not osp.isfile(path):
        raise FileNotFoundError(f'{what} "{path}" does not exist; create it with '
                                '`python tools/create_data.py`')
    if osp.getsize(path) == 0:
        raise ValueError(f'{what} "{path}" is empty (0 bytes); {hint}')
    try:
        infos = safe_pickle_load(path)
    except UnsafePickleError:
        raise
    except (EOFError, pickle.UnpicklingError, ValueError, TypeError, AttributeError,
            ImportError, IndexError, KeyError) as exc:
        raise ValueError(f'{what} "{path}" cannot be read ({type(exc).__name__}: {exc}): it is '
                         f'truncated or not a TGRIP info file; {hint}') from None
    if not isinstance(infos, dict) or 'data_list' not in infos:
        raise ValueError(f'"{path}" is not a TGRIP info file (no data_list)')
    if not infos['data_list']:
        raise ValueError(f'{what} "{path}" lists no samples (empty data_list)')
    return infos
