"""L1 loss on the centre offsets inside instances (the authors' auxiliary offsets head).

Hand-written (docs/authors_model.md; ``SpatialLoss(norm=1, ignore 255)``). Optional: the paper does
not mention it and the post-processing does not use the offsets.
"""
from typing import Optional

from mmengine.model import BaseModule
from torch import Tensor

from tgrip.registry import MODELS
from .utils import frame_discount, masked_mean

__all__ = ['OffsetLoss']


@MODELS.register_module()
class OffsetLoss(BaseModule):
    """L1 over elements with target != ignore_index (instance cells), mean over those elements.

    Args:
        future_discount (float): per-frame weight gamma**i. Default 1.0 (authors).
        ignore_index (float): target value outside instances. Default 255.
        loss_weight (float): output multiplier.
    """

    def __init__(self,
                 future_discount: float = 1.0,
                 ignore_index: float = 255,
                 loss_weight: float = 1.0,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.future_discount = future_discount
        self.ignore_index = ignore_index
        self.loss_weight = loss_weight

    def forward(self, pred: Tensor, target: Tensor) -> Tensor:
        """Args:
            pred (Tensor): (B, T, 2, H, W) offsets (channel 0 = Δrow, 1 = Δcolumn).
            target (Tensor): (B, T, 2, H, W), ``ignore_index`` outside instances.

        Returns:
            Tensor: scalar loss (0 without NaN when no cell is labelled).
        """
        if pred.dim() != 5 or pred.shape != target.shape:
            raise ValueError(f'OffsetLoss: pred {tuple(pred.shape)} and target '
                             f'{tuple(target.shape)} must both be (B, T, 2, H, W)')
        valid = target != self.ignore_index
        target = target.masked_fill(~valid, 0).to(pred.dtype)
        loss = (pred - target).abs() * frame_discount(pred.shape[1], self.future_discount,
                                                      pred).view(1, -1, 1, 1, 1)
        return self.loss_weight * masked_mean(loss, valid, pred)
