"""The authors' released TGRIP checkpoints: read them safely and map them onto our model.

Their files are PyTorch-Lightning checkpoints: a ``state_dict`` whose network tensors sit under
``net.`` (plus trainer-side entries: learned loss weights, text encoder, metrics) and non-tensor
extras (hyper-parameters such as optimizer partials and OmegaConf containers, callback states).

Reading (:func:`read_lightning_state_dict`): :func:`tgrip.utils.checkpoint.safe_torch_load`. The
globals a Lightning file names beside its tensors are listed first (``torch.serialization.
get_unsafe_globals_in_checkpoint``); those of the known hyper-parameter / callback libraries
(:data:`INERT_GLOBAL_PREFIXES`) are allow-listed *as inert stand-ins* (:class:`_Inert`: calling or
restoring one stores nothing and runs nothing), so only tensors are really rebuilt. Any other
global (``os.system``, ``builtins.eval``, ...) is refused with an error naming it and the file.

Mapping (:func:`convert_official_state_dict`): key by key onto the compatibility model of
``configs/official/`` (``configs/_base_/models/tgrip_official.py``). Dropped, and reported with
the reason: the unused stride-32 backbone stage, view-transform layers 1-5 (dead: every layer
read the learned query, so only layer 6 reached the output), the 1x1 shortcuts of the SparseUNet
that are never added, the two coordinate buffers their model computes from its config, and
every key outside ``net.`` (trainer side). Everything else must be placed; a key no rule covers
is reported as unplaced.
"""
import re
import zipfile
from typing import Dict, Iterable, List, Optional, Tuple

import torch
from torch import Tensor, nn

__all__ = ['INERT_GLOBAL_PREFIXES', 'OfficialCheckpointError', 'read_lightning_state_dict',
           'convert_official_state_dict', 'fit_spconv_layouts', 'convert_official_checkpoint',
           'build_model_from_config', 'DEFAULT_CONFIGS',
           'check_against_model']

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


class OfficialCheckpointError(ValueError):
    """A file that is not an authors' checkpoint we can read or place (names the file / keys)."""


class _Inert:
    """Stand-in for a tolerated non-tensor global: accepts any construction or state, keeps
    none of it and never calls the original."""

    def __init__(self, *args, **kwargs):
        pass

    def __call__(self, *args, **kwargs):
        return _Inert()

    def __setstate__(self, state):
        pass

    def __setitem__(self, key, value):
        pass

    def append(self, value):
        pass

    def extend(self, values):
        pass


def _tolerated(name: str) -> bool:
    return name.startswith(INERT_GLOBAL_PREFIXES)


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
    refused = [n for n in names if not _tolerated(n)]
    if refused:
        raise OfficialCheckpointError(
            f'{path}: refused to load: it names the global(s) {refused}, which are neither '
            'tensors nor hyper-parameter containers (a checkpoint must not run code; tolerated '
            f'prefixes: {list(INERT_GLOBAL_PREFIXES)})')
    stand_ins = [(type(n.rsplit('.', 1)[-1], (_Inert, ), {}), n) for n in names]
    from tgrip.utils.checkpoint import CheckpointError, safe_torch_load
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


# ------------------------------------------------------------------ key rules
# (pattern on the key without the `net.` prefix, replacement) applied in order; the first match
# wins. Replacement None = drop (the reason is the third element).
_HEADS = dict(binimg='segmentation', offsets='offsets', centerness='centerness', flow='flow')
_TEMPORAL_SUB = dict(temporal_transformer_first='temporal_1', space_transformer='spatial',
                     temporal_transformer_second='temporal_2')
_MOTION = {'in_conv.0': 'diff_conv', 'path1.0': 'scale_conv', 'path2': 'logit_conv',
           'path3.0': 'gain_conv', 'w': 'out_conv'}
_LAST_VT_LAYER = 5  # 0-based index of their 6th (the only effective) view-transform layer


def _head_rule(match: re.Match) -> str:
    task, rest = _HEADS[match.group(1)], match.group(2)
    base = f'head.task_heads.{task}'
    m = re.fullmatch(r'0\.BEV_(encoder|predictor|decoder)\.(?:conv|predictor)\.(\d+)\.'
                     r'(?:(?:down|up)conv_\d+_(\d+)|(\d+))\.(.+)', rest)
    if m:
        part, level, j, k, tail = m.groups()
        part = dict(encoder='encoder', predictor='predictor', decoder='decoder')[part]
        block = int(j) - 1 if j is not None else int(k)
        up = part == 'decoder' and block == 0
        tail = re.sub(r'^layers\.0\.', 'main.0.' if up else 'main.conv.', tail)
        tail = re.sub(r'^layers\.1\.', 'main.1.' if up else 'main.bn.', tail)
        tail = re.sub(r'^projection\.conv_skip_proj\.', 'shortcut.conv.', tail)
        tail = re.sub(r'^projection\.bn_skip_proj\.', 'shortcut.bn.', tail)
        return f'{base}.pyramid.{part}.{level}.{block}.{tail}'
    m = re.fullmatch(r'2\.0\.(.+)', rest)
    if m:
        return f'{base}.conv.conv.{m.group(1)}'
    m = re.fullmatch(r'3\.(.+)', rest)
    if m:
        return f'{base}.out_conv.{m.group(1)}'
    return None


def _vt_rule(match: re.Match) -> Optional[str]:
    group, idx, tail = match.group(1), int(match.group(2)), match.group(3)
    if idx != _LAST_VT_LAYER:
        return None
    base = 'bev_encoder.layers.0'
    if group == 'sa_layers':
        tail = tail.replace('deformable_attention.', 'attn.', 1)
        return f'{base}.self_attn.{tail}'
    if group == 'ca_layers':
        return f'{base}.cross_attn.{tail}'
    if group == 'mlp_layers':
        return f'{base}.ffn.{dict([("0", "0"), ("2", "3")])[tail.split(".")[0]]}.' \
               f'{tail.split(".", 1)[1]}'
    norms = dict(sa_norm_layers=0, ca_norm_layers=1, last_norm_layers=2)
    return f'{base}.norms.{norms[group]}.{tail}'


def _temporal_block_rule(match: re.Match) -> Optional[str]:
    blk, sub, tail = match.group(1), _TEMPORAL_SUB[match.group(2)], match.group(3)
    base = f'temporal.blocks.{blk}.{sub}'
    table = [(r'layers\.0\.0\.norm\.(.+)', 'norm_attn.{}'), (r'layers\.0\.0\.fn\.to_q\.(.+)',
                                                              'to_q.{}'),
             (r'layers\.0\.0\.fn\.to_kv\.(.+)', 'to_kv.{}'),  # split in convert
             (r'layers\.0\.0\.fn\.to_out\.0\.(.+)', 'proj.{}'),
             (r'layers\.0\.1\.norm\.(.+)', 'norm_mlp.{}'),
             (r'layers\.0\.1\.fn\.(fc1_g|fc1_x|fc2)\.(.+)', 'mlp.{}.{}'),
             (r'norm\.(.+)', 'norm_out.{}')]
    for pattern, out in table:
        m = re.fullmatch(pattern, tail)
        if m:
            return f'{base}.' + out.format(*m.groups())
    return None


def _sub(template: str):
    return lambda m: m.expand(template)


_RULES = [
    (r'backbone\.model\.stages_3\..*', None, 'the stride-32 backbone stage (computed by the '
     'authors, never used)'),
    (r'backbone\.model\.(.+)', _sub(r'backbone.model.\1'), None),
    (r'neck\.prepare_c_layer\.layers\.0\.(.+)', _sub(r'neck.fuse.0.conv.\1'), None),
    (r'neck\.prepare_c_layer\.layers\.3\.(.+)', _sub(r'neck.fuse.1.conv.\1'), None),
    (r'neck\.prepare_c_layer\.tail\.(.+)', _sub(r'neck.tail.\1'), None),
    (r'query_gen\.query', _sub('bev_encoder.bev_queries'), None),
    (r'coord_selector\..*', None, 'coordinates their model computes from its config'),
    (r'view_transform\.(sa_layers|ca_layers|mlp_layers|sa_norm_layers|ca_norm_layers|'
     r'last_norm_layers)\.(\d+)\.(.+)', _vt_rule,
     'view-transform layers 1-5 (dead: every layer read the learned query, only layer 6 '
     'reached the output)'),
    (r'decoder\.encoder\.layer_\d\.0\.downsample\..*', None,
     'SparseUNet 1x1 shortcut (declared, never added)'),
    (r'decoder\.encoder\.first_conv\.0\.(.+)', _sub(r'bev_neck.stem.conv.\1'), None),
    (r'decoder\.encoder\.first_conv\.1\.(.+)', _sub(r'bev_neck.stem.bn.\1'), None),
    (r'decoder\.encoder\.layer_(\d)\.(\d)\.conv1_bn_relu\.(conv|bn)\.(.+)',
     _sub(r'bev_neck.enc\1.\2.conv1.\3.\4'), None),
    (r'decoder\.encoder\.layer_(\d)\.(\d)\.conv2_bn\.(conv|bn)\.(.+)',
     _sub(r'bev_neck.enc\1.\2.conv2.\3.\4'), None),
    (r'decoder\.decoder\.up_(\d)\.upsample_layer\.([01])\.(.+)', _sub(r'bev_neck.up\1.\2.\3'),
     None),
    (r'temporal\.patch_embed\.(.+)', _sub(r'temporal.patch_embed.\1'), None),
    (r'temporal\.query_linear\.(.+)', _sub(r'temporal.query.\1'), None),
    (r'temporal\.out_proj\.0\.(.+)', _sub(r'temporal.out_norm.\1'), None),
    (r'temporal\.out_proj\.1\.(.+)', _sub(r'temporal.out_proj.\1'), None),
    (r'temporal\.upsample\.(.+)', _sub(r'temporal.unpatch.\1'), None),
    (r'temporal\.diff_motion_module\.(in_conv\.0|path1\.0|path2|path3\.0|w)\.(.+)',
     lambda m: f'temporal.motion.{_MOTION[m.group(1)]}.{m.group(2)}', None),
    (r'temporal\.blocks\.(\d+)\.(temporal_transformer_first|space_transformer|'
     r'temporal_transformer_second)\.(.+)', _temporal_block_rule, None),
    (r'heads\.map_out\.(binimg|offsets|centerness|flow)\.(.+)', _head_rule, None),
    (r'semantic_head\.in_layer\.0\.(.+)', _sub(r'semantic_head.in_layer.conv.\1'), None),
    (r'semantic_head\.in_layer\.1\.(.+)', _sub(r'semantic_head.in_layer.bn.\1'), None),
    (r'semantic_head\.layers\.(\d+)\.block\.0\.(.+)', _sub(r'semantic_head.blocks.\1.conv1.conv.\2'),
     None),
    (r'semantic_head\.layers\.(\d+)\.block\.1\.(.+)', _sub(r'semantic_head.blocks.\1.conv1.bn.\2'),
     None),
    (r'semantic_head\.layers\.(\d+)\.block\.4\.(.+)', _sub(r'semantic_head.blocks.\1.conv2.conv.\2'),
     None),
    (r'semantic_head\.layers\.(\d+)\.block\.5\.(.+)', _sub(r'semantic_head.blocks.\1.conv2.bn.\2'),
     None),
    (r'semantic_head\.out_layer\.(.+)', _sub(r'semantic_head.out_layer.\1'), None),
]
_COMPILED = [(re.compile(p), f, why) for p, f, why in _RULES]


# spconv 2 stores conv weights as (out, kh, kw, in) ("KRSC"; spconv 1 and FILTER_HWIO: (kh, kw,
# in, out)); the dense stand-ins want (out, in, kh, kw) for Conv2d and (in, out, kh, kw) for
# ConvTranspose2d. Tried in this order when a BEV-neck weight's shape does not fit.
_CONV_LAYOUTS = ((0, 3, 1, 2), (3, 2, 0, 1))
_CONVT_LAYOUTS = ((3, 0, 1, 2), (2, 3, 0, 1))


def fit_spconv_layouts(state: Dict[str, Tensor],
                       model: nn.Module) -> Tuple[Dict[str, Tensor], List[str]]:
    """Permute BEV-neck (SparseUNet) conv weights stored in an spconv layout into the model's.

    Returns:
        tuple: (state with the permuted weights, the permuted keys).
    """
    own = model.state_dict()
    out, permuted = dict(state), []
    for key, value in state.items():
        if not key.startswith('bev_neck.') or value.dim() != 4 or key not in own or \
                tuple(own[key].shape) == tuple(value.shape):
            continue
        layouts = _CONVT_LAYOUTS if '.up' in key else _CONV_LAYOUTS
        for order in layouts:
            if tuple(value.permute(order).shape) == tuple(own[key].shape):
                out[key] = value.permute(order).contiguous()
                permuted.append(key)
                break
    return out, permuted


def convert_official_state_dict(
        state: Dict[str, Tensor], prefix: str = 'net.'
) -> Tuple[Dict[str, Tensor], Dict[str, List[Tuple[str, str]]]]:
    """Map an authors' ``state_dict`` onto the official compatibility model.

    Args:
        state (dict): the Lightning ``state_dict`` (keys under ``prefix``).
        prefix (str): the network prefix. Default ``'net.'``.

    Returns:
        tuple: (converted state_dict, report) with report ``dict(dropped=[(key, reason)],
        unplaced=[(key, shape)])``.
    """
    out: Dict[str, Tensor] = {}
    dropped: List[Tuple[str, str]] = []
    unplaced: List[Tuple[str, str]] = []
    for full_key, value in state.items():
        if not full_key.startswith(prefix):
            dropped.append((full_key, f'outside {prefix!r} (trainer side: losses, loss weights, '
                                      'text encoder, metrics)'))
            continue
        key = full_key[len(prefix):]
        for pattern, rule, why in _COMPILED:
            match = pattern.fullmatch(key)
            if match is None:
                continue
            new = None if rule is None else rule(match)
            if new is None and why is not None:
                dropped.append((full_key, why))
            elif new is None:
                unplaced.append((full_key, 'x'.join(map(str, value.shape))))
            else:
                if new.endswith('bev_encoder.bev_queries'):
                    value = value.reshape(-1, value.shape[-1])  # (H, W, C) -> (H*W, C)
                if '.to_kv.' in new:
                    k, v = value.chunk(2, dim=0)  # their to_kv output is (k | v)
                    out[new.replace('.to_kv.', '.to_k.')] = k.clone()
                    out[new.replace('.to_kv.', '.to_v.')] = v.clone()
                    break
                out[new] = value
            break
        else:
            unplaced.append((full_key, 'x'.join(map(str, value.shape))))
    return out, dict(dropped=dropped, unplaced=unplaced)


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
    from tgrip.registry import MODELS
    from tgrip.utils import load_config, register_all_modules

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
    import os
    import os.path as osp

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
    from tgrip.utils.checkpoint import atomic_torch_save
    atomic_torch_save(dict(state_dict=converted, meta=meta), dst)
    return report
