"""One BEVFormer encoder layer (post-norm): TSA -> norm -> SCA -> norm -> FFN -> norm."""
from typing import Optional, Sequence

import torch
from torch import nn

from tgrip.registry import MODELS

from .spatial_cross_attention import SpatialCrossAttention  # noqa: F401 (registers it)
from .temporal_self_attention import TemporalSelfAttention  # noqa: F401 (registers it)

__all__ = ['BEVFormerLayer']

FFN_DTYPES = (torch.float32, torch.float64)


@MODELS.register_module()
class BEVFormerLayer(nn.Module):
    """Temporal self-attention, spatial cross-attention and a feed-forward network, each with a
    residual (inside the attentions) followed by a LayerNorm.

    The two attentions are built through ``MODELS`` from ``dict(type='TemporalSelfAttention',
    embed_dims, num_heads, num_points=num_points_self, dropout)`` and ``dict(type=
    'SpatialCrossAttention', embed_dims, num_heads, num_levels, num_z_anchors,
    points_per_anchor=num_points_cross, dropout)``, updated with ``self_attn_cfg`` /
    ``cross_attn_cfg``, so a config can change their arguments or swap them for another
    registered module with the same forward interface. FFN: Linear(C, ffn_dims) -> ReLU ->
    Dropout -> Linear(ffn_dims, C) -> Dropout, plus the residual.

    Args:
        embed_dims (int): C.
        num_heads (int): heads of both attentions.
        num_points_self (int): TSA sampling points per head and value level.
        num_z_anchors (int): pillar anchors of the SCA.
        num_points_cross (int): SCA sampling points per anchor, head and level.
        num_feature_levels (int): image feature levels.
        ffn_dims (int): hidden width of the FFN.
        dropout (float): dropout of the attentions and the FFN.
        self_attn_cfg (dict, optional): overrides for the TSA config.
        cross_attn_cfg (dict, optional): overrides for the SCA config.
        ffn_chunk (int, optional): queries per chunk of the eval-mode feed-forward (see
            :meth:`feed_forward`; 512 = a 2 MB hidden block at ffn_dims 1024); None = always
            one pass (exported graphs).
    """

    def __init__(self, embed_dims: int = 128, num_heads: int = 4, num_points_self: int = 8,
                 num_z_anchors: int = 8, num_points_cross: int = 1, num_feature_levels: int = 1,
                 ffn_dims: int = 1024, dropout: float = 0.1,
                 self_attn_cfg: Optional[dict] = None, cross_attn_cfg: Optional[dict] = None,
                 ffn_chunk: Optional[int] = 512):
        super().__init__()
        for name, part in (('self_attn_cfg', self_attn_cfg), ('cross_attn_cfg', cross_attn_cfg)):
            if part and 'sampling' in part:  # the argument's former name
                raise ValueError(f"BEVFormerLayer: {name}.sampling is now called 'impl' "
                                 f"(impl={part['sampling']!r})")
        if ffn_chunk is not None and ffn_chunk < 1:
            raise ValueError(f'BEVFormerLayer: ffn_chunk must be >= 1 or None, got {ffn_chunk!r}')
        self.embed_dims = embed_dims
        tsa = dict(type='TemporalSelfAttention', embed_dims=embed_dims, num_heads=num_heads,
                   num_points=num_points_self, dropout=dropout)
        tsa.update(self_attn_cfg or {})
        sca = dict(type='SpatialCrossAttention', embed_dims=embed_dims, num_heads=num_heads,
                   num_levels=num_feature_levels, num_z_anchors=num_z_anchors,
                   points_per_anchor=num_points_cross, dropout=dropout)
        sca.update(cross_attn_cfg or {})
        self.self_attn = MODELS.build(tsa)
        self.cross_attn = MODELS.build(sca)
        self.ffn = nn.Sequential(
            nn.Linear(embed_dims, ffn_dims), nn.ReLU(inplace=True), nn.Dropout(dropout),
            nn.Linear(ffn_dims, embed_dims), nn.Dropout(dropout))
        self.norms = nn.ModuleList([nn.LayerNorm(embed_dims) for _ in range(3)])
        self.ffn_chunk = ffn_chunk

    def init_weights(self):
        """Re-initialise: the attentions' own init, PyTorch defaults for the FFN and norms."""
        for attn in (self.self_attn, self.cross_attn):
            if hasattr(attn, 'init_weights'):
                attn.init_weights()
        for m in list(self.ffn) + list(self.norms):
            if hasattr(m, 'reset_parameters'):
                m.reset_parameters()  # PyTorch's default init, as at construction

    def forward(self, query: torch.Tensor, bev_shape: Sequence[int], value: torch.Tensor,
                spatial_shapes: Sequence[Sequence[int]], reference_points_cam: torch.Tensor,
                bev_mask: torch.Tensor, prev_bev: Optional[torch.Tensor] = None,
                query_pos: Optional[torch.Tensor] = None,
                reference_points_bev: Optional[torch.Tensor] = None,
                camera_plan: Optional[dict] = None) -> torch.Tensor:
        """
        Args:
            query (Tensor): (B, H*W, C).
            bev_shape (tuple[int, int]): (H, W).
            value (Tensor): (B, N, S, C) flattened camera features of this frame.
            spatial_shapes (sequence): (L, 2) image level sizes.
            reference_points_cam (Tensor): (B, N, H*W, Z, 2) normalised pillar projections.
            bev_mask (Tensor): (B, N, H*W, Z) bool validity.
            prev_bev (Tensor, optional): (B, H*W, C) previous frame's BEV (same grid).
            query_pos (Tensor, optional): (B, H*W, C) or (H*W, C).
            reference_points_bev (Tensor, optional): TSA reference points, see
                :class:`TemporalSelfAttention`.
            camera_plan (dict, optional): :meth:`SpatialCrossAttention.plan` of this frame,
                shared by the encoder's layers (passed on as the SCA's ``plan``).

        Returns:
            Tensor: (B, H*W, C).
        """
        query = self.self_attn(query, bev_shape, prev_bev=prev_bev, query_pos=query_pos,
                               reference_points=reference_points_bev)
        query = self.norms[0](query)
        extra = {} if camera_plan is None else dict(plan=camera_plan)
        query = self.cross_attn(query, value, spatial_shapes, reference_points_cam, bev_mask,
                                query_pos=query_pos, **extra)
        query = self.norms[1](query)
        query = self.norms[2](query + self.feed_forward(query))
        return query

    def feed_forward(self, query: torch.Tensor) -> torch.Tensor:
        """``self.ffn(query)``, (B, Q, C) -> (B, Q, C).

        In eval mode without autocast, in chunks of ``ffn_chunk`` queries: the (Q, ffn_dims)
        hidden activation (160 MB at 200 x 200 cells) is then never allocated whole, so its
        pages are not faulted in again at every call, and bias, ReLU and the second matrix
        product read each chunk's block from cache. Same arithmetic per row (eval dropout is
        the identity; the result equals ``self.ffn`` to float rounding), differentiable (no
        ``out=``), so gradients also flow in eval mode. Training mode runs ``self.ffn``.
        """
        first, second = self.ffn[0], self.ffn[3]
        if (self.ffn_chunk is None or self.training
                or query.dtype not in FFN_DTYPES
                or torch.is_autocast_enabled(query.device.type)
                or first.weight.dtype != query.dtype):
            return self.ffn(query)
        flat = query.reshape(-1, query.shape[-1])
        out = torch.empty_like(flat)
        w1, w2 = first.weight.t(), second.weight.t()
        for start in range(0, flat.shape[0], self.ffn_chunk):
            hidden = torch.addmm(first.bias, flat[start:start + self.ffn_chunk], w1).relu_()
            out[start:start + self.ffn_chunk] = torch.addmm(second.bias, hidden, w2)
        return out.view_as(query)
