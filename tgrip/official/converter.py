"""Convert an authors' Lightning checkpoint into an mmengine checkpoint of this framework.

:func:`convert_official_checkpoint` reads the file weights-only (:mod:`tgrip.official.reader`),
maps its keys (:mod:`tgrip.official.key_rules`), checks every tensor against the model of an
official config (:func:`check_against_model`) and writes atomically; with ``target='default'``
it keeps only the tensors that mean the same in the default architecture
(:func:`official_to_default`).
"""
import os
import os.path as osp
from typing import Dict, Iterable, List, Optional, Tuple

from torch import Tensor, nn

from tgrip.registry import MODELS
from tgrip.utils import load_config, register_all_modules
from tgrip.utils.checkpoint import atomic_torch_save
from .key_rules import convert_official_state_dict, fit_spconv_layouts
from .reader import OfficialCheckpointError, read_lightning_state_dict

__all__ = ['check_against_model', 'DEFAULT_CONFIGS', 'build_model_from_config',
           'official_to_default', 'convert_official_checkpoint']


def check_against_model(state: Dict[str, Tensor], model: nn.Module,
                        tolerated_missing: Iterable[str] = ('loss_weighting.', )) -> List[str]:
    """Shape mismatches, unexpected and missing keys of ``state`` for ``model``.

    Returns:
        list[str]: problems (empty = it fits). Missing keys under ``tolerated_missing`` (learned
        loss weights start fresh) and non-persistent buffers are not problems.
    """
    own = model.state_dict()
    problems = []
    for key, value in state.items():
        if key not in own:
            problems.append(f'unexpected key {key} {tuple(value.shape)}')
        elif tuple(own[key].shape) != tuple(value.shape):
            problems.append(f'shape mismatch {key}: checkpoint {tuple(value.shape)}, model '
                            f'{tuple(own[key].shape)}')
    tolerated = tuple(tolerated_missing)
    for key in own:
        if key not in state and not key.startswith(tolerated):
            problems.append(f'missing key {key} {tuple(own[key].shape)}')
    return problems


# default config per semantic-head width (the grid does not change any shape: long and short
# checkpoints have the same keys; pass the config of the range you will test on)
DEFAULT_CONFIGS = {512: 'configs/official/tgrip_official_clipb16_long.py',
                   768: 'configs/official/tgrip_official_clipl14_long.py'}


def build_model_from_config(config: str, semantic_dim: Optional[int]) -> nn.Module:
    """The model of ``config`` (its semantic head dropped when the checkpoint has none)."""
    register_all_modules()
    cfg = load_config(config)
    if semantic_dim is None:
        cfg.model.semantic_head = None
    return MODELS.build(cfg.model)


# official-layout keys without a same-meaning tensor in the default (fixed) architecture
_NOT_IN_DEFAULT = (
    ('bev_neck.', 'the SparseUNet stage (the default model has none)'),
    ('head.task_heads.offsets.', 'the offsets head (the default model predicts no offsets)'),
    ('bev_encoder.layers.0.self_attn.', 'their per-frame self-attention (the default model has '
     'a temporal self-attention over the previous frame instead)'),
)


def official_to_default(state: Dict[str, Tensor], model: nn.Module
                        ) -> Tuple[Dict[str, Tensor], List[Tuple[str, str]], List[str]]:
    """Keep the tensors of an official-layout ``state`` whose meaning is the same in the
    default architecture ``model`` (same key, same shape, not in :data:`_NOT_IN_DEFAULT`).

    Returns:
        tuple: (kept state, [(dropped key, reason)], the model keys left to their fresh init).
    """
    own = model.state_dict()
    kept, dropped = {}, []
    for key, value in state.items():
        why = next((w for prefix, w in _NOT_IN_DEFAULT if key.startswith(prefix)), None)
        if why is None and key not in own:
            why = 'no such tensor in the default model'
        elif why is None and tuple(own[key].shape) != tuple(value.shape):
            why = f'shape {tuple(value.shape)} != {tuple(own[key].shape)} in the default model'
        if why is None:
            kept[key] = value
        else:
            dropped.append((key, why))
    fresh = [k for k in own if k not in kept]
    return kept, dropped, fresh


def convert_official_checkpoint(src: str, dst: str, config: Optional[str] = None,
                                target: str = 'official') -> dict:
    """Convert an authors' Lightning checkpoint ``src`` into an mmengine checkpoint ``dst``.

    Reads weights-only (:func:`read_lightning_state_dict`), maps the keys, builds the model of
    ``config`` (default by the semantic-head width, :data:`DEFAULT_CONFIGS`) and checks every
    tensor against it. Writes nothing unless everything is placed with the right shape; the
    file is written under a temporary name and renamed.

    ``target='default'``: in addition, keep only the tensors that mean the same in the default
    architecture of ``config`` (e.g. ``configs/tgrip_clipl14_long.py``; required then) for
    fine-tuning with ``load_from``; the file's ``meta.fresh_keys`` lists the model's tensors the
    checkpoint leaves to their initialisation (the loader then does not count them missing).

    Returns:
        dict: the report (``dropped``, ``unplaced``, ``permuted``, ``ignored_globals``,
        ``config``, ``num_tensors``).

    Raises:
        OfficialCheckpointError: unreadable / refused file, unplaced keys, shape mismatches or
            missing tensors (the message lists them).
    """
    if target not in ('official', 'default'):
        raise ValueError(f"target must be 'official' or 'default', got {target!r}")
    if target == 'default' and config is None:
        raise OfficialCheckpointError("target='default' needs the config of the default model "
                                      '(e.g. configs/tgrip_clipl14_long.py)')
    official_config = None if target == 'default' else config
    state, ignored = read_lightning_state_dict(src)
    converted, report = convert_official_state_dict(state)
    if not any(k.startswith('bev_encoder.') for k in converted):
        raise OfficialCheckpointError(
            f'{src}: no TGRIP network in it (no view-transform / query keys under "net."; first '
            f'keys: {list(state)[:5]})')
    out_w = converted.get('semantic_head.out_layer.weight')
    semantic_dim = None if out_w is None else int(out_w.shape[0])
    if official_config is None:
        if semantic_dim is not None and semantic_dim not in DEFAULT_CONFIGS:
            raise OfficialCheckpointError(
                f'{src}: semantic head of width {semantic_dim}; pass --config with a matching '
                'teacher')
        official_config = DEFAULT_CONFIGS.get(semantic_dim, DEFAULT_CONFIGS[512])
    model = build_model_from_config(official_config, semantic_dim)
    converted, permuted = fit_spconv_layouts(converted, model)
    problems = [f'unplaced key {k} ({s})' for k, s in report['unplaced']]
    problems += check_against_model(converted, model)
    if problems:
        raise OfficialCheckpointError(
            f'{src} does not fit {official_config} ({len(problems)} problem(s); nothing '
            'written):\n  '
            + '\n  '.join(problems[:40]) + ('\n  ...' if len(problems) > 40 else ''))
    fresh = []
    if target == 'default':
        del model
        model = build_model_from_config(config, semantic_dim)
        converted, dropped, fresh = official_to_default(converted, model)
        report['dropped'] += dropped
    report.update(permuted=permuted, ignored_globals=ignored, config=config or official_config,
                  num_tensors=len(converted), semantic_dim=semantic_dim, fresh_keys=fresh,
                  target=target)
    # what CheckpointGuardHook checks: the width is known; the grid is not (long and short
    # range files have the same keys) and neither is the teacher beyond its width
    meta = dict(converted_from=osp.basename(src), converter='tgrip_official_to_mmengine',
                config=config or official_config, target=target, semantic_dim=semantic_dim,
                fresh_keys=fresh, tgrip=dict(bev_grid=None, teacher=None,
                                             embed_dim=semantic_dim))
    os.makedirs(osp.dirname(osp.abspath(dst)), exist_ok=True)
    atomic_torch_save(dict(state_dict=converted, meta=meta), dst)
    return report
