"""The key rules: an authors' ``state_dict`` mapped key by key onto the official compatibility
model (``configs/official/``, its overrides in ``configs/_base_/models/tgrip_official.py``).

Dropped, and reported with the reason: the unused stride-32 backbone stage, view-transform
layers 1-5 (dead: every layer read the learned query, so only layer 6 reached the output), the
1x1 shortcuts of the SparseUNet that are never added, the two coordinate buffers their model
computes from its config, and every key outside ``net.`` (trainer side). Everything else must be
placed; a key no rule covers is reported as unplaced. The SparseUNet's conv weights may come in
an spconv layout (:func:`fit_spconv_layouts`).
"""
import re
from typing import Dict, List, Optional, Tuple

from torch import Tensor, nn

__all__ = ['convert_official_state_dict', 'fit_spconv_layouts']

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

