"""MSE between the (already sigmoid) centerness output and the Gaussian centre heatmap.

Hand-written (docs/authors_model.md; the authors' ``SpatialLoss(norm=2)`` over all cells and frames,
no discount).
"""
from typing import Optional

from mmengine.model import BaseModule
from torch import Tensor

from tgrip.registry import MODELS
from .utils import as_frame_map, frame_discount, masked_mean

__all__ = ['CenternessLoss']


@MODELS.register_module()
class CenternessLoss(BaseModule):
    """Squared error, mean over all cells of all frames (or over ``valid`` cells if given).

    Args:
        future_discount (float): per-frame weight gamma**i. Default 1.0 (the authors do not
            discount the centerness).
        loss_weight (float): output multiplier.
    """

    def __init__(self,
                 future_discount: float = 1.0,
                 loss_weight: float = 1.0,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.future_discount = future_discount
        self.loss_weight = loss_weight

    def forward(self, pred: Tensor, target: Tensor, valid: Optional[Tensor] = None) -> Tensor:
        """Args:
            pred (Tensor): (B, T, 1, H, W) or (B, T, H, W) centerness in [0, 1] (post-sigmoid).
            target (Tensor): same shape family, Gaussian heatmap in [0, 1].
            valid (Tensor, optional): (B, T, H, W) bool, cells that count (the authors'
                ``valid_centerness``; all-true with their protocol). Default: every cell.

        Returns:
            Tensor: scalar loss.
        """
        pred = as_frame_map(pred, 'CenternessLoss pred')
        target = as_frame_map(target, 'CenternessLoss target').to(pred.dtype)
        if pred.shape != target.shape:
            raise ValueError(f'CenternessLoss: pred {tuple(pred.shape)} != target '
                             f'{tuple(target.shape)}')
        loss = (pred - target)**2 * frame_discount(pred.shape[1], self.future_discount,
                                                   pred).view(1, -1, 1, 1)
        if valid is None:
            return self.loss_weight * loss.mean()
        return self.loss_weight * masked_mean(loss, as_frame_map(valid, 'valid').bool(), pred)
