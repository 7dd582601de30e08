"""Read an authors' released TGRIP checkpoint safely.

Their files are PyTorch-Lightning checkpoints: a ``state_dict`` whose network tensors sit under
``net.`` (plus trainer-side entries: learned loss weights, text encoder, metrics) and non-tensor
extras (hyper-parameters such as optimizer partials and OmegaConf containers, callback states).

:func:`read_lightning_state_dict` lists the globals a file names beside its tensors first
(``torch.serialization.get_unsafe_globals_in_checkpoint``). Those of the known hyper-parameter /
callback libraries are allowed *as inert stand-ins* (:func:`tgrip.utils.allowlist.inert_globals`:
calling or restoring one stores nothing and runs nothing), so only tensors are really rebuilt,
through :func:`tgrip.utils.checkpoint.safe_torch_load`. Any other global (``os.system``,
``builtins.eval``, ...) is refused with an error naming it and the file.
"""
import zipfile
from typing import Dict, List, Tuple

import torch
from torch import Tensor

from tgrip.utils.allowlist import INERT_GLOBAL_PREFIXES, inert_globals
from tgrip.utils.checkpoint import CheckpointError, safe_torch_load

__all__ = ['OfficialCheckpointError', 'read_lightning_state_dict']


class OfficialCheckpointError(ValueError):
    """A file that is not an authors' checkpoint we can read or place (names the file / keys)."""


def read_lightning_state_dict(path: str) -> Tuple[Dict[str, Tensor], List[str]]:
    """The ``state_dict`` of a Lightning checkpoint, loaded weights-only.

    Returns:
        tuple: (state_dict, the tolerated non-tensor globals that were stood in for).

    Raises:
        OfficialCheckpointError: unreadable / truncated file, a refused global, or no tensor
            ``state_dict`` in it.
    """
    try:
        names = sorted(set(torch.serialization.get_unsafe_globals_in_checkpoint(path)))
    except FileNotFoundError:
        raise OfficialCheckpointError(f'{path}: no such file') from None
    except (RuntimeError, zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
        raise OfficialCheckpointError(
            f'{path}: not a readable PyTorch checkpoint (truncated or another format: '
            f'{type(err).__name__}: {err})') from None
    stand_ins, refused = inert_globals(names)
    if refused:
        raise OfficialCheckpointError(
            f'{path}: refused to load: it names the global(s) {refused}, which are neither '
            'tensors nor hyper-parameter containers (a checkpoint must not run code; tolerated '
            f'prefixes: {list(INERT_GLOBAL_PREFIXES)})')
    try:
        ckpt = safe_torch_load(path, map_location='cpu', extra_allowed=stand_ins)
    except CheckpointError as err:
        raise OfficialCheckpointError(f'{path}: weights-only loading failed: {err}') from None
    state = ckpt.get('state_dict') if isinstance(ckpt, dict) else None
    if state is None and isinstance(ckpt, dict) and ckpt and all(
            isinstance(v, Tensor) for v in ckpt.values()):
        state = ckpt  # a bare state_dict
    if not isinstance(state, dict) or not state:
        raise OfficialCheckpointError(f'{path}: no state_dict in the file (keys: '
                                      f'{sorted(ckpt)[:10] if isinstance(ckpt, dict) else ckpt}')
    bad = [k for k, v in state.items() if not isinstance(v, Tensor)]
    if bad:
        raise OfficialCheckpointError(f'{path}: state_dict entries that are not tensors: {bad[:5]}')
    return dict(state), names
