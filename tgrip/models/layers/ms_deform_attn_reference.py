"""Multi-scale deformable attention: the sampling convention and the per-level reference.

:func:`ms_deform_attn_pytorch` samples each level with ``F.grid_sample`` and sums the weighted
samples: slow, but plainly the definition, so it is the reference the other implementations
are checked against (``impl='reference'`` of :class:`tgrip.models.layers.MSDeformAttn`).

Sampling convention (shared with mmcv's kernel): a location ``(x, y)`` in ``[0, 1]^2`` addresses a
level of size ``(H, W)`` with ``align_corners=False`` semantics, i.e. the continuous pixel
coordinate is ``(x W - 0.5, y H - 0.5)``; ``((col + 0.5) / W, (row + 0.5) / H)`` is the centre of
cell ``(row, col)``. Bilinear interpolation, zeros outside the map. Locations are ``(x, y)`` =
(column, row) order (the authors' bug D stacked (row, column)).
"""
from typing import List, Sequence, Tuple, Union

import torch
import torch.nn.functional as F

__all__ = ['ms_deform_attn_pytorch', 'shape_list', 'check_shapes', 'SpatialShapes']

SpatialShapes = Union[torch.Tensor, Sequence[Sequence[int]]]


def shape_list(spatial_shapes: SpatialShapes) -> List[Tuple[int, int]]:
    """(L, 2) tensor or sequence -> ``[(H_l, W_l)]`` of Python ints."""
    if isinstance(spatial_shapes, torch.Tensor):
        spatial_shapes = spatial_shapes.tolist()
    return [(int(h), int(w)) for h, w in spatial_shapes]


def check_shapes(shapes: List[Tuple[int, int]], num_value: int, num_levels: int) -> None:
    """ValueError unless ``shapes`` has ``num_levels`` levels of ``num_value`` cells in all."""
    if len(shapes) != num_levels:
        raise ValueError(f'spatial_shapes has {len(shapes)} levels, sampling_locations '
                         f'{num_levels}')
    if sum(h * w for h, w in shapes) != num_value:
        raise ValueError(f'value has {num_value} elements per head, spatial_shapes {shapes} '
                         f'sum to {sum(h * w for h, w in shapes)}')


def ms_deform_attn_pytorch(value: torch.Tensor, spatial_shapes: SpatialShapes,
                           sampling_locations: torch.Tensor,
                           attention_weights: torch.Tensor) -> torch.Tensor:
    """Pure-PyTorch multi-scale deformable attention (any device, any float dtype).

    Args:
        value (Tensor): (B, S, M, D) per-head values of all levels, flattened level after level,
            each level row-major (S = sum of H_l W_l).
        spatial_shapes (Tensor | sequence): (L, 2) ``(H_l, W_l)`` per level.
        sampling_locations (Tensor): (B, Q, M, L, P, 2) normalised ``(x, y)`` in [0, 1]
            (outside samples zeros).
        attention_weights (Tensor): (B, Q, M, L, P), usually softmax-normalised over L*P.

    Returns:
        Tensor: (B, Q, M*D), heads concatenated (head-major), in the wider of the value and
        location dtypes.
    """
    shapes = shape_list(spatial_shapes)
    bs, num_value, num_heads, head_dims = value.shape
    _, num_query, _, num_levels, num_points, _ = sampling_locations.shape
    check_shapes(shapes, num_value, num_levels)
    # Compute in the wider of the value / location dtypes: under bf16 autocast the values may be
    # bf16 while the locations stay float32, and rounding locations to bf16 would move samples
    # by up to ~1/256 of the map.
    dtype = torch.promote_types(value.dtype, sampling_locations.dtype)
    values = value.to(dtype).split([h * w for h, w in shapes], dim=1)
    grids = sampling_locations.to(dtype) * 2.0 - 1.0  # grid_sample's [-1, 1], align_corners=False
    out = None
    for lvl, (h, w) in enumerate(shapes):
        # (B, HW, M, D) -> (B*M, D, H, W)
        v = values[lvl].permute(0, 2, 3, 1).reshape(bs * num_heads, head_dims, h, w)
        # (B, Q, M, P, 2) -> (B*M, Q, P, 2)
        g = grids[:, :, :, lvl].transpose(1, 2).reshape(bs * num_heads, num_query, num_points, 2)
        sampled = F.grid_sample(v, g, mode='bilinear', padding_mode='zeros',
                                align_corners=False)  # (B*M, D, Q, P)
        wts = attention_weights[:, :, :, lvl].transpose(1, 2).reshape(
            bs * num_heads, 1, num_query, num_points).to(dtype)
        term = (sampled * wts).sum(-1)  # (B*M, D, Q)
        out = term if out is None else out + term
    # (B*M, D, Q) -> (B, M*D, Q) -> (B, Q, M*D)
    return out.reshape(bs, num_heads * head_dims, num_query).transpose(1, 2).contiguous()
