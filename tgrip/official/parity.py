"""Parity of the official compatibility model with the authors' own forward.

The reference is a probe fixture (``official_outputs_<range>.npz``; the stored ones:
:data:`PROBE_FIXTURES`, ``data/README.md``): what the authors' model computed from rule-defined
weights and inputs, sampled at fixed flat indices of every stage's output. This module rebuilds
those weights and inputs from the same rules (so no checkpoint is stored anywhere), runs our
model on them and measures, per fixture tensor, ``max |ours[idx] - theirs| / std(theirs)``.

The rules (re-implemented here from their specification):
    * weights: each tensor a pure function of its key and shape, seeded by ``crc32(key) + salt``;
      ``num_batches_tracked`` 0, ``running_var`` U[0.5, 1.5), ``running_mean`` 0.1 N(0, 1), 1-d
      ``weight`` 1 + 0.1 N(0, 1), other 1-d 0.1 N(0, 1), everything else N(0, 1) / sqrt(fan_in)
      (draws in float64, then float32); keys under ``net.`` as in a Lightning file;
    * images: ``0.8 sin(2 pi (x (1 + n % 3) + y (1 + c)) + 0.7 t + 0.3 n + phase)
      + 0.2 cos(10 pi x y + c + 0.1 n)`` with x, y in [0, 1) along width / height.

Fixture layout: ``input.<name>`` (their forward's arguments: rots, trans, intrins, bev_aug,
egoTin_to_seq, future_egomotion) and, per probed tensor, ``<name>.shape`` / ``.idx`` / ``.val``;
the per-tensor std comes from ``<name>.std`` or the JSON summary beside the file
(``official_parity_<range>.json``).
"""
import functools
import json
import os.path as osp
import tempfile
import zlib
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
from torch import Tensor

from tgrip.geometry.egomotion import pose_vec_to_mat
from tgrip.utils.checkpoint import safe_torch_load
from .converter import build_model_from_config, convert_official_checkpoint

__all__ = ['MANIFEST', 'PROBE_FIXTURES', 'read_manifest', 'rule_tensor', 'rule_state_dict',
           'rule_images', 'rule_model', 'load_probe_fixture', 'fixture_inputs', 'run_probes',
           'probe_errors', 'DERIVED_BUFFERS']

DATA_DIR = osp.join(osp.dirname(osp.abspath(__file__)), 'data')
# every key / shape / dtype of the authors' long-range checkpoint with the 512-d semantic head
MANIFEST = osp.join(DATA_DIR, 'official_state_dict.tsv')
# the stored probe fixtures of the authors' forward, per range (salt 0, phase 0, 224x400)
PROBE_FIXTURES = {rng: osp.join(DATA_DIR, f'official_probes_{rng}.npz')
                  for rng in ('long', 'short')}
# buffers their model computes from its config (not in a converted checkpoint)
DERIVED_BUFFERS = ('coord_selector.dense_vox_coords', 'coord_selector.dense_vox_idx')


def read_manifest(path: str = MANIFEST) -> List[Tuple[str, Tuple[int, ...], str, str]]:
    """[(key, shape, dtype, kind)] from a manifest TSV (``key shape dtype kind``)."""
    rows = []
    with open(path) as f:
        for line in f:
            if line.startswith('#') or line.startswith('key\t') or not line.strip():
                continue
            key, shape, dtype, kind = line.rstrip('\n').split('\t')
            dims = () if shape == 'scalar' else tuple(int(s) for s in shape.split('x'))
            rows.append((key, dims, dtype, kind))
    return rows


def rule_tensor(key: str, shape: Sequence[int], salt: int = 0) -> Tensor:
    """The rule value of one state_dict entry (see the module docstring)."""
    shape = tuple(int(s) for s in shape)
    leaf = key.rsplit('.', 1)[-1]
    if leaf == 'num_batches_tracked':
        return torch.zeros(shape, dtype=torch.int64)
    gen = torch.Generator().manual_seed(zlib.crc32(key.encode()) + salt)
    if leaf == 'running_var':
        # float32 draw, then the offset (the order decides the last bit)
        return 0.5 + torch.rand(shape, generator=gen, dtype=torch.float64).float()
    draw = torch.randn(shape, generator=gen, dtype=torch.float64)
    if leaf == 'running_mean':
        return (0.1 * draw).float()
    if len(shape) <= 1:
        return (1.0 + 0.1 * draw).float() if leaf == 'weight' else (0.1 * draw).float()
    return (draw / np.sqrt(int(np.prod(shape[1:])))).float()


def rule_state_dict(manifest: str = MANIFEST, salt: int = 0, semantic_dim: Optional[int] = None,
                    prefix: str = 'net.') -> Dict[str, Tensor]:
    """A whole authors'-layout ``state_dict`` from the rule.

    Args:
        manifest (str): the key list.
        salt (int): added to every seed (another, equally valid checkpoint).
        semantic_dim (int, optional): width of the semantic head's last layer (768 for
            CLIP-L/14); default the manifest's (512).
        prefix (str): Lightning's network prefix.
    """
    state = {}
    for key, shape, _, _ in read_manifest(manifest):
        if key in DERIVED_BUFFERS:
            continue
        if semantic_dim is not None and key.startswith('semantic_head.out_layer.'):
            shape = (semantic_dim, ) + tuple(shape[1:])
        state[prefix + key] = rule_tensor(key, shape, salt)
    return state


def rule_images(t: int = 3, n: int = 6, h: int = 224, w: int = 400, phase: float = 0.0) -> Tensor:
    """(1, t, n, 3, h, w) normalised images from the rule (see the module docstring)."""
    y = (torch.arange(h, dtype=torch.float64) / h).view(1, 1, 1, h, 1)
    x = (torch.arange(w, dtype=torch.float64) / w).view(1, 1, 1, 1, w)
    ti = torch.arange(t, dtype=torch.float64).view(t, 1, 1, 1, 1)
    ni = torch.arange(n, dtype=torch.float64).view(1, n, 1, 1, 1)
    ci = torch.arange(3, dtype=torch.float64).view(1, 1, 3, 1, 1)
    a = 2 * np.pi * (x * (1 + ni % 3) + y * (1 + ci)) + 0.7 * ti + 0.3 * ni + phase
    b = 2 * np.pi * 5 * x * y + ci + 0.1 * ni
    return (0.8 * torch.sin(a) + 0.2 * torch.cos(b)).float()[None]


def rule_model(config: str, salt: int = 0) -> torch.nn.Module:
    """The model of an official ``config`` with the rule weights, loaded the way a released
    file is: saved in the authors' Lightning layout (with a hyper-parameter object beside the
    tensors, as their files carry), converted by :func:`convert_official_checkpoint` against
    ``config`` and read back weights-only.

    Args:
        config (str): an official config (``configs/official/``); its semantic head, if any,
            sets the width of the rule head.
        salt (int): added to every seed of the rule weights.

    Returns:
        torch.nn.Module: the model in eval mode.

    Raises:
        OfficialCheckpointError: the rule checkpoint does not fit ``config``.
    """
    model = build_model_from_config(config, semantic_dim=512)
    semantic_dim = None
    if model.semantic_head is not None:
        semantic_dim = model.semantic_head.out_layer.out_channels
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = osp.join(tmp, 'rule.ckpt'), osp.join(tmp, 'rule.pth')
        # Lightning layout, with a hyper-parameter object as their files carry
        torch.save(dict(state_dict=rule_state_dict(salt=salt, semantic_dim=semantic_dim),
                        epoch=0, hyper_parameters=dict(
                            optimizer=functools.partial(torch.optim.AdamW, lr=3e-4))), src)
        convert_official_checkpoint(src, dst, config)
        state = safe_torch_load(dst, map_location='cpu')['state_dict']
    del model
    model = build_model_from_config(config, semantic_dim)
    model.load_state_dict(state, strict=False)
    return model.eval()


def load_probe_fixture(path: str) -> dict:
    """``dict(inputs={name: array}, probes={name: (shape, idx, val)}, std={name: float},
    meta=dict)`` from a fixture ``.npz`` (std from ``<name>.std`` or the JSON beside it)."""
    if not osp.isfile(path):
        raise FileNotFoundError(f'parity fixture {path} not found')
    data = np.load(path)
    inputs = {k[len('input.'):]: data[k] for k in data.files if k.startswith('input.')}
    names = sorted({k[:-len('.val')] for k in data.files if k.endswith('.val')})
    probes = {n: (tuple(int(s) for s in data[n + '.shape']), data[n + '.idx'], data[n + '.val'])
              for n in names}
    std, meta = {}, {}
    summary = osp.join(osp.dirname(path),
                       osp.basename(path).replace('official_outputs_', 'official_parity_')
                       .replace('.npz', '.json'))
    if osp.isfile(summary) and summary != path:
        with open(summary) as f:
            meta = json.load(f)
        std = {n: float(v['std']) for n, v in meta.get('tensors', {}).items()}
    for n in names:
        if n + '.std' in data.files:
            std[n] = float(data[n + '.std'])
    missing = [n for n in names if n not in std]
    if missing:
        raise ValueError(f'{path}: no std for {missing} (needs <name>.std or {summary})')
    meta.setdefault('img', [224, 400])
    for key in ('img', 'salt', 'phase', 'range'):
        if 'meta.' + key in data.files:
            meta[key] = data['meta.' + key].tolist()
    return dict(inputs=inputs, probes=probes, std=std, meta=meta)


def fixture_inputs(fixture: dict, images: Tensor) -> Dict[str, Tensor]:
    """Our model's ``inputs`` dict from the fixture's geometry and the (normalised) images.

    ``rots`` / ``trans`` -> ``cam2ego``; ``intrins`` -> ``cam2img`` (already of the input
    images); ``egoTin_to_seq`` -> ``ego2present``; ``bev_aug`` of the first frame; the ego-motion
    vectors ``future_egomotion[:, :T_in - 1]`` (motion into frames -1 and 0) -> ``ego_prev2cur``
    matrices that our model turns back into the same vectors.
    """
    inp = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in fixture['inputs'].items()}
    b, t, n = inp['rots'].shape[:3]
    cam2ego = torch.eye(4).repeat(b, t, n, 1, 1)
    cam2ego[..., :3, :3] = inp['rots']
    cam2ego[..., :3, 3] = inp['trans'][..., 0]
    prev2cur = torch.eye(4, dtype=torch.float64).repeat(b, t, 1, 1)
    vec = fixture['inputs']['future_egomotion'][:, :t - 1].astype(np.float64)
    prev2cur[:, 1:] = torch.from_numpy(pose_vec_to_mat(vec))
    return dict(imgs=images, cam2img=inp['intrins'], cam2ego=cam2ego,
                ego2present=inp['egoTin_to_seq'], bev_aug=inp['bev_aug'][:, 0],
                ego_prev2cur=prev2cur.float())


def run_probes(model: torch.nn.Module, inputs: Dict[str, Tensor],
               cached_image_feats: Optional[dict] = None) -> Dict[str, Tensor]:
    """Every probed stage of ``model`` (a TGRIP built from an official config), in the layout
    of the authors' modules.

    Args:
        model: in eval mode.
        inputs: :func:`fixture_inputs`.
        cached_image_feats (dict, optional): filled with / reused for the backbone and neck
            outputs (they do not depend on the BEV grid, so a second range can skip them).

    Returns:
        dict[str, Tensor]: fixture tensor name -> our tensor.
    """
    out: Dict[str, Tensor] = {}
    hooks = []
    imgs = inputs['imgs']
    b, t, n = imgs.shape[:3]

    def keep(name, fn=lambda x: x):
        def hook(_module, _args, result):
            out[name] = fn(result).detach()
        return hook

    cache = cached_image_feats if cached_image_feats is not None else {}
    if 'neck' in cache:
        backbone, neck = model.backbone, model.neck
        model.backbone = _Replay(cache['backbone'])
        model.neck = _Replay(cache['neck'])
    else:
        backbone = neck = None
        hooks.append(model.backbone.register_forward_hook(
            lambda m, a, r: cache.__setitem__('backbone', [x.detach() for x in r])))
        hooks.append(model.neck.register_forward_hook(
            lambda m, a, r: cache.__setitem__('neck', r.detach())))
    hooks.append(model.bev_encoder.register_forward_hook(keep(
        'view_transform.0', lambda x: x.permute(0, 1, 3, 4, 2).reshape(x.shape[0], x.shape[1],
                                                                      -1, x.shape[2]))))
    if model.bev_neck is not None:
        hooks.append(model.bev_neck.register_forward_hook(keep('decoder', lambda x: x.flatten(0, 1))))
    hooks.append(model.temporal.register_forward_hook(keep('temporal')))
    try:
        with torch.no_grad():
            outputs = model._forward(inputs, with_semantic=model.semantic_head is not None)
    finally:
        for h in hooks:
            h.remove()
        if backbone is not None:
            model.backbone, model.neck = backbone, neck
    out['backbone.out0'], out['backbone.out1'] = cache['backbone'][0], cache['backbone'][1]
    out['neck'] = cache['neck']
    names = dict(segmentation='binimg', offsets='offsets', centerness='centerness', flow='flow')
    for ours, theirs in names.items():
        if ours in outputs:
            out[f'heads.{theirs}'] = outputs[ours].flatten(0, 1)
            out[f'output.bev.{theirs}'] = outputs[ours]
    if 'semantic' in outputs:
        out['semantic_head'] = outputs['semantic'][:, None]
        out['output.semantic.semantic_bev'] = outputs['semantic'][:, None]
    return out


class _Replay(torch.nn.Module):
    """Returns a stored result (skips a stage whose output is already known)."""

    def __init__(self, value):
        super().__init__()
        self.value = value

    def forward(self, *args, **kwargs):
        return self.value


def probe_errors(ours: Dict[str, Tensor], fixture: dict) -> Dict[str, Optional[float]]:
    """``max |ours[idx] - theirs| / std(theirs)`` per fixture tensor (None: not produced or of
    another shape)."""
    errors: Dict[str, Optional[float]] = {}
    for name, (shape, idx, val) in fixture['probes'].items():
        tensor = ours.get(name)
        if tensor is None or tuple(tensor.shape) != tuple(shape):
            errors[name] = None
            continue
        flat = tensor.reshape(-1).double()[torch.as_tensor(idx, dtype=torch.long)]
        diff = (flat - torch.as_tensor(val, dtype=torch.float64)).abs().max().item()
        errors[name] = diff / fixture['std'][name]
    return errors
