"""Deformable attention for pillar queries: the sampling points are split over Z anchors.

Hand-written (see :mod:`tgrip.models.layers.ms_deform_attn_function` for why). Used by the spatial
cross-attention: a BEV query owns a pillar of Z 3D anchor points, each projected into a camera
image; each anchor gets its own 2D reference point and ``points_per_anchor`` sampling offsets
per head and level around it (the BEVFormer "MSDeformableAttention3D" idea), and one softmax runs
over all L * Z * points_per_anchor points of a head.
"""
from typing import List, Optional, Tuple

import torch

from tgrip.registry import MODELS

from .ms_deform_attn import MSDeformAttn, head_directions
from .ms_deform_attn_gather import gather_pixels, level_sizes
from .ms_deform_attn_grid import ms_deform_attn_grid
from .ms_deform_attn_reference import SpatialShapes, shape_list

__all__ = ['MSDeformAttn3D']


@MODELS.register_module()
class MSDeformAttn3D(MSDeformAttn):
    """Multi-scale deformable attention whose P = Z * K points are grouped by Z anchors.

    Point index p = z * K + k (anchor-major). Initial offset bias: head direction x (k + 1), the
    same for every anchor and level (with the default K = 1 each anchor's single point starts one
    cell from its reference along the head's direction). By default there is no output
    projection: the spatial cross-attention applies its own after averaging over cameras.

    Args:
        embed_dims (int): C.
        num_heads (int): M.
        num_levels (int): L image feature levels.
        num_z_anchors (int): Z anchors per pillar.
        points_per_anchor (int): K offsets per anchor, head and level.
        mask_invalid_points (bool): in :meth:`forward`, anchors flagged invalid by ``point_mask``
            get no attention weight (masked softmax). Off, they are sampled like the rest
            (BEVFormer); either way samples outside the image read zeros.
        value_proj, output_proj, im2col_step, impl, gather_backward: as in
            :class:`MSDeformAttn`; with ``camera_index`` (:meth:`forward`) ``impl`` must be
            ``'auto'`` / ``'gather'`` (the gather) or ``'grid_sample'``.
        gather_chunk_points (int, optional): as in :class:`MSDeformAttn`; default None, one
            pass (chunking the spatial cross-attention's queries did not pay on the CPU).
    """

    def __init__(self, embed_dims: int = 128, num_heads: int = 4, num_levels: int = 1,
                 num_z_anchors: int = 8, points_per_anchor: int = 1,
                 mask_invalid_points: bool = True, value_proj: bool = True,
                 output_proj: bool = False, im2col_step: int = 64, impl: str = 'auto',
                 gather_backward: str = 'auto', gather_chunk_points: Optional[int] = None):
        self.num_z_anchors = num_z_anchors
        self.points_per_anchor = points_per_anchor
        self.mask_invalid_points = mask_invalid_points
        super().__init__(embed_dims=embed_dims, num_heads=num_heads, num_levels=num_levels,
                         num_points=num_z_anchors * points_per_anchor, value_proj=value_proj,
                         output_proj=output_proj, im2col_step=im2col_step, impl=impl,
                         gather_backward=gather_backward,
                         gather_chunk_points=gather_chunk_points)

    def _offset_bias(self) -> torch.Tensor:
        dirs = head_directions(self.num_heads)[:, None, None, None, :]
        scale = torch.arange(1, self.points_per_anchor + 1, dtype=torch.float64)
        bias = dirs * scale[None, None, None, :, None]  # (M, 1, 1, K, 2)
        return bias.expand(self.num_heads, self.num_levels, self.num_z_anchors,
                           self.points_per_anchor, 2).reshape(self.num_heads, self.num_levels,
                                                              self.num_points, 2)

    def _weights(self, query: torch.Tensor,
                 point_mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """(B', Q, M, L, Z K) softmax weights; invalid anchors masked if ``mask_invalid_points``."""
        bs, num_query, _ = query.shape
        m, lv, z, k = self.num_heads, self.num_levels, self.num_z_anchors, self.points_per_anchor
        logits = self.attention_weights(query).view(bs, num_query, m, lv, z, k)
        if self.mask_invalid_points and point_mask is not None:
            keep = point_mask[:, :, None, None, :, None]
            logits = logits.masked_fill(~keep, torch.finfo(logits.dtype).min)
        weights = logits.view(bs, num_query, m, lv * z * k).softmax(-1)
        return weights.view(bs, num_query, m, lv, z * k)

    def sampling(self, query: torch.Tensor, reference_points: torch.Tensor,
                 shapes: List[Tuple[int, int]], point_mask: Optional[torch.Tensor] = None
                 ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """As :meth:`MSDeformAttn.sampling` with per-anchor reference points (B', Q, Z, 2) and
        the anchor mask (B', Q, Z); returns (B', Q, M, L, Z K) weights, pixel x, pixel y."""
        bs, num_query, _ = query.shape
        m, lv, z, k = self.num_heads, self.num_levels, self.num_z_anchors, self.points_per_anchor
        weights = self._weights(query, point_mask)
        off_x, off_y = self.planar_offsets(query)  # (B', Q, M, L, Z K)
        loc_dtype = torch.promote_types(reference_points.dtype, off_x.dtype)
        size_x, size_y = level_sizes(shapes, loc_dtype, query.device)
        if not isinstance(size_x, float):  # (L, 1) -> (L, 1, 1) over (Z, K)
            size_x, size_y = size_x[..., None], size_y[..., None]
        ref = reference_points.to(loc_dtype)[:, :, None, None, :, None, :]  # (B',Q,1,1,Z,1,2)
        shape = (bs, num_query, m, lv, z, k)
        pix_x = off_x.to(loc_dtype).view(shape) + (ref[..., 0] * size_x - 0.5)
        pix_y = off_y.to(loc_dtype).view(shape) + (ref[..., 1] * size_y - 0.5)
        return weights, pix_x.view(*shape[:4], z * k), pix_y.view(*shape[:4], z * k)

    def locations(self, query: torch.Tensor, reference_points: torch.Tensor,
                  spatial_shapes: SpatialShapes, point_mask: Optional[torch.Tensor] = None
                  ) -> Tuple[torch.Tensor, torch.Tensor]:
        """As :meth:`MSDeformAttn.locations` with per-anchor reference points (B', Q, Z, 2):
        (B', Q, M, L, Z K) weights and (B', Q, M, L, Z K, 2) locations."""
        bs, num_query, _ = query.shape
        m, lv, z, k = self.num_heads, self.num_levels, self.num_z_anchors, self.points_per_anchor
        weights = self._weights(query, point_mask)
        offsets = self.sampling_offsets(query).view(bs, num_query, m, lv, z, k, 2)
        loc_dtype = torch.promote_types(reference_points.dtype, offsets.dtype)
        offsets = offsets.to(loc_dtype)  # float32 locations even when offsets are bf16
        norm = self._normaliser(spatial_shapes, offsets)[None, None, None, :, None, None]
        ref = reference_points[:, :, None, None, :, None, :].to(loc_dtype)
        return weights, (ref + offsets / norm).view(bs, num_query, m, lv, z * k, 2)

    def forward(self, query: torch.Tensor, reference_points: torch.Tensor, value: torch.Tensor,
                spatial_shapes: SpatialShapes, point_mask: Optional[torch.Tensor] = None,
                value_padding_mask: Optional[torch.Tensor] = None,
                camera_index: Optional[torch.Tensor] = None) -> torch.Tensor:
        """
        Args:
            query (Tensor): (B', Q, C) (B' is typically B * N cameras).
            reference_points (Tensor): (B', Q, Z, 2) normalised image ``(x, y)`` of each anchor,
                shared by all levels (normalised coordinates do not depend on the stride).
            value (Tensor): (B', S, C) flattened image features of the L levels; with
                ``camera_index``: (B', N, S, C), the features of N cameras.
            spatial_shapes (Tensor | sequence): (L, 2) ``(H_l, W_l)``.
            point_mask (Tensor, optional): (B', Q, Z) bool, True = anchor projects into the
                image; used when ``mask_invalid_points``. A query without any valid anchor gets
                uniform weights (its output is meant to be discarded by the caller).
            value_padding_mask (Tensor, optional): (B', S) bool.
            camera_index (Tensor, optional): (B', Q) integer, the camera whose features each
                query reads (the packed camera plan of the spatial cross-attention).

        Returns:
            Tensor: (B', Q, C).
        """
        z = self.num_z_anchors
        if reference_points.shape[-2] != z:
            raise ValueError(f'reference_points has {reference_points.shape[-2]} anchors, '
                             f'expected num_z_anchors={z}')
        if camera_index is not None:
            return self._forward_cameras(query, reference_points, value, spatial_shapes,
                                         point_mask, camera_index)
        out = self.attend(query, reference_points, self.project_value(value, value_padding_mask),
                          spatial_shapes, point_mask if self.mask_invalid_points else None)
        if self.output_proj is not None:
            out = self.output_proj(out)
        return out

    def _forward_cameras(self, query: torch.Tensor, reference_points: torch.Tensor,
                         value: torch.Tensor, spatial_shapes: SpatialShapes,
                         point_mask: Optional[torch.Tensor],
                         camera_index: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` where query q of batch b reads camera ``camera_index[b, q]`` of
        ``value`` (B', N, S, C); the gather reads the camera's rows of one table, the
        grid_sample form a stack of the N maps (:func:`ms_deform_attn_grid`)."""
        if self.impl not in ('auto', 'gather', 'grid_sample'):
            raise ValueError(f"MSDeformAttn3D: camera_index needs impl 'auto', 'gather' or "
                             f"'grid_sample', got {self.impl!r}")
        bs, num_query, _ = query.shape
        num_cams, num_value = value.shape[1:3]
        shapes = shape_list(spatial_shapes)
        v = self.project_value(value.flatten(0, 1))  # (B' N, S, M, D)
        mask = point_mask if self.mask_invalid_points else None
        weights, pix_x, pix_y = self.sampling(query, reference_points, shapes, mask)
        if self.impl != 'grid_sample':  # the gather (no kernel takes camera_index)
            batch = camera_index + torch.arange(bs, device=query.device)[:, None] * num_cams
            out = gather_pixels(v, shapes, pix_x, pix_y, weights, batch_index=batch,
                                backward=self.gather_backward)
        else:
            size_x, size_y = level_sizes(shapes, pix_x.dtype, query.device)
            locations = torch.stack([(pix_x + 0.5) / size_x, (pix_y + 0.5) / size_y], -1)
            out = ms_deform_attn_grid(v.view(bs, num_cams, num_value, *v.shape[2:]), shapes,
                                      locations, weights, camera_index=camera_index)
        if self.output_proj is not None:
            out = self.output_proj(out)
        return out
