"""Top-k, future-discounted, class-weighted cross-entropy on the BEV segmentation.

Hand-written (docs/authors_model.md; the FIERY / PowerBEV ``SegmentationLoss`` semantics the
authors use); no library ships this exact reduction.
"""
from typing import Optional, Sequence

import torch
import torch.nn.functional as F
from mmengine.model import BaseModule
from torch import Tensor

from tgrip.registry import MODELS
from .utils import as_frame_map, frame_discount

__all__ = ['SegmentationLoss']


@MODELS.register_module()
class SegmentationLoss(BaseModule):
    """Cross-entropy over C classes with per-frame discount and hardest-pixel selection.

    Reduction, exactly:
        1. l[b, i, p] = w[y] * CE(pred[b, i, :, p], y) per pixel p (class weights w, no
           renormalisation by the weights; ignored pixels give l = 0, as PyTorch's CE).
        2. l[b, i, p] *= future_discount ** i (i = output-frame index, 0 = t = -1).
        3. For every (sample b, frame i) keep the k = max(1, int(top_k_ratio * H * W)) largest
           values (ignored pixels take part with their 0, as FIERY).
        4. Return the plain mean over the B * T * k kept values, times ``loss_weight``.
    Step 2 scales a whole (b, i) slice, so it does not change which pixels step 3 keeps.

    Args:
        class_weights (Sequence[float]): per-class weight, background first. Default (1, 2).
        top_k_ratio (float): fraction of pixels kept per (sample, frame). 1.0 = plain mean.
        future_discount (float): gamma of the per-frame weight gamma**i.
        ignore_index (int): target value that gives no loss. Default 255.
        loss_weight (float): output multiplier.
    """

    def __init__(self,
                 class_weights: Sequence[float] = (1.0, 2.0),
                 top_k_ratio: float = 0.25,
                 future_discount: float = 0.95,
                 ignore_index: int = 255,
                 loss_weight: float = 1.0,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if not 0.0 < top_k_ratio <= 1.0:
            raise ValueError(f'SegmentationLoss: top_k_ratio must be in (0, 1], got {top_k_ratio}')
        self.register_buffer('class_weights', torch.tensor(class_weights, dtype=torch.float32),
                             persistent=False)
        self.top_k_ratio = top_k_ratio
        self.future_discount = future_discount
        self.ignore_index = ignore_index
        self.loss_weight = loss_weight

    def forward(self, pred: Tensor, target: Tensor) -> Tensor:
        """Args:
            pred (Tensor): (B, T, C, H, W) logits.
            target (Tensor): (B, T, H, W) or (B, T, 1, H, W) class indices (any int dtype).

        Returns:
            Tensor: scalar loss.
        """
        if pred.dim() != 5:
            raise ValueError('SegmentationLoss: pred must be (B, T, C, H, W), got '
                             f'{tuple(pred.shape)}')
        b, t, c, h, w = pred.shape
        target = as_frame_map(target, 'SegmentationLoss target').long()
        if target.shape != (b, t, h, w):
            raise ValueError(f'SegmentationLoss: target {tuple(target.shape)} does not match '
                             f'pred {tuple(pred.shape)}')
        if self.class_weights.numel() != c:
            raise ValueError(f'SegmentationLoss: {self.class_weights.numel()} class weights for '
                             f'{c} classes')
        weight = self.class_weights.to(device=pred.device, dtype=pred.dtype)
        loss = F.cross_entropy(pred.flatten(0, 1), target.flatten(0, 1), weight=weight,
                               ignore_index=self.ignore_index, reduction='none')  # (B*T, H, W)
        loss = loss.view(b, t, h * w) * frame_discount(t, self.future_discount, loss)[None, :, None]
        k = max(1, int(self.top_k_ratio * h * w))
        if k < h * w:
            loss = loss.topk(k, dim=-1, sorted=False).values
        return self.loss_weight * loss.mean()
