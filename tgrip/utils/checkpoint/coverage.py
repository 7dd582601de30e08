"""Does a state dict fit the model it is loaded into: a load that would leave the model half
initialised (another model's weights, an empty dict) is refused."""
from typing import Callable, Optional, Sequence

import torch

from .errors import CheckpointMismatchError

__all__ = ['check_state_dict_coverage']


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
