"""Shared helpers of the BEV losses: shape checks, per-frame discount, masked means.

Hand-written (FIERY / PowerBEV / TGRIP conventions, docs/authors_model.md); pure functions on the
inputs' device.
"""
from typing import Optional

import torch
from torch import Tensor

__all__ = ['frame_discount', 'as_frame_map', 'masked_mean', 'zero_like_graph']


def frame_discount(num_frames: int, gamma: float, like: Tensor) -> Tensor:
    """Per-frame weights gamma**i, i = 0..T-1, as a (T,) tensor on ``like``'s device/dtype."""
    exps = torch.arange(num_frames, device=like.device, dtype=like.dtype)
    return torch.as_tensor(gamma, device=like.device, dtype=like.dtype)**exps


def as_frame_map(x: Tensor, name: str) -> Tensor:
    """(B, T, H, W) or (B, T, 1, H, W) -> (B, T, H, W)."""
    if x.dim() == 5 and x.shape[2] == 1:
        x = x[:, :, 0]
    if x.dim() != 4:
        raise ValueError(f'{name}: expected (B, T, H, W) or (B, T, 1, H, W), got {tuple(x.shape)}')
    return x


def zero_like_graph(pred: Tensor) -> Tensor:
    """A scalar 0 that stays attached to ``pred``'s graph (no NaN, no None gradients)."""
    return pred.sum() * 0.0


def masked_mean(values: Tensor, mask: Tensor, pred: Optional[Tensor] = None) -> Tensor:
    """Mean of ``values`` over ``mask`` (same shape); 0 (not NaN) when the mask is empty."""
    count = mask.sum()
    if int(count) == 0:
        return zero_like_graph(values if pred is None else pred)
    return (values * mask).sum() / count
