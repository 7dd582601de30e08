"""Cosine loss between the semantic head and the teacher's per-cell embedding target.

Hand-written (docs/authors_model.md §4, §6). The target arrives compactly: an index map
(B, H, W) into a per-sample embedding table (B, K+1, C) whose row 0 is the background row (zero
or a background text embedding, chosen by the semantic-GT transform). The dense (B, C, H, W)
target is never materialised: cosines are gathered on the prediction's device, per (cell, row).
"""
from typing import Optional

import torch
import torch.nn.functional as F
from mmengine.model import BaseModule
from torch import Tensor

from tgrip.registry import MODELS
from .utils import zero_like_graph

__all__ = ['SemanticCosineLoss']

_SELECTIONS = ('all', 'foreground', 'balanced')


@MODELS.register_module()
class SemanticCosineLoss(BaseModule):
    """loss = 1 - cos(pred_cell / |pred_cell|, target_cell / |target_cell|), averaged over cells.

    Cells taking part: not ``ignore``d, and whose target row has a non-zero norm (a zero row, e.g.
    a zero background policy or the zero padding of tables of different K, carries no direction,
    so it is excluded rather than scored as cos = 0). Among those, ``cell_selection``:

    - ``'all'``: every cell, one mean over the whole batch (the authors; with their non-zero
      background text vector about 98 % of the cells are background).
    - ``'foreground'``: cells with index > 0 only.
    - ``'balanced'``: 0.5 * mean over foreground cells + 0.5 * mean over background cells, each
      pooled over the batch; if one set is empty the other's mean alone.

    An empty selection gives 0 (with a gradient path, no NaN).

    Args:
        cell_selection (str): 'all' | 'foreground' | 'balanced'. Default 'all'.
        eps (float): norm floor for the prediction and threshold for "zero-norm" target rows.
        loss_weight (float): output multiplier.
    """

    def __init__(self,
                 cell_selection: str = 'all',
                 eps: float = 1e-6,
                 loss_weight: float = 1.0,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if cell_selection not in _SELECTIONS:
            raise ValueError(f'SemanticCosineLoss: cell_selection must be one of {_SELECTIONS}, '
                             f'got {cell_selection!r}')
        self.cell_selection = cell_selection
        self.eps = eps
        self.loss_weight = loss_weight

    def forward(self,
                pred: Tensor,
                index: Tensor,
                table: Tensor,
                ignore: Optional[Tensor] = None) -> Tensor:
        """Args:
            pred (Tensor): (B, C, H, W) predicted embeddings (not normalised).
            index (Tensor): (B, H, W) integer row of ``table`` per cell, 0 = background.
            table (Tensor): (B, K+1, C) per-sample embedding table (or (K+1, C) shared).
            ignore (Tensor, optional): (B, H, W) bool, True = cell left out.

        Returns:
            Tensor: scalar loss.
        """
        if pred.dim() != 4:
            raise ValueError('SemanticCosineLoss: pred must be (B, C, H, W), got '
                             f'{tuple(pred.shape)}')
        b, c, h, w = pred.shape
        if table.dim() == 2:
            table = table.unsqueeze(0).expand(b, -1, -1)
        if index.shape != (b, h, w) or table.shape[0] != b or table.shape[2] != c:
            raise ValueError(f'SemanticCosineLoss: index {tuple(index.shape)} / table '
                             f'{tuple(table.shape)} do not match pred {tuple(pred.shape)}')
        rows = table.shape[1]
        index = index.to(device=pred.device, dtype=torch.long).reshape(b, h * w)
        if index.numel() and (int(index.min()) < 0 or int(index.max()) >= rows):
            raise ValueError(f'SemanticCosineLoss: index values outside [0, {rows - 1}]')
        table = table.to(device=pred.device, dtype=pred.dtype)
        row_norm = table.norm(dim=-1)  # (B, K+1)
        unit_table = table / row_norm.clamp_min(self.eps).unsqueeze(-1)
        unit_pred = F.normalize(pred.reshape(b, c, h * w), dim=1, eps=self.eps)
        if rows <= c:
            # (B, K+1, HW) cosines of every cell with every row, then pick each cell's row:
            # cheaper than a dense (B, HW, C) gather whenever K+1 <= C.
            cos = torch.bmm(unit_table, unit_pred).gather(1, index.unsqueeze(1)).squeeze(1)
        else:
            gathered = unit_table.gather(1, index.unsqueeze(-1).expand(-1, -1, c))  # (B, HW, C)
            cos = (gathered * unit_pred.transpose(1, 2)).sum(-1)
        loss = 1.0 - cos  # (B, HW)
        valid = row_norm.gather(1, index) > self.eps
        if ignore is not None:
            valid = valid & ~ignore.to(device=pred.device, dtype=torch.bool).reshape(b, h * w)
        fg = valid & (index > 0)
        bg = valid & (index == 0)
        if self.cell_selection == 'all':
            out = self._mean(loss, valid, pred)
        elif self.cell_selection == 'foreground':
            out = self._mean(loss, fg, pred)
        else:
            n_fg, n_bg = int(fg.sum()), int(bg.sum())
            if n_fg and n_bg:
                out = 0.5 * self._mean(loss, fg, pred) + 0.5 * self._mean(loss, bg, pred)
            else:
                out = self._mean(loss, fg if n_fg else bg, pred)
        return self.loss_weight * out

    @staticmethod
    def _mean(loss: Tensor, mask: Tensor, pred: Tensor) -> Tensor:
        # torch.where, not multiplication: excluded cells must not leak NaN/inf into the sum.
        n = mask.sum()
        if int(n) == 0:
            return zero_like_graph(pred)
        return torch.where(mask, loss, loss.new_zeros(())).sum() / n
