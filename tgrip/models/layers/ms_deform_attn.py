"""Multi-scale deformable attention (MSDA): the core sampling function and the module.

Hand-written in pure PyTorch: the default CPU path is one weighted gather
(:func:`ms_deform_attn_gather`, ``F.embedding_bag``); :func:`ms_deform_attn_pytorch` (per-level
``F.grid_sample``) is the reference for checks, and ``sampling='grid_sample'`` (exported graphs)
runs :func:`tgrip.models.layers.ms_deform_attn_grid.ms_deform_attn_grid`. No installable
library ships a deformable attention that runs on CPU without compiled extensions: mmcv's own
"PyTorch fallback" lives in ``mmcv.ops.multi_scale_deform_attn``, whose import loads the
compiled ``mmcv._ext`` and therefore fails under mmcv-lite (our dependency). When full mmcv *is*
installed and the tensors are on CUDA, :func:`ms_deform_attn` dispatches to mmcv's compiled
kernel (guarded import, never required).

Sampling convention (shared with mmcv's kernel): a location ``(x, y)`` in ``[0, 1]^2`` addresses a
level of size ``(H, W)`` with ``align_corners=False`` semantics, i.e. the continuous pixel
coordinate is ``(x W - 0.5, y H - 0.5)``; ``((col + 0.5) / W, (row + 0.5) / H)`` is the centre of
cell ``(row, col)``. Bilinear interpolation, zeros outside the map. Locations are ``(x, y)`` =
(column, row) order (the authors' bug D stacked (row, column)).
"""
import math
from typing import List, NamedTuple, Optional, Sequence, Tuple, Union

import torch
import torch.nn.functional as F
from torch import nn

from tgrip.registry import MODELS

from .ms_deform_attn_grid import ms_deform_attn_grid
from .weighted_row_sum import weighted_row_sum

__all__ = ['ms_deform_attn', 'ms_deform_attn_pytorch',
           'ms_deform_attn_gather', 'gather_pixels', 'pixel_table', 'PixelTable',
           'use_gather_path', 'MSDeformAttn', 'SAMPLING_MODES']

SpatialShapes = Union[torch.Tensor, Sequence[Sequence[int]]]
# how MSDeformAttn samples: the fast CPU gather, or grid_sample only (exportable to ONNX)
SAMPLING_MODES = ('gather', 'grid_sample')

_MMCV_FUNCTION = None  # resolved lazily: None = not tried yet, False = unavailable


def _mmcv_function():
    """mmcv's compiled ``MultiScaleDeformableAttnFunction`` or ``None`` (mmcv-lite)."""
    global _MMCV_FUNCTION
    if _MMCV_FUNCTION is None:
        try:
            from mmcv.ops.multi_scale_deform_attn import \
                MultiScaleDeformableAttnFunction
            _MMCV_FUNCTION = MultiScaleDeformableAttnFunction
        except Exception:  # mmcv-lite has no mmcv._ext; any import failure means "absent"
            _MMCV_FUNCTION = False
    return _MMCV_FUNCTION or None


def _shape_list(spatial_shapes: SpatialShapes) -> List[Tuple[int, int]]:
    if isinstance(spatial_shapes, torch.Tensor):
        spatial_shapes = spatial_shapes.tolist()
    return [(int(h), int(w)) for h, w in spatial_shapes]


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
    shapes = _shape_list(spatial_shapes)
    bs, num_value, num_heads, head_dims = value.shape
    _, num_query, _, num_levels, num_points, _ = sampling_locations.shape
    _check_shapes(shapes, num_value, num_levels)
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


def _check_shapes(shapes, num_value: int, num_levels: int) -> None:
    if len(shapes) != num_levels:
        raise ValueError(f'spatial_shapes has {len(shapes)} levels, sampling_locations '
                         f'{num_levels}')
    if sum(h * w for h, w in shapes) != num_value:
        raise ValueError(f'value has {num_value} elements per head, spatial_shapes {shapes} '
                         f'sum to {sum(h * w for h, w in shapes)}')


def _level_sizes(shapes, dtype, device):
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
    _check_shapes(shapes, num_value, len(shapes))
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
                  batch_index: Optional[torch.Tensor] = None) -> torch.Tensor:
    """The core of :func:`ms_deform_attn_gather` on continuous pixel coordinates.

    Args:
        value (Tensor | PixelTable): (B, S, M, D), or its :func:`pixel_table` (reused by
            callers that gather for the queries in chunks).
        shapes (list[tuple[int, int]]): (H_l, W_l) per level.
        pix_x, pix_y (Tensor): (B, Q, M, L, P) pixel coordinates, pixel centres at integers
            (``x W_l - 0.5`` of a normalised x); overwritten when they need no gradient.
        attention_weights (Tensor): (B, Q, M, L, P).
        batch_index (Tensor, optional): (B, Q) integer, the batch element of ``value`` each
            query reads (``value`` then has any batch size B_v; the packed camera plan of
            :class:`tgrip.models.bev_encoders.SpatialCrossAttention`). Default: query batch b
            reads value batch b.

    Returns:
        Tensor: (B, Q, M*D).
    """
    num_bags, num_query, _, num_levels, num_points = pix_x.shape
    if isinstance(value, PixelTable):
        tab = value
        if tab.shapes != list(shapes):
            raise ValueError(f'pixel table of levels {tab.shapes}, asked for {shapes}')
    else:
        _check_shapes(shapes, value.shape[1], num_levels)
        tab = pixel_table(value, shapes, torch.promote_types(value.dtype, pix_x.dtype))
    bs, m, head_dims, total, starts = tab.batch, tab.heads, tab.head_dims, tab.total, tab.starts
    table = tab.table
    dtype = table.dtype
    device = table.device
    rows = table.shape[0]
    idt = torch.int32 if rows < 2 ** 31 else torch.int64
    size_x, size_y = _level_sizes(shapes, dtype, device)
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
    grad = torch.is_grad_enabled() and (table.requires_grad or pix_x.requires_grad or
                                        pix_y.requires_grad or attn.requires_grad)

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
    out = weighted_row_sum(table, idx.view(-1, taps), wts.view(-1, taps))
    return out.view(num_bags, num_query, m * head_dims)


def ms_deform_attn_gather(value: torch.Tensor, spatial_shapes: SpatialShapes,
                          sampling_locations: torch.Tensor,
                          attention_weights: torch.Tensor) -> torch.Tensor:
    """:func:`ms_deform_attn_pytorch` as one weighted gather (same arguments, same result up to
    float rounding of the sums; the default path of :func:`ms_deform_attn`).

    Bilinear sampling followed by the attention-weighted sum is, per query and head, a weighted
    sum of 4 L P value rows (the 4 corners of every sampling point). The corner weights
    (bilinear x attention) and row indices are computed elementwise on contiguous planes, and
    ``F.embedding_bag(mode='sum', per_sample_weights=...)`` gathers and sums the rows in one
    fused pass, with no (D, Q, P) intermediate. Zero padding outside the map: every level is
    copied into a table with a zero border (1 row / column before, 2 after) and the pixel
    coordinates are clamped to [-1, W] x [-1, H], so every corner index is valid and corners
    outside the map read zeros, as ``grid_sample(padding_mode='zeros')``. The values are read
    in their (B, S, M, D) layout (table row (b S' + s) M + m): no transpose of the values.
    Non-finite locations (NaN) are clamped like far-outside ones and read zeros.
    :class:`MSDeformAttn` calls :func:`gather_pixels` with pixel coordinates computed directly
    from its offsets (no normalised locations in between).
    """
    shapes = _shape_list(spatial_shapes)
    _check_shapes(shapes, value.shape[1], sampling_locations.shape[3])
    dtype = torch.promote_types(value.dtype, sampling_locations.dtype)  # see the reference
    size_x, size_y = _level_sizes(shapes, dtype, value.device)
    loc = sampling_locations.to(dtype)
    return gather_pixels(value, shapes, (loc[..., 0] * size_x).sub_(0.5),
                         (loc[..., 1] * size_y).sub_(0.5), attention_weights)


def use_gather_path(value: torch.Tensor) -> bool:
    """Whether :func:`ms_deform_attn` takes the weighted-gather path for this value tensor
    (everywhere but where mmcv's compiled kernel runs)."""
    return not (value.is_cuda and _mmcv_function() is not None)


def ms_deform_attn(value: torch.Tensor, spatial_shapes: SpatialShapes,
                   sampling_locations: torch.Tensor, attention_weights: torch.Tensor,
                   im2col_step: int = 64) -> torch.Tensor:
    """Multi-scale deformable attention; see :func:`ms_deform_attn_pytorch` for the shapes.

    Uses mmcv's compiled CUDA kernel when full mmcv is importable and ``value`` is a CUDA
    tensor (``im2col_step`` is only used there); otherwise the pure-PyTorch weighted gather
    (:func:`ms_deform_attn_gather`). The reference and the exported form are chosen by
    :class:`MSDeformAttn`'s ``sampling`` argument, not here.

    Returns:
        Tensor: (B, Q, M*D).
    """
    if value.is_cuda:
        fn = _mmcv_function()
        if fn is not None:
            shapes = _shape_list(spatial_shapes)
            shapes_t = torch.as_tensor(shapes, dtype=torch.long, device=value.device)
            areas = shapes_t[:, 0] * shapes_t[:, 1]
            level_start = torch.cat([areas.new_zeros(1), areas.cumsum(0)[:-1]])
            dtype = torch.promote_types(value.dtype, sampling_locations.dtype)
            return fn.apply(value.to(dtype).contiguous(), shapes_t, level_start,
                            sampling_locations.to(dtype).contiguous(),
                            attention_weights.to(dtype).contiguous(), im2col_step)
    return ms_deform_attn_gather(value, spatial_shapes, sampling_locations, attention_weights)


def head_directions(num_heads: int) -> torch.Tensor:
    """(M, 2) unit head directions ``(cos, sin)`` of ``2 pi m / M``, scaled so the larger
    component is 1 (the directions lie on the unit square, so axis-aligned heads start at whole
    cells)."""
    theta = torch.arange(num_heads, dtype=torch.float64) * (2.0 * math.pi / num_heads)
    dirs = torch.stack([theta.cos(), theta.sin()], -1)
    return dirs / dirs.abs().max(-1, keepdim=True)[0]


@MODELS.register_module()
class MSDeformAttn(nn.Module):
    """Multi-scale deformable attention module (Deformable-DETR / BEVFormer style), hand-written.

    Each query predicts, per head m, level l and point p, a sampling offset (in cells of level l)
    around its reference point and an attention weight (softmax over the L*P points of the head);
    the values (projected by ``value_proj``) are bilinearly sampled there and summed.

    Initialisation (BEVFormer style): offset weights 0 and bias = head direction m (see
    :func:`head_directions`) x (point index + 1), so at init each head looks along its own ray at
    1, 2, ..., P cells; attention weights 0 (uniform softmax); value / output projections Xavier
    uniform with zero bias.

    Args:
        embed_dims (int): C, value (and output) channels; must be divisible by ``num_heads``.
        num_heads (int): M.
        num_levels (int): L, number of value maps.
        num_points (int): P, sampling points per head and level.
        query_dims (int, optional): channels of the query that predicts offsets and weights
            (default ``embed_dims``; the temporal self-attention uses 2C).
        value_proj (bool): project the values with a Linear(C, C).
        output_proj (bool): project the output with a Linear(C, C).
        im2col_step (int): forwarded to mmcv's kernel when it is used.
        sampling (str): ``'gather'`` (default): the weighted-gather path on CPU
            (:func:`gather_pixels`; mmcv's kernel on CUDA when installed); ``'grid_sample'``:
            always the point-major ``F.grid_sample`` form (:func:`ms_deform_attn_grid`), whose
            ops all have standard ONNX equivalents (``GridSample``, opset >= 16), for exported
            graphs (``tools/deployment/export_onnx.py``). Same result to float rounding.
    """

    def __init__(self, embed_dims: int = 128, num_heads: int = 4, num_levels: int = 1,
                 num_points: int = 4, query_dims: Optional[int] = None, value_proj: bool = True,
                 output_proj: bool = True, im2col_step: int = 64, sampling: str = 'gather'):
        super().__init__()
        if sampling not in SAMPLING_MODES:
            raise ValueError(f'MSDeformAttn: sampling must be one of {SAMPLING_MODES}, got '
                             f'{sampling!r}')
        self.sampling_mode = sampling
        if embed_dims % num_heads:
            raise ValueError(f'embed_dims ({embed_dims}) must be divisible by num_heads '
                             f'({num_heads})')
        self.embed_dims = embed_dims
        self.num_heads = num_heads
        self.num_levels = num_levels
        self.num_points = num_points
        self.query_dims = query_dims or embed_dims
        self.im2col_step = im2col_step
        # sampling points per chunk of the inference gather (:meth:`gather`; None: one pass):
        # 2^18 = 4096 queries of the paper's temporal self-attention (64 points each)
        self.gather_chunk_points = 1 << 18
        self.sampling_offsets = nn.Linear(self.query_dims,
                                          num_heads * num_levels * num_points * 2)
        self.attention_weights = nn.Linear(self.query_dims, num_heads * num_levels * num_points)
        self.value_proj = nn.Linear(embed_dims, embed_dims) if value_proj else None
        self.output_proj = nn.Linear(embed_dims, embed_dims) if output_proj else None
        self.init_weights()

    def _offset_bias(self) -> torch.Tensor:
        """(M, L, P, 2) initial offsets: head direction x (point index + 1)."""
        dirs = head_directions(self.num_heads)[:, None, None, :]
        scale = torch.arange(1, self.num_points + 1, dtype=torch.float64)[None, None, :, None]
        return (dirs * scale).expand(self.num_heads, self.num_levels, self.num_points, 2)

    def init_weights(self):
        """(Re-)initialise as described in the class docstring."""
        nn.init.zeros_(self.sampling_offsets.weight)
        with torch.no_grad():
            self.sampling_offsets.bias.copy_(self._offset_bias().reshape(-1))
        nn.init.zeros_(self.attention_weights.weight)
        nn.init.zeros_(self.attention_weights.bias)
        for proj in (self.value_proj, self.output_proj):
            if proj is not None:
                nn.init.xavier_uniform_(proj.weight)
                nn.init.zeros_(proj.bias)

    @staticmethod
    def _normaliser(spatial_shapes: SpatialShapes, like: torch.Tensor) -> torch.Tensor:
        """(L, 2) ``(W_l, H_l)``: converts offsets in cells to normalised coordinates."""
        shapes = _shape_list(spatial_shapes)
        return torch.tensor([[w, h] for h, w in shapes], dtype=like.dtype, device=like.device)

    def planar_offsets(self, query: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """The sampling offsets (in cells) as two planes (B, Q, M, L, P): x and y.

        The same Linear as ``sampling_offsets`` with its output rows reordered (x rows, then y
        rows), so each plane is contiguous over (M, L, P) and the elementwise work of the
        gather path runs on unit-stride data instead of interleaved (x, y) pairs.
        """
        lin = self.sampling_offsets
        weight = lin.weight.view(-1, 2, lin.in_features).transpose(0, 1).reshape(
            -1, lin.in_features)
        bias = lin.bias.view(-1, 2).t().reshape(-1)
        out = F.linear(query, weight, bias).view(*query.shape[:-1], 2, self.num_heads,
                                                 self.num_levels, self.num_points)
        return out.select(-4, 0), out.select(-4, 1)

    def project_value(self, value: torch.Tensor,
                      value_padding_mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """(B, S, C) -> (B, S, M, C/M) after the optional value projection and masking."""
        if self.value_proj is not None:
            value = self.value_proj(value)
        if value_padding_mask is not None:
            value = value.masked_fill(value_padding_mask[..., None], 0.0)
        bs, num_value, _ = value.shape
        return value.view(bs, num_value, self.num_heads, self.embed_dims // self.num_heads)

    def _weights(self, query: torch.Tensor,
                 point_mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """(B, Q, M, L, P) attention weights, softmax over the L P points of a head
        (``point_mask``: unused here, see :class:`MSDeformAttn3D`)."""
        bs, num_query, _ = query.shape
        m, lv, p = self.num_heads, self.num_levels, self.num_points
        weights = self.attention_weights(query).view(bs, num_query, m, lv * p)
        return weights.softmax(-1).view(bs, num_query, m, lv, p)

    def sampling(self, query: torch.Tensor, reference_points: torch.Tensor,
                 shapes: List[Tuple[int, int]], point_mask: Optional[torch.Tensor] = None
                 ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Attention weights and pixel coordinates of the gather path.

        Args:
            query (Tensor): (B, Q, query_dims).
            reference_points (Tensor): (B, Q, 2) or (B, Q, L, 2) normalised ``(x, y)``.
            shapes (list[tuple[int, int]]): (H_l, W_l).
            point_mask: unused here (see :class:`MSDeformAttn3D`).

        Returns:
            tuple[Tensor, Tensor, Tensor]: softmax weights, pixel x and pixel y, each
            (B, Q, M, L, P); pixel = reference W - 0.5 + offset (in cells), straight from the
            offsets (no normalised locations in between).
        """
        weights = self._weights(query, point_mask)
        off_x, off_y = self.planar_offsets(query)  # (B, Q, M, L, P) each
        loc_dtype = torch.promote_types(reference_points.dtype, off_x.dtype)
        size_x, size_y = _level_sizes(shapes, loc_dtype, query.device)
        ref = reference_points.to(loc_dtype)
        ref = ref[:, :, None, None, None] if ref.dim() == 3 else ref[:, :, None, :, None]
        pix_x = off_x.to(loc_dtype) + (ref[..., 0] * size_x - 0.5)
        pix_y = off_y.to(loc_dtype) + (ref[..., 1] * size_y - 0.5)
        return weights, pix_x, pix_y

    def gather(self, query: torch.Tensor, reference_points: torch.Tensor, value: torch.Tensor,
               shapes: List[Tuple[int, int]],
               point_mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """The gather path: :meth:`sampling`, then :func:`gather_pixels`; (B, Q, C).

        ``value`` is (B, S, M, D) (projected). Without autograd the queries run in chunks of
        about ``gather_chunk_points`` sampling points over one :func:`pixel_table` (per query
        the work is independent; same arithmetic as one pass): a chunk's weight and index
        planes (4 MB at 2^18 points) are gathered from while still in cache, instead of being
        written whole (each (B, Q, M, L, P) plane of the paper's temporal self-attention
        holds 2.6 M values, 10 MB) and read back from memory.
        """
        bs, num_query = query.shape[:2]
        per_query = max(1, bs * self.num_heads * self.num_levels * self.num_points)
        step = num_query
        if not torch.is_grad_enabled() and self.gather_chunk_points is not None:
            step = max(1, self.gather_chunk_points // per_query)
        if step >= num_query:
            weights, pix_x, pix_y = self.sampling(query, reference_points, shapes, point_mask)
            return gather_pixels(value, shapes, pix_x, pix_y, weights)
        out = table = None
        for start in range(0, num_query, step):
            part = slice(start, start + step)
            weights, pix_x, pix_y = self.sampling(
                query[:, part], reference_points[:, part], shapes,
                None if point_mask is None else point_mask[:, part])
            if table is None:  # the dtype of the first chunk's pixels, as one pass has it
                table = pixel_table(value, shapes, torch.promote_types(value.dtype,
                                                                       pix_x.dtype))
                out = table.table.new_empty(bs, num_query, self.embed_dims)
            out[:, part] = gather_pixels(table, shapes, pix_x, pix_y, weights)
        return out

    def forward(self, query: torch.Tensor, reference_points: torch.Tensor, value: torch.Tensor,
                spatial_shapes: SpatialShapes,
                value_padding_mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """
        Args:
            query (Tensor): (B, Q, query_dims), predicts offsets and weights (add any positional
                embedding before calling).
            reference_points (Tensor): (B, Q, 2) or (B, Q, L, 2) normalised ``(x, y)``.
            value (Tensor): (B, S, C), the L levels flattened row-major one after the other.
            spatial_shapes (Tensor | sequence): (L, 2) ``(H_l, W_l)``.
            value_padding_mask (Tensor, optional): (B, S) bool, True = zero this value.

        Returns:
            Tensor: (B, Q, C) (no residual, no dropout).
        """
        bs, num_query, _ = query.shape
        m, lv, p = self.num_heads, self.num_levels, self.num_points
        v = self.project_value(value, value_padding_mask)
        if self.sampling_mode == 'gather' and use_gather_path(v):
            out = self.gather(query, reference_points, v, _shape_list(spatial_shapes))
        else:
            weights = self._weights(query)
            offsets = self.sampling_offsets(query).view(bs, num_query, m, lv, p, 2)
            if reference_points.dim() == 3:
                reference_points = reference_points[:, :, None, :].expand(-1, -1, lv, -1)
            loc_dtype = torch.promote_types(reference_points.dtype, offsets.dtype)
            offsets = offsets.to(loc_dtype)  # float32 locations even when offsets are bf16
            offsets = offsets / self._normaliser(spatial_shapes, offsets)[
                None, None, None, :, None]
            locations = reference_points[:, :, None, :, None, :].to(loc_dtype) + offsets
            if self.sampling_mode == 'grid_sample':
                out = ms_deform_attn_grid(v, spatial_shapes, locations, weights)
            else:
                out = ms_deform_attn(v, spatial_shapes, locations, weights, self.im2col_step)
        if self.output_proj is not None:
            out = self.output_proj(out)
        return out
