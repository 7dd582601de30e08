"""Export a TGRIP inference network (no semantic head) to ONNX graphs of standard ops.

Two splits (``tools/deployment/export_onnx.py --split``):

- ``full``: one graph ``full.onnx``, the window's images + calibration + ego-motion -> heads;
- ``streaming``: ``image_encoder.onnx`` (one frame's N images -> the neck levels) and
  ``bev.onnx`` (the levels of the T_in frames + poses -> heads), which
  :class:`tgrip.apis.StreamingPredictor` drives with ``backend=...``.

Next to the graphs, ``graphs.json`` records the split, the input / output names and shapes,
the image size, T_in and N, so a runtime backend needs nothing else.

Export-friendly forms (chosen by constructor arguments that :func:`export_model_cfg` sets; the
eager default model keeps its faster paths and the same weights load into both):

- the spatial cross-attention's camera plan is *packed* (``plan_mode='packed'``, the default
  ``camera_plan``) or *dense* (``'dense'``) instead of each camera's visible queries
  re-batched to a data-dependent size (``int(counts.max())``). Packed: the frame's visible
  (camera, query) pairs in a fixed number of slots (``packed_pairs`` x Q, 1.5 by default; the
  graphs output each frame's pair count, ``camera_pairs``, and the runtime backends refuse a
  window with more pairs than slots). Dense: every query in every camera, masked, several times
  the sampling work. Both exact (to float rounding); see docs/deployment.md;
- ``ego2present`` and ``cam2ego`` are inverted in closed form as rigid transforms
  (``pose_inverse='rigid'``): ONNX has no matrix solve;
- deformable attention samples with ``grid_sample`` (ONNX ``GridSample``), not with the
  weighted gather of the eager CPU path (``impl='grid_sample'``);
- no eval-mode chunking of the encoder FFN (``ffn_chunk=None``). The export builds its own
  model from the config and loads the plain weights into it: it is never optimised by
  :func:`tgrip.apis.optimize_for_inference` (the runtimes fold batch norms and pick kernels
  themselves).

Every graph is written under a temporary name and renamed when complete and checked, so a
failed export leaves no file under the final name.
"""
import copy
import json
import os
import os.path as osp
import tempfile
from typing import Dict, List, Optional, Sequence, Tuple

import torch
from torch import Tensor

from .export_graph import PAIRS_OUTPUT, POSE_INPUTS, ExportGraph
from .streaming_predictor import forward_from_img_feats

__all__ = ['ExportError', 'export_model_cfg', 'export_onnx', 'example_inputs',
           'graph_domains', 'SPLITS', 'GRAPH_FILES', 'DEFAULT_OPSET']

SPLITS = ('full', 'streaming')
GRAPH_FILES = dict(full=('full', ), streaming=('image_encoder', 'bev'))
DEFAULT_OPSET = 18
MIN_OPSET = 17
MANIFEST = 'graphs.json'
# attentions whose exportable form is known (they take ``impl`` / ``plan_mode``)
SELF_ATTENTIONS = ('TemporalSelfAttention', 'BEVDeformableSelfAttention')
CROSS_ATTENTIONS = ('SpatialCrossAttention', )
# the spatial cross-attention's static-shape plans (``export_model_cfg(camera_plan=...)``)
CAMERA_PLANS = ('packed', 'dense')


class ExportError(RuntimeError):
    """A config that cannot be exported, or an export that failed."""


def export_model_cfg(model_cfg: dict, camera_plan: str = 'packed') -> dict:
    """A copy of a TGRIP model config in its exportable form (see the module docstring).

    Args:
        model_cfg (dict): ``cfg.model`` (late-bound fields resolved).
        camera_plan (str): the spatial cross-attention's plan, ``'packed'`` or ``'dense'``.

    Returns:
        dict: the config without semantic head, losses, loss weighting and pretrained /
        init weights, with the export modes set.

    Raises:
        ExportError: for parts whose exportable form is unknown (another BEV encoder or
            attention type).
    """
    if camera_plan not in CAMERA_PLANS:
        raise ExportError(f'camera_plan must be one of {CAMERA_PLANS}, got {camera_plan!r}')
    cfg = copy.deepcopy(dict(model_cfg))
    if cfg.get('type', 'TGRIP') != 'TGRIP':
        raise ExportError(f'model.type={cfg.get("type")!r}: only TGRIP models are exported')
    cfg['semantic_head'] = None
    cfg['loss_weighting'] = None
    cfg.pop('init_cfg', None)
    if isinstance(cfg.get('head'), dict):
        cfg['head'] = dict(cfg['head'], losses=None)
    if isinstance(cfg.get('backbone'), dict) and 'pretrained' in cfg['backbone']:
        cfg['backbone'] = dict(cfg['backbone'], pretrained=None)
    cfg['test_cfg'] = dict(cfg.get('test_cfg') or {}, semantic=False)
    enc = dict(cfg['bev_encoder'])
    if enc.get('type') != 'BEVFormerEncoder':
        raise ExportError(f'model.bev_encoder.type={enc.get("type")!r} has no exportable form '
                          '(only BEVFormerEncoder)')
    layer = dict(enc.get('layer_cfg') or {})
    if layer.get('type', 'BEVFormerLayer') != 'BEVFormerLayer':
        raise ExportError(f'bev_encoder.layer_cfg.type={layer["type"]!r} has no exportable form')
    self_attn = dict(layer.get('self_attn_cfg') or {})
    cross_attn = dict(layer.get('cross_attn_cfg') or {})
    for name, part, known in (('self_attn_cfg', self_attn, SELF_ATTENTIONS),
                              ('cross_attn_cfg', cross_attn, CROSS_ATTENTIONS)):
        kind = part.get('type', known[0])
        if kind not in known:
            raise ExportError(f'bev_encoder.layer_cfg.{name}.type={kind!r} has no exportable '
                              f'form (known: {known})')
        part.pop('sampling', None)  # the former name of impl
        part['impl'] = 'grid_sample'
    cross_attn['plan_mode'] = camera_plan
    layer.update(self_attn_cfg=self_attn, cross_attn_cfg=cross_attn, ffn_chunk=None)
    enc.update(layer_cfg=layer, pose_inverse='rigid', with_cp=False)
    cfg['bev_encoder'] = enc
    return cfg


def example_inputs(model, img_shape: Sequence[int], num_frames: int = 3,
                   num_cams: int = 6, seed: int = 0) -> Dict[str, Tensor]:
    """A plausible (B = 1) input window for tracing and checks: normalised random images, a
    ring of ``num_cams`` cameras looking outwards (rigid ``cam2ego``), pinhole intrinsics of the
    image size, and a forward-driving ego (``ego2present``, ``ego_prev2cur``); ``bev_aug`` = I.

    Returns:
        dict[str, Tensor]: ``imgs`` (1, T, N, 3, H, W) and the pose inputs, float32.
    """
    import numpy as np
    from tgrip.geometry import ego_to_present, future_egomotion
    h, w = (int(s) for s in img_shape)
    gen = torch.Generator().manual_seed(seed)
    imgs = torch.randn(1, num_frames, num_cams, 3, h, w, generator=gen)
    cam2img = torch.tensor([[0.6 * w, 0.0, w / 2 - 0.5], [0.0, 0.6 * w, h / 2 - 0.5],
                            [0.0, 0.0, 1.0]]).expand(1, num_frames, num_cams, 3, 3).clone()
    cam2ego = torch.eye(4).repeat(1, num_frames, num_cams, 1, 1)
    for n in range(num_cams):
        yaw = 2 * np.pi * n / num_cams
        # camera axes (x right, y down, z forward) -> ego (x forward, y left, z up), yawed
        base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        cam2ego[:, :, n, :3, :3] = torch.from_numpy(rz @ base).float()
        cam2ego[:, :, n, :3, 3] = torch.tensor([1.0 * np.cos(yaw), 1.0 * np.sin(yaw), 1.6])
    ego2global = np.repeat(np.eye(4)[None], num_frames, 0)
    for t in range(num_frames):
        yaw = 0.05 * t
        ego2global[t, :3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0],
                                 [0, 0, 1]]
        ego2global[t, :3, 3] = [3.0 * t, 0.4 * t, 0.0]
    ego2present = torch.from_numpy(ego_to_present(ego2global, ego2global[-1])).float()[None]
    prev2cur = np.repeat(np.eye(4)[None], num_frames, 0)
    prev2cur[1:] = future_egomotion(ego2global)[:-1]
    return dict(imgs=imgs, cam2img=cam2img, cam2ego=cam2ego, ego2present=ego2present,
                ego_prev2cur=torch.from_numpy(prev2cur).float()[None],
                bev_aug=torch.eye(4)[None])


def graph_domains(path: str) -> List[str]:
    """The op domains used by an ONNX graph (``''`` / ``'ai.onnx'`` = the default domain)."""
    import onnx
    graph = onnx.load(path, load_external_data=False)
    domains = {node.domain for node in graph.graph.node}
    for fn in graph.functions:
        domains.update(node.domain for node in fn.node)
    return sorted(domains)


def _export_one(module: ExportGraph, args: Tuple[Tensor, ...], input_names: List[str],
                output_names: List[str], path: str, opset: int) -> None:
    """Export ``module`` to ``path`` via a temporary file in the same folder (renamed when the
    graph is complete and passes the ONNX checker)."""
    import onnx
    folder = osp.dirname(osp.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix='.' + osp.basename(path) + '.', suffix='.tmp', dir=folder)
    os.close(fd)
    try:
        with torch.no_grad():
            program = torch.onnx.export(module, args, input_names=input_names,
                                        output_names=output_names, opset_version=opset,
                                        dynamo=True, external_data=False, verbose=False)
        if program is None:
            raise ExportError('torch.onnx.export returned no program')
        program.save(tmp, external_data=False)
        proto = onnx.load(tmp)
        onnx.checker.check_model(proto)
        custom = sorted({n.domain for n in proto.graph.node} - {'', 'ai.onnx'})
        if custom or proto.functions:
            raise ExportError(f'{osp.basename(path)}: ops outside the default ONNX domain '
                              f'({custom}, {len(proto.functions)} local functions)')
        os.replace(tmp, path)
    except ExportError:
        raise
    except Exception as err:  # the exporter's own errors are long; keep their first lines
        first = '\n'.join(str(err).strip().splitlines()[:6])
        raise ExportError(f'exporting {osp.basename(path)} failed: {type(err).__name__}: '
                          f'{first}') from err
    finally:
        if osp.exists(tmp):
            os.remove(tmp)


def export_onnx(model, out_dir: str, img_shape: Sequence[int], split: str = 'full',
                opset: int = DEFAULT_OPSET, num_frames: Optional[int] = None,
                num_cams: int = 6, inputs: Optional[Dict[str, Tensor]] = None) -> dict:
    """Export ``model`` (built from :func:`export_model_cfg`, eval mode, CPU) to ``out_dir``.

    Args:
        model (TGRIP): the exportable model.
        out_dir (str): created if missing; receives the graphs and ``graphs.json``.
        img_shape (tuple[int, int]): (H, W) of the network images.
        split (str): ``'full'`` or ``'streaming'``.
        opset (int): ONNX opset, >= 17.
        num_frames (int, optional): T_in (default 3, or that of ``inputs``).
        num_cams (int): N.
        inputs (dict, optional): the window to trace with (default :func:`example_inputs`).

    Returns:
        dict: the manifest written to ``graphs.json``.
    """
    if split not in SPLITS:
        raise ExportError(f'split must be one of {SPLITS}, got {split!r}')
    if int(opset) < MIN_OPSET:
        raise ExportError(f'opset {opset} < {MIN_OPSET}: the graphs need GridSample and '
                          'LayerNormalization')
    if getattr(model, 'semantic_head', None) is not None:
        raise ExportError('the model has a semantic head: build it with export_model_cfg')
    model = model.eval()
    if inputs is None:
        inputs = example_inputs(model, img_shape, num_frames or 3, num_cams)
    num_frames, num_cams = inputs['imgs'].shape[1:3]
    poses = tuple(inputs[k] for k in POSE_INPUTS)
    with torch.no_grad():
        levels = model.extract_img_feats(inputs['imgs'])
        heads = forward_from_img_feats(model, levels, dict(zip(POSE_INPUTS, poses)),
                                       tuple(img_shape))
    output_names = list(heads)
    level_names = [f'level{i}' for i in range(len(levels))]
    os.makedirs(out_dir, exist_ok=True)
    graphs = {}
    if split == 'full':
        parts = [('full', (inputs['imgs'], *poses), ['imgs', *POSE_INPUTS], output_names)]
    else:
        parts = [('image_encoder', (inputs['imgs'][:, -1:], ), ['imgs'], level_names),
                 ('bev', (*levels, *poses), [*level_names, *POSE_INPUTS], output_names)]
    slots = None
    for part, args, in_names, out_names in parts:
        module = ExportGraph(model, part, img_shape, output_names).eval()
        if module.with_pairs:
            out_names = [*out_names, PAIRS_OUTPUT]
            slots = model.bev_encoder.packed_slots(int(num_cams))
        path = osp.join(out_dir, f'{part}.onnx')
        _export_one(module, args, in_names, out_names, path, int(opset))
        graphs[part] = dict(file=f'{part}.onnx',
                            inputs={n: list(a.shape) for n, a in zip(in_names, args)},
                            outputs=out_names)
    manifest = dict(split=split, opset=int(opset), img_shape=[int(s) for s in img_shape],
                    num_frames=int(num_frames), num_cams=int(num_cams),
                    levels=[list(f.shape) for f in levels], outputs=output_names,
                    output_shapes={k: list(v.shape) for k, v in heads.items()}, graphs=graphs)
    if slots is not None:
        manifest['camera_pairs'] = dict(output=PAIRS_OUTPUT, slots=int(slots))
    tmp = osp.join(out_dir, f'.{MANIFEST}.tmp')
    with open(tmp, 'w') as f:
        json.dump(manifest, f, indent=1)
    os.replace(tmp, osp.join(out_dir, MANIFEST))
    return manifest
