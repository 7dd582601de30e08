"""Auxiliary semantic head (paper §III-C): BEV features -> per-cell teacher embedding, t = 0.

Hand-written from the paper and the authors' design. The T_in frames are collapsed into channels
(no 3-D ops), fused by Conv1x1 (no bias) + BN + ReLU, refined by M residual blocks and projected
by a Conv1x1 (with bias) to the teacher's embedding width (``out_channels``). No output
normalisation: the cosine loss normalises. Training only; the model drops it at inference.

The authors wrap every residual block in a second, outer residual (x <- block(x) + x, where the
block already adds its identity). The paper describes plain residual blocks, so the default here
is without it; ``outer_residual=True`` reproduces the authors' forward (it has no parameters).
38 676 992 parameters for 512-d and 38 939 392 for 768-d, as the authors'.

The head owns its loss: :meth:`loss` reads the compact teacher target of the present frame
(``LoadSemanticTargets``) and returns ``loss_semantic``.
"""
import copy
from typing import Dict, List, Optional, Sequence

import torch
from mmcv.cnn import ConvModule
from mmengine.model import BaseModule
from torch import Tensor, nn

from tgrip.registry import MODELS
from ..utils import check_target_keys
from .semantic_res_block import SemanticResBlock

__all__ = ['SemanticHead']

TARGET_KEYS = ('gt_semantic_index', 'gt_semantic_table')  # + optional gt_semantic_ignore


@MODELS.register_module()
class SemanticHead(BaseModule):
    """Semantic embedding head.

    Args:
        in_channels (int): C per frame. Default 128.
        num_frames (int): T_in. Default 3.
        hidden_channels (int): width of the fused map and residual blocks. Default 1024.
        num_blocks (int): M residual blocks. Default 2.
        dropout (float): Dropout2d inside each block. Default 0.1.
        out_channels (int): the teacher's embedding width C_CLIP (512 CLIP-B, 768 CLIP-L/14,
            SigLIP2); required (configs leave it unset and the tools fill it from the teacher's
            ``describe()``, tgrip/utils/semantic_refs.py).
        outer_residual (bool): the authors' extra per-block residual. Default False.
        norm_cfg (dict): default BN.
        loss_semantic (dict): the loss of the predicted against the teacher embeddings.
            Default ``SemanticCosineLoss``.
    """

    def __init__(self,
                 in_channels: int = 128,
                 num_frames: int = 3,
                 hidden_channels: int = 1024,
                 num_blocks: int = 2,
                 dropout: float = 0.1,
                 out_channels: Optional[int] = None,
                 outer_residual: bool = False,
                 norm_cfg: dict = dict(type='BN'),
                 loss_semantic: dict = dict(type='SemanticCosineLoss'),
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if out_channels is None:
            raise ValueError('SemanticHead: out_channels is not set; it is the teacher\'s '
                             'embedding width (the tools fill it from semantic_teacher, see '
                             'tgrip.utils.resolve_semantic_refs)')
        self.in_channels = in_channels
        self.num_frames = num_frames
        self.out_channels = out_channels
        self.outer_residual = outer_residual
        self.in_layer = ConvModule(in_channels * num_frames, hidden_channels, 1,
                                   norm_cfg=norm_cfg)
        self.blocks = nn.ModuleList(
            SemanticResBlock(hidden_channels, dropout, norm_cfg) for _ in range(num_blocks))
        self.out_layer = nn.Conv2d(hidden_channels, out_channels, 1)
        self.loss_semantic = MODELS.build(copy.deepcopy(dict(loss_semantic)))

    @property
    def loss_names(self) -> List[str]:
        """Names of the losses :meth:`loss` returns (as ``loss_<name>``)."""
        return ['semantic']

    def forward(self, bev: Tensor) -> Tensor:
        """Args:
            bev (Tensor): (B, T_in, C, H, W) temporal-module output.

        Returns:
            Tensor: (B, out_channels, H, W) predicted embeddings of the present frame.
        """
        b, t, c, h, w = bev.shape
        if (t, c) != (self.num_frames, self.in_channels):
            raise ValueError(f'SemanticHead: expected (B, {self.num_frames}, {self.in_channels}, '
                             f'H, W), got {tuple(bev.shape)}')
        x = self.in_layer(bev.reshape(b, t * c, h, w))
        for block in self.blocks:
            x = block(x) + x if self.outer_residual else block(x)
        return self.out_layer(x)

    def loss(self, bev: Tensor, data_samples: Sequence) -> Dict[str, Tensor]:
        """The semantic loss of the present frame.

        Args:
            bev (Tensor): (B, T_in, C, H, W) temporal-module output.
            data_samples (Sequence[BEVDataSample]): B samples with ``gt_semantic_index``
                (H, W) rows of ``gt_semantic_table`` (K_b + 1, out_channels), 0 = background, and
                optionally ``gt_semantic_ignore`` (H, W) bool (vehicle cells without an
                embedding, left out of the loss; all samples or none carry it).

        Returns:
            dict[str, Tensor]: ``loss_semantic`` (unweighted).
        """
        check_target_keys(data_samples, TARGET_KEYS, type(self).__name__,
                          'Add the semantic-GT transform (LoadSemanticTargets) to the train '
                          'pipeline, or set model.semantic_head=None for the baseline.')
        pred = self(bev)
        device, dim = pred.device, pred.shape[1]
        index = torch.stack([torch.as_tensor(s.gt_semantic_index) for s in data_samples])
        tables = [torch.as_tensor(s.gt_semantic_table) for s in data_samples]
        if len({tuple(t.shape[1:]) for t in tables}) != 1 or tables[0].dim() != 2 \
                or tables[0].shape[1] != dim:
            shapes = [tuple(t.shape) for t in tables]
            raise ValueError(f'SemanticHead: gt_semantic_table shapes {shapes} do not match the '
                             f'head width {dim}: the semantic cache and '
                             'semantic_head.out_channels must come from the same teacher')
        # tables of different K are zero-padded to one (B, K_max+1, D) tensor; padded rows are
        # never indexed (and zero rows are excluded by the loss anyway)
        table = pred.new_zeros((len(tables), max(t.shape[0] for t in tables), dim))
        for i, t in enumerate(tables):
            table[i, :t.shape[0]] = t.to(device=device, dtype=pred.dtype)
        ignore = None
        if all('gt_semantic_ignore' in s for s in data_samples):
            ignore = torch.stack([torch.as_tensor(s.gt_semantic_ignore)
                                  for s in data_samples]).to(device=device, dtype=torch.bool)
        return dict(loss_semantic=self.loss_semantic(
            pred, index.to(device=device, dtype=torch.long), table, ignore))
