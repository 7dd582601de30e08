"""Multi-scale deformable attention on ``F.grid_sample`` in the form exported graphs run well.

:func:`ms_deform_attn_grid` computes what :func:`tgrip.models.layers.ms_deform_attn_pytorch`
(the per-level reference) computes, with two differences that matter to ONNX Runtime and
OpenVINO, whose ``GridSample`` and elementwise kernels then run on contiguous planes:

- the grid is point-major, (B M, P, Q, 2), so the samples of point p form one contiguous
  (D, Q) plane and the attention-weighted sum is P multiply-adds of planes instead of a
  (D, Q, P) product reduced over its last, short axis (a ``ReduceSum`` the runtimes run
  slowly);
- ``camera_index``: each query may read its own value map out of N (the packed camera plan of
  :class:`tgrip.models.bev_encoders.SpatialCrossAttention`). The N maps of a level are stacked
  into one tall map, with a zero row above each map and below the last, and a query's y pixel
  coordinate is clamped to [-1, H] and shifted into its map's band: every bilinear tap then
  reads its own map or a zero row, which is ``padding_mode='zeros'`` of the single map.

Same sampling convention as the reference (``align_corners=False``, ``(x, y)`` order, zeros
outside; with ``camera_index`` NaN locations read zeros, on one map they give what
``grid_sample`` gives). No in-place ops, no data-dependent shapes.
"""
from typing import List, Optional, Sequence, Tuple, Union

import torch
import torch.nn.functional as F

__all__ = ['ms_deform_attn_grid']

SpatialShapes = Union[torch.Tensor, Sequence[Sequence[int]]]


def _shapes(spatial_shapes: SpatialShapes) -> List[Tuple[int, int]]:
    if isinstance(spatial_shapes, torch.Tensor):
        spatial_shapes = spatial_shapes.tolist()
    return [(int(h), int(w)) for h, w in spatial_shapes]


def ms_deform_attn_grid(value: torch.Tensor, spatial_shapes: SpatialShapes,
                        sampling_locations: torch.Tensor, attention_weights: torch.Tensor,
                        camera_index: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Deformable attention sampling with point-major ``grid_sample`` (see the module docstring).

    Args:
        value (Tensor): (B, S, M, D) per-head values of all levels (level after level, each
            row-major, S = sum H_l W_l); with ``camera_index``: (B, N, S, M, D), N maps.
        spatial_shapes (Tensor | sequence): (L, 2) ``(H_l, W_l)``.
        sampling_locations (Tensor): (B, Q, M, L, P, 2) normalised ``(x, y)`` in [0, 1].
        attention_weights (Tensor): (B, Q, M, L, P).
        camera_index (Tensor, optional): (B, Q) integer, the map each query reads
            (0 <= index < N).

    Returns:
        Tensor: (B, Q, M*D), heads concatenated (head-major), in the wider of the value and
        location dtypes.
    """
    shapes = _shapes(spatial_shapes)
    bs, num_query, num_heads, num_levels, num_points, _ = sampling_locations.shape
    head_dims = value.shape[-1]
    if len(shapes) != num_levels:
        raise ValueError(f'spatial_shapes has {len(shapes)} levels, sampling_locations '
                         f'{num_levels}')
    if sum(h * w for h, w in shapes) != value.shape[-3]:
        raise ValueError(f'value has {value.shape[-3]} elements per head, spatial_shapes '
                         f'{shapes} sum to {sum(h * w for h, w in shapes)}')
    stacked = camera_index is not None
    if stacked and value.dim() != 5:
        raise ValueError(f'camera_index needs value (B, N, S, M, D), got {tuple(value.shape)}')
    dtype = torch.promote_types(value.dtype, sampling_locations.dtype)
    values = value.to(dtype).split([h * w for h, w in shapes], dim=-3)
    loc = sampling_locations.to(dtype)
    if stacked:  # a NaN y would survive the clamp and the shift into the band
        # (kept out of the one-map path, which samples NaN as the reference does: with it
        # OpenVINO 2026.5 computed the demo graph's outputs 5 % of their std off, while the
        # attention alone ran right)
        loc = loc.nan_to_num(nan=-1.0)
    # (B, Q, M, L, P) -> per level (B, M, P, Q): point-major
    loc_x = loc[..., 0].permute(0, 2, 3, 4, 1)
    loc_y = loc[..., 1].permute(0, 2, 3, 4, 1)
    wts = attention_weights.to(dtype).permute(0, 2, 3, 4, 1)
    if stacked:
        num_cams = value.shape[1]
        cam = camera_index.to(dtype)[:, None, None, :]  # (B, 1, 1, Q)
    out = None
    for lvl, (h, w) in enumerate(shapes):
        gx = loc_x[:, :, lvl] * 2.0 - 1.0  # (B, M, P, Q)
        if stacked:
            # (B, N, H W, M, D) -> (B, N, H, W, M D); a zero row above each map, one below all
            v = values[lvl].reshape(bs, num_cams, h, w, num_heads * head_dims)
            v = F.pad(v, (0, 0, 0, 0, 1, 0)).reshape(bs, num_cams * (h + 1), w, -1)
            v = F.pad(v, (0, 0, 0, 0, 0, 1))
            rows = num_cams * (h + 1) + 1
            py = (loc_y[:, :, lvl] * h - 0.5).clamp(-1.0, float(h))
            gy = (cam * (h + 1) + 1.0 + py + 0.5) * (2.0 / rows) - 1.0
        else:
            v = values[lvl].reshape(bs, h, w, num_heads * head_dims)
            rows = h
            gy = loc_y[:, :, lvl] * 2.0 - 1.0
        # (B, rows, W, M D) -> (B M, D, rows, W)
        v = v.reshape(bs, rows, w, num_heads, head_dims).permute(0, 3, 4, 1, 2).reshape(
            bs * num_heads, head_dims, rows, w)
        grid = torch.stack([gx, gy], -1).reshape(bs * num_heads, num_points, num_query, 2)
        sampled = F.grid_sample(v, grid, mode='bilinear', padding_mode='zeros',
                                align_corners=False)  # (B M, D, P, Q)
        weight = wts[:, :, lvl].reshape(bs * num_heads, 1, num_points, num_query)
        for p in range(num_points):
            term = sampled[:, :, p] * weight[:, :, p]  # (B M, D, Q)
            out = term if out is None else out + term
    # (B M, D, Q) -> (B, Q, M D)
    return out.reshape(bs, num_heads * head_dims, num_query).transpose(1, 2)
