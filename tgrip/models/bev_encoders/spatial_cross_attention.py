"""Spatial cross-attention (SCA) of the BEVFormer encoder: BEV pillar queries read the camera
features where their anchors project. Hand-written on :class:`tgrip.models.layers.MSDeformAttn3D`.

Per camera only the queries with at least one valid anchor are attended (re-batched without any
Python loop over queries or cameras: a stable sort of the visibility flags puts each camera's
visible queries first, all B*N cameras run as one batch of the deformable attention, and the
results are added back per query). The sum over cameras is divided by the number of cameras
that see the query (clamped >= 1), then output projection, dropout and residual.

The re-batching (:meth:`SpatialCrossAttention.camera_plan`) depends only on the frame's anchor
projections, so the encoder computes it once per frame for all its layers. Queries are picked
and added back as rows of the flattened (B*Q, C) map (``index_select`` / ``index_add_``: the
same values as a ``gather`` / ``scatter_add_`` of an expanded view, read and written as whole
rows).

Two static-shape plans for exported graphs (``tools/deployment/export_onnx.py``), where the
number of queries a camera sees depends on the calibration and ego poses (graph inputs):

- ``plan_mode='packed'`` (the export default): the visible (camera, query) pairs of the frame,
  in (camera, query) order, packed into a fixed P = ``ceil(packed_pairs x Q)`` slots (``TopK``
  of the visibility flags); each slot samples its own camera (``camera_index`` of
  :class:`MSDeformAttn3D`) and the results are added back per query (``scatter_add``). On the
  nuScenes rig a frame has 1.0-1.15 Q pairs (each query is seen by one camera, a few by two),
  so P = 1.5 Q runs about a quarter of the dense plan's rows. More pairs than slots would drop
  queries: eager forwards raise, and exported graphs report the count (:meth:`pair_counts`)
  for the runtime to check;
- ``plan_mode='dense'``: every query in every camera (N Q rows), masked, summed over the
  cameras. No bound, several times the sampling work.

All plans give the same result to float rounding.
"""
import math
from typing import List, Optional, Sequence, Tuple

import torch
from torch import nn

from tgrip.models.layers import MSDeformAttn3D
from tgrip.registry import MODELS

__all__ = ['SpatialCrossAttention', 'PLAN_MODES']

# 'sparse': each camera's visible queries re-batched (data-dependent size); 'packed': the
# visible (camera, query) pairs in a bounded number of slots; 'dense': all queries in every
# camera, masked (the last two have static shapes: exportable)
PLAN_MODES = ('sparse', 'packed', 'dense')


@MODELS.register_module()
class SpatialCrossAttention(nn.Module):
    """Camera -> BEV deformable cross-attention over pillar anchors.

    Args:
        embed_dims (int): C (image features must have C channels too).
        num_heads (int): M.
        num_levels (int): L image feature levels.
        num_z_anchors (int): Z anchors per pillar.
        points_per_anchor (int): sampling offsets per anchor, head and level.
        dropout (float): on the projected output before the residual.
        mask_invalid_points (bool): anchors that do not project into a camera get no attention
            weight in that camera (see :class:`MSDeformAttn3D`).
        plan_mode (str): ``'sparse'`` (default, :meth:`camera_plan`), ``'packed'`` or
            ``'dense'`` (static shapes, for exported graphs; see the module docstring).
        packed_pairs (float): ``'packed'``: slots per frame as a multiple of Q (> 0).
        impl (str): the deformable attention's implementation (``'grid_sample'``: exportable),
            gather_backward (str) its gather's backward and gather_chunk_points (int, optional)
            its eval-mode query chunks (default None: one pass): see
            :class:`tgrip.models.layers.MSDeformAttn3D`.
    """

    def __init__(self, embed_dims: int = 128, num_heads: int = 4, num_levels: int = 1,
                 num_z_anchors: int = 8, points_per_anchor: int = 1, dropout: float = 0.1,
                 mask_invalid_points: bool = True, plan_mode: str = 'sparse',
                 impl: str = 'auto', packed_pairs: float = 1.5, gather_backward: str = 'auto',
                 gather_chunk_points: Optional[int] = None):
        super().__init__()
        if plan_mode not in PLAN_MODES:
            raise ValueError(f'SpatialCrossAttention: plan_mode must be one of {PLAN_MODES}, '
                             f'got {plan_mode!r}')
        if not packed_pairs > 0:
            raise ValueError(f'SpatialCrossAttention: packed_pairs must be > 0, got '
                             f'{packed_pairs!r}')
        self.plan_mode = plan_mode
        self.packed_pairs = float(packed_pairs)
        self.embed_dims = embed_dims
        self.num_levels = num_levels
        self.deformable_attention = MSDeformAttn3D(
            embed_dims=embed_dims, num_heads=num_heads, num_levels=num_levels,
            num_z_anchors=num_z_anchors, points_per_anchor=points_per_anchor,
            mask_invalid_points=mask_invalid_points, output_proj=False, impl=impl,
            gather_backward=gather_backward, gather_chunk_points=gather_chunk_points)
        self.output_proj = nn.Linear(embed_dims, embed_dims)
        self.dropout = nn.Dropout(dropout)
        self.init_weights()

    def init_weights(self):
        self.deformable_attention.init_weights()
        nn.init.xavier_uniform_(self.output_proj.weight)
        nn.init.zeros_(self.output_proj.bias)

    @staticmethod
    def flatten_img_feats(
            img_feats: Sequence[torch.Tensor]) -> Tuple[torch.Tensor, List[Tuple[int, int]]]:
        """Per-level (B, N, C, H_l, W_l) maps -> value (B, N, S, C), S = sum H_l W_l, and the
        spatial shapes [(H_l, W_l)]."""
        flat, shapes = [], []
        for feat in img_feats:
            bs, num_cams, ch, h, w = feat.shape
            flat.append(feat.flatten(3).transpose(2, 3))  # (B, N, H W, C)
            shapes.append((h, w))
        return torch.cat(flat, dim=2), shapes

    @staticmethod
    def camera_plan(reference_points_cam: torch.Tensor, bev_mask: torch.Tensor) -> dict:
        """Which queries each camera attends, from the frame's anchor projections.

        Args:
            reference_points_cam (Tensor): (B, N, Q, Z, 2), as in :meth:`forward`.
            bev_mask (Tensor): (B, N, Q, Z) bool.

        Returns:
            dict: ``index`` (B, N, K) long, each camera's visible queries first, in query order
            (K = the most any camera sees, >= 1); ``rows`` (B*N*K,) the same as rows of the
            flattened (B*Q, C) map; ``slot_ok`` (B, N, K) bool, slot k holds a visible query;
            ``filled`` the positions in B*N*K of those slots and ``filled_rows`` their rows;
            ``ref`` (B, N, K, Z, 2) and ``mask`` (B, N, K, Z) the anchors of those queries
            (mask False in empty slots); ``hits`` (B, Q) long, cameras that see each query
            (clamped >= 1).
        """
        bs, num_cams, num_query, num_z = bev_mask.shape
        visible = bev_mask.any(-1)  # (B, N, Q)
        counts = visible.sum(-1)  # (B, N)
        max_len = max(int(counts.max()) if counts.numel() else 0, 1)
        # Stable sort puts each camera's visible queries first, in query order.
        order = torch.argsort((~visible).to(torch.uint8), dim=-1, stable=True)
        index = order[..., :max_len]  # (B, N, K)
        slot_ok = torch.arange(max_len, device=bev_mask.device)[None, None] < counts[..., None]
        batch_start = torch.arange(bs, device=index.device)[:, None, None] * num_query
        ref = reference_points_cam.gather(
            2, index[..., None, None].expand(-1, -1, -1, num_z, 2))
        mask = bev_mask.gather(2, index[..., None].expand(-1, -1, -1, num_z))
        rows = (index + batch_start).reshape(-1)
        filled = slot_ok.reshape(-1).nonzero().squeeze(1)
        return dict(index=index, rows=rows, slot_ok=slot_ok, filled=filled,
                    filled_rows=rows[filled], ref=ref, mask=mask & slot_ok[..., None],
                    hits=visible.sum(1).clamp(min=1))

    def max_pairs(self, num_cams: int, num_query: int) -> int:
        """P, the slots of the packed plan for N cameras and Q queries (<= N Q)."""
        return min(num_cams * num_query, math.ceil(self.packed_pairs * num_query))

    @staticmethod
    def pair_counts(bev_mask: torch.Tensor) -> torch.Tensor:
        """(..., N, Q, Z) anchor mask -> (...) int64, the visible (camera, query) pairs."""
        return bev_mask.any(-1).flatten(-2).sum(-1)

    @staticmethod
    def packed_plan(reference_points_cam: torch.Tensor, bev_mask: torch.Tensor,
                    max_pairs: int) -> dict:
        """The visible (camera, query) pairs of a frame in ``max_pairs`` slots.

        Args:
            reference_points_cam (Tensor): (B, N, Q, Z, 2), as in :meth:`forward`.
            bev_mask (Tensor): (B, N, Q, Z) bool.
            max_pairs (int): P slots (<= N Q).

        Returns:
            dict: ``query_index`` / ``camera_index`` (B, P) int64 of each slot (visible pairs
            first, in (camera, query) order); ``ok`` (B, P) bool, the slot holds a visible
            pair; ``ref`` (B, P, Z, 2) and ``mask`` (B, P, Z) the slot's anchors (mask False in
            empty slots); ``hits`` (B, Q) cameras that see each query (clamped >= 1);
            ``pairs`` (B,) the visible pairs (more than P: queries were dropped).
        """
        bs, num_cams, num_query, num_z = bev_mask.shape
        total = num_cams * num_query
        if total >= 2 ** 24:  # the ranks below must be exact in float32
            raise ValueError(f'packed camera plan: N Q = {total} pairs exceed 2^24')
        visible = bev_mask.any(-1)  # (B, N, Q)
        # rank total..1 in (camera, query) order: TopK keeps the visible pairs first, in order
        rank = torch.arange(total, 0, -1, device=bev_mask.device, dtype=torch.float32)
        score, pair = (visible.reshape(bs, total).to(torch.float32) * rank).topk(
            min(int(max_pairs), total), dim=1)
        ok = score > 0
        ref = reference_points_cam.reshape(bs, total, num_z, 2).gather(
            1, pair[..., None, None].expand(-1, -1, num_z, 2))
        mask = bev_mask.reshape(bs, total, num_z).gather(1, pair[..., None].expand(-1, -1, num_z))
        return dict(query_index=pair % num_query, camera_index=pair // num_query, ok=ok,
                    ref=ref, mask=mask & ok[..., None], hits=visible.sum(1).clamp(min=1),
                    pairs=visible.reshape(bs, total).sum(1))

    def plan(self, reference_points_cam: torch.Tensor, bev_mask: torch.Tensor) -> Optional[dict]:
        """This module's plan of a frame (:meth:`camera_plan` or :meth:`packed_plan`; None
        for the dense plan), which the encoder shares between layers of equal :attr:`plan_key`.

        Raises:
            RuntimeError: packed plan, eager forward, more visible pairs than slots.
        """
        if self.plan_mode == 'sparse':
            return self.camera_plan(reference_points_cam, bev_mask)
        if self.plan_mode == 'dense':
            return None
        num_cams, num_query = bev_mask.shape[1:3]
        slots = self.max_pairs(num_cams, num_query)
        plan = self.packed_plan(reference_points_cam, bev_mask, slots)
        if not (torch.compiler.is_compiling() or torch.jit.is_tracing()):
            most = int(plan['pairs'].max())
            if most > slots:
                raise RuntimeError(
                    f'SpatialCrossAttention: {most} visible (camera, query) pairs, the packed '
                    f'plan has {slots} slots (packed_pairs={self.packed_pairs} x {num_query} '
                    f'queries); raise packed_pairs')
        return plan

    @property
    def plan_key(self) -> tuple:
        """Layers whose plans are interchangeable have equal keys."""
        return (self.plan_mode, self.packed_pairs if self.plan_mode == 'packed' else None)

    def forward(self, query: torch.Tensor, value: torch.Tensor,
                spatial_shapes: Sequence[Sequence[int]], reference_points_cam: torch.Tensor,
                bev_mask: torch.Tensor, query_pos: Optional[torch.Tensor] = None,
                plan: Optional[dict] = None) -> torch.Tensor:
        """
        Args:
            query (Tensor): (B, Q, C) BEV queries.
            value (Tensor): (B, N, S, C) flattened camera features (:meth:`flatten_img_feats`).
            spatial_shapes (sequence): (L, 2) ``(H_l, W_l)``.
            reference_points_cam (Tensor): (B, N, Q, Z, 2) normalised image ``(x, y)`` of every
                anchor in every camera.
            bev_mask (Tensor): (B, N, Q, Z) bool, True = the anchor projects into that image.
            query_pos (Tensor, optional): (B, Q, C) or (Q, C), added to the query that predicts
                offsets and weights.
            plan (dict, optional): :meth:`plan` of ``reference_points_cam`` and ``bev_mask``,
                when the caller shares it between layers; computed here if None. Not used by
                ``plan_mode='dense'``.

        Returns:
            Tensor: (B, Q, C) = query + dropout(output_proj(mean over the cameras that see it)).
        """
        bs, num_query, ch = query.shape
        num_cams = value.shape[1]
        if self.plan_mode == 'dense':
            return self._forward_dense(query, value, spatial_shapes, reference_points_cam,
                                       bev_mask, query_pos)
        if plan is None:
            plan = self.plan(reference_points_cam, bev_mask)
        if self.plan_mode == 'packed':
            return self._forward_packed(query, value, spatial_shapes, plan, query_pos)
        max_len = plan['index'].shape[-1]
        steer = query if query_pos is None else query + query_pos
        q = steer.reshape(bs * num_query, ch).index_select(0, plan['rows'])
        num_z = plan['ref'].shape[-2]
        out = self.deformable_attention(
            q.view(bs * num_cams, max_len, ch),
            plan['ref'].reshape(bs * num_cams, max_len, num_z, 2),
            value.reshape(bs * num_cams, value.shape[2], ch), spatial_shapes,
            point_mask=plan['mask'].reshape(bs * num_cams, max_len, num_z))
        # Only filled slots are added back (empty ones hold the output of a query without
        # valid anchors); index_add_ adds in index order, i.e. camera by camera for each query.
        # Selecting the filled rows reads far less than zeroing the empty ones by a broadcast.
        filled = out.reshape(bs * num_cams * max_len, ch).index_select(0, plan['filled'])
        summed = out.new_zeros(bs * num_query, ch).index_add_(
            0, plan['filled_rows'], filled).view(bs, num_query, ch)
        out = self.output_proj(summed / plan['hits'][..., None].to(out.dtype))
        return query + self.dropout(out)

    def _forward_packed(self, query: torch.Tensor, value: torch.Tensor,
                        spatial_shapes: Sequence[Sequence[int]], plan: dict,
                        query_pos: Optional[torch.Tensor]) -> torch.Tensor:
        """:meth:`forward` with the packed plan (:meth:`packed_plan`; shapes as there)."""
        bs, num_query, ch = query.shape
        steer = query if query_pos is None else query + query_pos
        slot_query = plan['query_index'][..., None].expand(-1, -1, ch)  # (B, P, C)
        out = self.deformable_attention(
            steer.expand(bs, -1, -1).gather(1, slot_query), plan['ref'], value,
            spatial_shapes, point_mask=plan['mask'], camera_index=plan['camera_index'])
        # where, not a multiply: an empty slot holds the output of a query without anchors
        out = torch.where(plan['ok'][..., None], out, out.new_zeros(()))
        summed = out.new_zeros(bs, num_query, ch).scatter_add(1, slot_query, out)
        out = self.output_proj(summed / plan['hits'][..., None].to(out.dtype))
        return query + self.dropout(out)

    def _forward_dense(self, query: torch.Tensor, value: torch.Tensor,
                       spatial_shapes: Sequence[Sequence[int]],
                       reference_points_cam: torch.Tensor, bev_mask: torch.Tensor,
                       query_pos: Optional[torch.Tensor]) -> torch.Tensor:
        """:meth:`forward` with the dense plan: every query in every camera (shapes as there)."""
        bs, num_query, ch = query.shape
        num_cams, num_z = value.shape[1], bev_mask.shape[-1]
        steer = query if query_pos is None else query + query_pos
        q = steer[:, None].expand(bs, num_cams, num_query, ch).reshape(bs * num_cams, num_query,
                                                                        ch)
        out = self.deformable_attention(
            q, reference_points_cam.reshape(bs * num_cams, num_query, num_z, 2),
            value.reshape(bs * num_cams, value.shape[2], ch), spatial_shapes,
            point_mask=bev_mask.reshape(bs * num_cams, num_query, num_z))
        visible = bev_mask.any(-1)  # (B, N, Q)
        # where, not a multiply: the output of a query without valid anchors is discarded
        out = torch.where(visible[..., None], out.view(bs, num_cams, num_query, ch),
                          out.new_zeros(()))
        hits = visible.sum(1).clamp(min=1)  # (B, Q) cameras that see each query
        out = self.output_proj(out.sum(1) / hits[..., None].to(out.dtype))
        return query + self.dropout(out)
