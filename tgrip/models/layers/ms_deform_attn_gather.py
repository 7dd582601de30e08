"""Multi-scale deformable attention as one weighted gather (``impl='gather'``, the CPU default).

Bilinear sampling followed by the attention-weighted sum is, per query and head, a weighted
sum of 4 L P value rows (the 4 corners of every sampling point). The corner weights (bilinear x
attention) and row indices are computed elementwise on contiguous planes, and
``F.embedding_bag(mode='sum', per_sample_weights=...)`` gathers and sums the rows in one fused
pass (:func:`tgrip.models.layers.weighted_row_sum.weighted_row_sum`, whose backward is chosen
by its ``backward`` argument), with no (D, Q, P) intermediate. Zero padding outside the map:
every level is copied into a table with a zero border (1 row / column before, 2 after) and the
pixel coordinates are clamped to [-1, W] x [-1, H], so every corner index is valid and corners
outside the map read zeros, as ``grid_sample(padding_mode='zeros')``. The values are read in
their (B, S, M, D) layout (table row (b S' + s) M + m): no transpose of the values. Non-finite
locations (NaN) are clamped like far-outside ones and read zeros. Same sampling convention as
:mod:`tgrip.models.layers.ms_deform_attn_reference`.
"""
from typing import List, NamedTuple, Optional, Tuple, Union

import torch
import torch.nn.functional as F

from .ms_deform_attn_reference import SpatialShapes, check_shapes, shape_list
from .weighted_row_sum import weighted_row_sum

__all__ = ['ms_deform_attn_gather', 'gather_pixels', 'pixel_table', 'PixelTable', 'level_sizes']


def level_sizes(shapes: List[Tuple[int, int]], dtype: torch.dtype, device):
    """(W, H) per level as Python floats when all levels share one shape, else (L, 1) tensors
    (broadcast over the points of a (..., L, P) tensor)."""
    if len(set(shapes)) == 1:
        return float(shapes[0][1]), float(shapes[0][0])
    size_x = torch.tensor([float(w) for _, w in shapes], dtype=dtype, device=device)
    size_y = torch.tensor([float(h) for h, _ in shapes], dtype=dtype, device=device)
    return size_x.view(-1, 1), size_y.view(-1, 1)


class PixelTable(NamedTuple):
    """The values of :func:`gather_pixels` as a zero-bordered row table, built once per value
    tensor and shared by every chunk of queries (:func:`pixel_table`)."""
    table: torch.Tensor  # (rows, D)
    shapes: List[Tuple[int, int]]
    batch: int
    heads: int
    head_dims: int
    total: int  # bordered cells per batch element
    starts: List[int]  # first bordered cell of each level


def pixel_table(value: torch.Tensor, shapes: List[Tuple[int, int]],
                dtype: Optional[torch.dtype] = None) -> PixelTable:
    """(B, S, M, D) values -> :class:`PixelTable`: level (H, W) becomes (H + 3, W + 3) with the
    map at rows / columns 1..H / W and zeros around it, so every bilinear corner of a clamped
    pixel coordinate is a valid row (corners outside the map read zeros); table row
    ``(b S' + cell) M + m``, i.e. the values in their own layout, no transpose."""
    bs, num_value, m, head_dims = value.shape
    check_shapes(shapes, num_value, len(shapes))
    dtype = dtype or value.dtype
    tables, starts, total = [], [], 0
    for (h, w), v in zip(shapes, value.to(dtype).split([h * w for h, w in shapes], 1)):
        tables.append(F.pad(v.reshape(bs, h, w, m * head_dims), (0, 0, 1, 2, 1, 2)).reshape(
            bs, (h + 3) * (w + 3), m, head_dims))
        starts.append(total)
        total += (h + 3) * (w + 3)
    table = (torch.cat(tables, 1) if len(tables) > 1 else tables[0]).reshape(-1, head_dims)
    return PixelTable(table, list(shapes), bs, m, head_dims, total, starts)


def gather_pixels(value: Union[torch.Tensor, PixelTable], shapes: List[Tuple[int, int]],
                  pix_x: torch.Tensor, pix_y: torch.Tensor,
                  attention_weights: torch.Tensor,
                  batch_index: Optional[torch.Tensor] = None,
                  backward: str = 'auto') -> torch.Tensor:
    """The core of :func:`ms_deform_attn_gather` on continuous pixel coordinates.

    Args:
        value (Tensor | PixelTable): (B, S, M, D), or its :func:`pixel_table` (reused by
            callers that gather for the queries in chunks).
        shapes (list[tuple[int, int]]): (H_l, W_l) per level.
        pix_x, pix_y (Tensor): (B, Q, M, L, P) pixel coordinates, pixel centres at integers
            (``x W_l - 0.5`` of a normalised x); overwritten when no input requires a gradient.
        attention_weights (Tensor): (B, Q, M, L, P).
        batch_index (Tensor, optional): (B, Q) integer, the batch element of ``value`` each
            query reads (``value`` then has any batch size B_v; the packed camera plan of
            :class:`tgrip.models.bev_encoders.SpatialCrossAttention`). Default: query batch b
            reads value batch b.
        backward (str): the gather's backward (``weighted_row_sum``'s ``backward``).

    Returns:
        Tensor: (B, Q, M*D).
    """
    num_bags, num_query, _, num_levels, num_points = pix_x.shape
    if isinstance(value, PixelTable):
        tab = value
        if tab.shapes != list(shapes):
            raise ValueError(f'pixel table of levels {tab.shapes}, asked for {shapes}')
    else:
        check_shapes(shapes, value.shape[1], num_levels)
        tab = pixel_table(value, shapes, torch.promote_types(value.dtype, pix_x.dtype))
    bs, m, head_dims, total, starts = tab.batch, tab.heads, tab.head_dims, tab.total, tab.starts
    table = tab.table
    dtype = table.dtype
    device = table.device
    rows = table.shape[0]
    idt = torch.int32 if rows < 2 ** 31 else torch.int64
    size_x, size_y = level_sizes(shapes, dtype, device)
    if isinstance(size_x, float):
        row_step = (shapes[0][1] + 3) * m
    else:
        row_step = torch.tensor([(w + 3) * m for _, w in shapes], dtype=idt,
                                device=device).view(-1, 1)
    # row of corner (x0, y0) of (b, m, level l) = (b S' + start_l + (y0 + 1)(W_l + 3) + x0 + 1)
    # M + m: the constant part per (b, m, l), shape (B, 1, M, L, 1)
    offset = torch.tensor([s + w + 4 for s, (_, w) in zip(starts, shapes)], dtype=idt,
                          device=device).view(1, 1, 1, -1, 1)
    if batch_index is None:
        batch = torch.arange(bs, dtype=idt, device=device).view(-1, 1, 1, 1, 1)
    else:
        batch = batch_index.to(idt)[:, :, None, None, None]
    const = (batch * total + offset) * m + torch.arange(m, dtype=idt,
                                                        device=device).view(1, 1, -1, 1, 1)
    attn = attention_weights.to(dtype)
    # out-of-place where an input may need a gradient (out= is not differentiable); under
    # no_grad no intermediate requires one, and the same values are written in place
    grad = table.requires_grad or pix_x.requires_grad or pix_y.requires_grad or attn.requires_grad

    def clamp(px, size):  # to [-1, size]: every corner lies in the bordered table
        px = px.to(dtype)
        px = px.nan_to_num(nan=-1.0) if grad else px.nan_to_num_(nan=-1.0)
        if isinstance(size, float):
            return px.clamp(-1.0, size) if grad else px.clamp_(-1.0, size)
        return torch.minimum(px.clamp(min=-1.0), size)

    px, py = clamp(pix_x, size_x), clamp(pix_y, size_y)
    x0, y0 = px.floor(), py.floor()
    fx, fy = px - x0, py - y0
    # bags of (b, q, m): 4 corners x L x P taps; weights / rows (B, Q, M, 4, L, P)
    wts = attn.new_empty(num_bags, num_query, m, 4, num_levels, num_points)
    idx = torch.empty(num_bags, num_query, m, 4, num_levels, num_points, dtype=idt,
                      device=device)
    lower = attn * fy  # attention x row weight of the y0 + 1 corners
    upper = attn - lower  # ... of the y0 corners
    for corner, row in ((0, upper), (2, lower)):
        if grad:  # out= is not differentiable
            right = row * fx
            wts[:, :, :, corner + 1] = right
            wts[:, :, :, corner] = row - right
        else:  # written in place: no temporaries
            torch.mul(row, fx, out=wts[:, :, :, corner + 1])
            torch.sub(row, wts[:, :, :, corner + 1], out=wts[:, :, :, corner])
    first = y0.to(idt).mul_(row_step).add_(const).add_(x0.to(idt), alpha=m)
    idx[:, :, :, 0] = first
    torch.add(first, m, out=idx[:, :, :, 1])
    torch.add(first, row_step, out=idx[:, :, :, 2])
    torch.add(idx[:, :, :, 2], m, out=idx[:, :, :, 3])
    taps = 4 * num_levels * num_points
    out = weighted_row_sum(table, idx.view(-1, taps), wts.view(-1, taps), backward)
    return out.view(num_bags, num_query, m * head_dims)


def ms_deform_attn_gather(value: torch.Tensor, spatial_shapes: SpatialShapes,
                          sampling_locations: torch.Tensor, attention_weights: torch.Tensor,
                          backward: str = 'auto') -> torch.Tensor:
    """:func:`tgrip.models.layers.ms_deform_attn_pytorch` as one weighted gather (same
    arguments, same result up to float rounding of the sums; see the module docstring).
    :class:`tgrip.models.layers.MSDeformAttn` calls :func:`gather_pixels` with pixel
    coordinates computed directly from its offsets (no normalised locations in between).

    Args:
        value, spatial_shapes, sampling_locations, attention_weights: as in
            :func:`tgrip.models.layers.ms_deform_attn_pytorch`.
        backward (str): the gather's backward (``weighted_row_sum``'s ``backward``).

    Returns:
        Tensor: (B, Q, M*D).
    """
    shapes = shape_list(spatial_shapes)
    check_shapes(shapes, value.shape[1], sampling_locations.shape[3])
    dtype = torch.promote_types(value.dtype, sampling_locations.dtype)  # see the reference
    size_x, size_y = level_sizes(shapes, dtype, value.device)
    loc = sampling_locations.to(dtype)
    return gather_pixels(value, shapes, (loc[..., 0] * size_x).sub_(0.5),
                         (loc[..., 1] * size_y).sub_(0.5), attention_weights,
                         backward=backward)
