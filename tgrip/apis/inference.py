"""A model from a config and a checkpoint, for the drawing and query tools (as mmdet3d's
``apis.init_model``)."""
import sys
from typing import Optional

import torch

__all__ = ['init_model']

# parts a stage-1 or exported checkpoint does not have and inference does not need
_OPTIONAL_PREFIXES = ('semantic_head.', 'loss_weighting.', 'losses.')


def init_model(cfg, checkpoint: Optional[str] = None, device: str = 'cpu',
               require: Optional[str] = None):
    """Build ``cfg.model`` (scope ``tgrip``), load ``checkpoint`` (weights-only) and return it
    in eval mode on ``device``.

    Args:
        cfg (Config): a loaded config (``tgrip.utils.load_config``: teacher fields resolved).
        checkpoint (str, optional): checkpoint file; None or ``'none'`` keeps the random init.
        device (str): e.g. ``'cpu'``, ``'cuda:0'``.
        require (str, optional): a state-dict prefix that must be in the checkpoint (e.g.
            ``'semantic_head.'`` for a tool that reads the semantic head); else a clear error.
    """
    from tgrip.registry import MODELS
    from tgrip.utils import load_local_checkpoint
    model = MODELS.build(cfg.model)
    if checkpoint and checkpoint.lower() != 'none':
        state = load_local_checkpoint(checkpoint, map_location='cpu')
        state = state.get('state_dict', state)
        if require and not any(k.startswith(require) for k in state):
            raise KeyError(f'checkpoint {checkpoint} has no {require}* weights (a stage-1 or '
                           'exported checkpoint?); use a stage-2 training checkpoint')
        missing, unexpected = model.load_state_dict(state, strict=False)
        missing = [k for k in missing if not k.startswith(_OPTIONAL_PREFIXES)]
        if missing or unexpected:
            print(f'checkpoint mismatch ({checkpoint}): {len(missing)} missing (e.g. '
                  f'{missing[:3]}), {len(unexpected)} unexpected (e.g. {unexpected[:3]})',
                  file=sys.stderr)
    return model.to(torch.device(device)).eval()
