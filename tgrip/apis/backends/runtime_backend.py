"""Base class of the runtime backends: exported graphs with the torch model's outputs dict."""
import json
import os.path as osp
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch
from torch import Tensor

from ..export_graph import POSE_INPUTS
from ..onnx_export import MANIFEST

__all__ = ['RuntimeBackend', 'BackendError']


class BackendError(RuntimeError):
    """A missing or unusable graph folder, or a runtime that is not installed."""


class RuntimeBackend:
    """Runs the graphs of one export folder (``graphs.json`` + ``*.onnx``) on a runtime.

    The graphs are exported for batch 1: a batch of B windows runs window by window. Inputs and
    outputs are torch tensors on the CPU (float32), so a backend stands in for the torch model
    wherever it runs: :meth:`__call__` for ``TGRIP._forward`` (``tools/test.py``),
    :meth:`extract_img_feats` / :meth:`forward_from_img_feats` for
    :class:`tgrip.apis.StreamingPredictor` (``tools/stream.py``).

    Subclasses implement :meth:`_load` (path -> compiled graph) and :meth:`_run` (compiled graph,
    dict of float32 arrays -> list of arrays in graph-output order).

    Args:
        graph_dir (str): folder written by :func:`tgrip.apis.onnx_export.export_onnx`.
        num_threads (int, optional): intra-op threads of the runtime; default torch's.
    """

    name = 'runtime'

    def __init__(self, graph_dir: str, num_threads: Optional[int] = None):
        path = osp.join(graph_dir, MANIFEST)
        if not osp.isfile(path):
            raise BackendError(f'{graph_dir} holds no exported graphs ({MANIFEST} missing); '
                               'write them with tools/deployment/export_onnx.py')
        with open(path) as f:
            self.manifest = json.load(f)
        self.graph_dir = graph_dir
        self.num_threads = int(num_threads or torch.get_num_threads())
        self.split = self.manifest['split']
        self.output_names: List[str] = list(self.manifest['outputs'])
        self.img_shape = tuple(self.manifest['img_shape'])
        self.num_frames = int(self.manifest['num_frames'])
        # the packed camera plan's slots (None: the graphs have no bound to check)
        self.pair_slots = (self.manifest.get('camera_pairs') or {}).get('slots')
        self._graphs = {}
        for part, info in self.manifest['graphs'].items():
            file = osp.join(graph_dir, info['file'])
            if not osp.isfile(file):
                raise BackendError(f'{file} listed in {path} does not exist')
            self._graphs[part] = (self._load(file), list(info['inputs']), list(info['outputs']))

    # ------------------------------------------------------------------ runtime hooks
    def _load(self, path: str):
        raise NotImplementedError

    def _run(self, graph, feeds: Dict[str, np.ndarray]) -> List[np.ndarray]:
        raise NotImplementedError

    # ------------------------------------------------------------------ graphs
    def run_graph(self, part: str, tensors: Dict[str, Tensor]) -> List[Tensor]:
        """Run graph ``part`` on named (B = 1) tensors; returns its outputs in order."""
        if part not in self._graphs:
            raise BackendError(f'{self.graph_dir} is a {self.split!r} export without a {part!r} '
                               "graph (the streaming predictor needs --split streaming)")
        graph, names, _ = self._graphs[part]
        feeds = {n: np.ascontiguousarray(tensors[n].detach().cpu().numpy(), dtype=np.float32)
                 for n in names}
        return [torch.from_numpy(np.asarray(a)) for a in self._run(graph, feeds)]

    def _check_pairs(self, outs: List[Tensor]) -> None:
        """Refuse a window with more visible (camera, query) pairs than the packed camera
        plan's slots (the graph then dropped queries): the last graph output holds them."""
        if self.pair_slots is None:
            return
        most = int(outs[-1].max())
        if most > self.pair_slots:
            raise BackendError(
                f'a frame has {most} visible (camera, query) pairs, the graphs in '
                f'{self.graph_dir} have {self.pair_slots} slots: export again with a larger '
                'model.bev_encoder.layer_cfg.cross_attn_cfg.packed_pairs (--cfg-options)')

    def _check_img_shape(self, imgs: Tensor) -> None:
        if tuple(imgs.shape[-2:]) != self.img_shape:
            raise BackendError(f'images of {tuple(imgs.shape[-2:])} px; the graphs were '
                               f'exported for {self.img_shape} (export again with --img)')

    def extract_img_feats(self, imgs: Tensor) -> List[Tensor]:
        """``TGRIP.extract_img_feats`` on the image-encoder graph, frame by frame.

        Args:
            imgs (Tensor): (B, T, N, 3, H, W) normalised.

        Returns:
            list[Tensor]: per level (B, T, N, C, H_l, W_l).
        """
        self._check_img_shape(imgs)
        rows = []
        for b in range(imgs.shape[0]):
            frames = [self.run_graph('image_encoder', dict(imgs=imgs[b:b + 1, t:t + 1]))
                      for t in range(imgs.shape[1])]
            rows.append([torch.cat(level, 1) for level in zip(*frames)])
        return [torch.cat(level, 0) for level in zip(*rows)]

    def forward_from_img_feats(self, levels: Sequence[Tensor],
                               inputs: Dict[str, Tensor]) -> Dict[str, Tensor]:
        """:func:`tgrip.apis.forward_from_img_feats` on the BEV graph.

        Args:
            levels (list[Tensor]): per level (B, T_in, N, C, H_l, W_l).
            inputs (dict): the pose inputs (``cam2img`` ... ``bev_aug``; ``bev_aug`` may be
                absent = identity).

        Returns:
            dict[str, Tensor]: the head outputs, (B, T_out, ., bev_h, bev_w) each.
        """
        inputs = self._with_aug(inputs, levels[0].shape[0])
        outs = []
        for b in range(levels[0].shape[0]):
            feeds = {f'level{i}': lv[b:b + 1] for i, lv in enumerate(levels)}
            feeds.update({k: inputs[k][b:b + 1] for k in POSE_INPUTS})
            outs.append(self.run_graph('bev', feeds))
            self._check_pairs(outs[-1])
        return self._outputs(outs)

    def __call__(self, inputs: Dict[str, Tensor]) -> Dict[str, Tensor]:
        """``TGRIP._forward`` without the semantic head: the preprocessed batch (``imgs``
        (B, T_in, N, 3, H, W) and the pose inputs) -> the head outputs dict."""
        imgs = inputs['imgs']
        self._check_img_shape(imgs)
        if self.split == 'streaming':
            return self.forward_from_img_feats(self.extract_img_feats(imgs), inputs)
        inputs = self._with_aug(inputs, imgs.shape[0])
        outs = []
        for b in range(imgs.shape[0]):
            outs.append(self.run_graph('full', {k: inputs[k][b:b + 1]
                                                for k in ('imgs', *POSE_INPUTS)}))
            self._check_pairs(outs[-1])
        return self._outputs(outs, device=imgs.device)

    @staticmethod
    def _with_aug(inputs: Dict[str, Tensor], batch: int) -> Dict[str, Tensor]:
        if inputs.get('bev_aug') is None:
            inputs = dict(inputs, bev_aug=torch.eye(4).expand(batch, 4, 4))
        return inputs

    def _outputs(self, outs: List[List[Tensor]], device=None) -> Dict[str, Tensor]:
        result = {name: torch.cat([o[i] for o in outs], 0)
                  for i, name in enumerate(self.output_names)}
        if device is not None:
            result = {k: v.to(device) for k, v in result.items()}
        return result
