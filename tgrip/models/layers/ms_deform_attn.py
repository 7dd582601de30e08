"""The multi-scale deformable attention module (Deformable-DETR / BEVFormer style).

:class:`MSDeformAttn` predicts the sampling offsets and attention weights of its queries and
samples the values by the implementation its ``impl`` argument names (see
:mod:`tgrip.models.layers.ms_deform_attn_function`); on the gather path it computes pixel
coordinates straight from its offsets (:func:`gather_pixels`), otherwise normalised locations
for :func:`ms_deform_attn`.
"""
import math
from typing import List, Optional, Tuple

import torch
import torch.nn.functional as F
from torch import nn

from tgrip.registry import MODELS

from .ms_deform_attn_function import check_impl, ms_deform_attn, resolve_impl
from .ms_deform_attn_gather import gather_pixels, level_sizes, pixel_table
from .ms_deform_attn_reference import SpatialShapes, shape_list
from .weighted_row_sum import check_backward

__all__ = ['MSDeformAttn', 'head_directions']

# sampling points per chunk of the eval-mode gather (:meth:`MSDeformAttn.gather`): 2^18 = 4096
# queries of the paper's temporal self-attention (64 points each)
GATHER_CHUNK_POINTS = 1 << 18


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
        impl (str): the sampling implementation, one of
            :data:`tgrip.models.layers.ms_deform_attn_function.IMPLS`: ``'auto'`` (default:
            mmcv's kernel for CUDA tensors where full mmcv is installed, else ``'gather'``),
            ``'gather'`` (the weighted gather, :func:`gather_pixels`), ``'grid_sample'`` (the
            point-major ``F.grid_sample`` form, whose ops all have standard ONNX equivalents
            (``GridSample``, opset >= 16), for exported graphs:
            ``tools/deployment/export_onnx.py``), ``'reference'`` (per-level ``grid_sample``,
            the definition) or ``'mmcv'``. Same result to float rounding.
        gather_backward (str): the gather's backward, one of
            :data:`tgrip.models.layers.weighted_row_sum.GATHER_BACKWARDS` (default ``'auto'``;
            ``tools/benchmark.py --gather-backward`` times them).
        gather_chunk_points (int, optional): in eval mode the gather runs the queries in chunks
            of about this many sampling points (:meth:`gather`); None = one pass.
    """

    def __init__(self, embed_dims: int = 128, num_heads: int = 4, num_levels: int = 1,
                 num_points: int = 4, query_dims: Optional[int] = None, value_proj: bool = True,
                 output_proj: bool = True, im2col_step: int = 64, impl: str = 'auto',
                 gather_backward: str = 'auto',
                 gather_chunk_points: Optional[int] = GATHER_CHUNK_POINTS):
        super().__init__()
        self.impl = check_impl(impl)
        self.gather_backward = check_backward(gather_backward)
        if gather_chunk_points is not None and gather_chunk_points < 1:
            raise ValueError(f'MSDeformAttn: gather_chunk_points must be >= 1 or None, got '
                             f'{gather_chunk_points!r}')
        self.gather_chunk_points = gather_chunk_points
        if embed_dims % num_heads:
            raise ValueError(f'embed_dims ({embed_dims}) must be divisible by num_heads '
                             f'({num_heads})')
        self.embed_dims = embed_dims
        self.num_heads = num_heads
        self.num_levels = num_levels
        self.num_points = num_points
        self.query_dims = query_dims or embed_dims
        self.im2col_step = im2col_step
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
        shapes = shape_list(spatial_shapes)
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
        size_x, size_y = level_sizes(shapes, loc_dtype, query.device)
        ref = reference_points.to(loc_dtype)
        ref = ref[:, :, None, None, None] if ref.dim() == 3 else ref[:, :, None, :, None]
        pix_x = off_x.to(loc_dtype) + (ref[..., 0] * size_x - 0.5)
        pix_y = off_y.to(loc_dtype) + (ref[..., 1] * size_y - 0.5)
        return weights, pix_x, pix_y

    def gather(self, query: torch.Tensor, reference_points: torch.Tensor, value: torch.Tensor,
               shapes: List[Tuple[int, int]],
               point_mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """The gather path: :meth:`sampling`, then :func:`gather_pixels`; (B, Q, C).

        ``value`` is (B, S, M, D) (projected). In eval mode the queries run in chunks of
        about ``gather_chunk_points`` sampling points over one :func:`pixel_table` (per query
        the work is independent; same arithmetic as one pass): a chunk's weight and index
        planes (4 MB at 2^18 points) are gathered from while still in cache, instead of being
        written whole (each (B, Q, M, L, P) plane of the paper's temporal self-attention
        holds 2.6 M values, 10 MB) and read back from memory. Training mode runs one pass, so
        the backward sums each table row's gradient in one gather.
        """
        bs, num_query = query.shape[:2]
        per_query = max(1, bs * self.num_heads * self.num_levels * self.num_points)
        step = num_query
        if not self.training and self.gather_chunk_points is not None:
            step = max(1, self.gather_chunk_points // per_query)
        if step >= num_query:
            weights, pix_x, pix_y = self.sampling(query, reference_points, shapes, point_mask)
            return gather_pixels(value, shapes, pix_x, pix_y, weights,
                                 backward=self.gather_backward)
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
            out[:, part] = gather_pixels(table, shapes, pix_x, pix_y, weights,
                                         backward=self.gather_backward)
        return out

    def locations(self, query: torch.Tensor, reference_points: torch.Tensor,
                  spatial_shapes: SpatialShapes, point_mask: Optional[torch.Tensor] = None
                  ) -> Tuple[torch.Tensor, torch.Tensor]:
        """Attention weights (B, Q, M, L, P) and normalised sampling locations
        (B, Q, M, L, P, 2) of the implementations other than the gather (in the wider of the
        reference / offset dtypes: float32 locations even when the offsets are bf16)."""
        bs, num_query, _ = query.shape
        m, lv, p = self.num_heads, self.num_levels, self.num_points
        weights = self._weights(query, point_mask)
        offsets = self.sampling_offsets(query).view(bs, num_query, m, lv, p, 2)
        if reference_points.dim() == 3:
            reference_points = reference_points[:, :, None, :].expand(-1, -1, lv, -1)
        loc_dtype = torch.promote_types(reference_points.dtype, offsets.dtype)
        offsets = offsets.to(loc_dtype)
        offsets = offsets / self._normaliser(spatial_shapes, offsets)[None, None, None, :, None]
        locations = reference_points[:, :, None, :, None, :].to(loc_dtype) + offsets
        return weights, locations

    def attend(self, query: torch.Tensor, reference_points: torch.Tensor, value: torch.Tensor,
               spatial_shapes: SpatialShapes,
               point_mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """(B, Q, C) samples of the projected ``value`` (B, S, M, D) by ``impl`` (before the
        output projection): :meth:`gather`, or :meth:`locations` and :func:`ms_deform_attn`."""
        impl = resolve_impl(self.impl, value)
        if impl == 'gather':
            return self.gather(query, reference_points, value, shape_list(spatial_shapes),
                               point_mask)
        weights, locations = self.locations(query, reference_points, spatial_shapes, point_mask)
        return ms_deform_attn(value, spatial_shapes, locations, weights, self.im2col_step,
                              impl=impl)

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
        out = self.attend(query, reference_points, self.project_value(value, value_padding_mask),
                          spatial_shapes)
        if self.output_proj is not None:
            out = self.output_proj(out)
        return out
