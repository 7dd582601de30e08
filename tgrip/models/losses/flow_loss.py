"""Smooth-L1 loss on the backward (centripetal) flow, over labelled cells only.

Hand-written (docs/authors_model.md; the authors' ``SpatialLoss(norm=1.5)``: smooth-L1 with
beta = 1 in cell units, averaged over the elements whose target is not the ignore value).
"""
from typing import Optional

import torch.nn.functional as F
from mmengine.model import BaseModule
from torch import Tensor

from tgrip.registry import MODELS
from .utils import frame_discount, masked_mean

__all__ = ['FlowLoss']


@MODELS.register_module()
class FlowLoss(BaseModule):
    """Smooth-L1 over elements with target != ignore_index.

    loss = sum_{valid e} gamma**i(e) * smoothl1(pred_e - target_e) / #valid elements, where an
    element is one channel of one cell of one frame (both channels counted separately). 0 (with a
    gradient path, no NaN) when nothing is valid.

    Args:
        beta (float): smooth-L1 transition point. Default 1.0 (PyTorch's default, the authors').
        future_discount (float): per-frame weight gamma**i. Default 1.0 (the authors do not
            discount the flow).
        ignore_index (float): target value marking unlabelled elements. Default 255.
        loss_weight (float): output multiplier.
    """

    def __init__(self,
                 beta: float = 1.0,
                 future_discount: float = 1.0,
                 ignore_index: float = 255,
                 loss_weight: float = 1.0,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.beta = beta
        self.future_discount = future_discount
        self.ignore_index = ignore_index
        self.loss_weight = loss_weight

    def forward(self, pred: Tensor, target: Tensor) -> Tensor:
        """Args:
            pred (Tensor): (B, T, 2, H, W) flow in cells (channel 0 = Δcolumn, 1 = Δrow).
            target (Tensor): (B, T, 2, H, W), same convention, ``ignore_index`` where unlabelled.

        Returns:
            Tensor: scalar loss.
        """
        if pred.dim() != 5 or pred.shape != target.shape:
            raise ValueError(f'FlowLoss: pred {tuple(pred.shape)} and target '
                             f'{tuple(target.shape)} must both be (B, T, 2, H, W)')
        valid = target != self.ignore_index
        target = target.masked_fill(~valid, 0).to(pred.dtype)  # no inf/NaN from 255 gradients
        loss = F.smooth_l1_loss(pred, target, reduction='none', beta=self.beta)
        disc = frame_discount(pred.shape[1], self.future_discount, loss)
        loss = loss * disc.view(1, -1, 1, 1, 1)
        return self.loss_weight * masked_mean(loss, valid, pred)
