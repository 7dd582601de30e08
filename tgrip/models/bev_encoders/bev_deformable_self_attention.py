"""Per-frame deformable self-attention over the BEV queries (the authors' view-transform SA).

The compatibility counterpart of :class:`TemporalSelfAttention` for ``configs/official/``: it
reads no previous frame (frames are encoded independently, as in the released checkpoints), its
single value map is ``query + query_pos``, the deformable attention has its own output projection
and a further Linear (``mlp_out``) follows before dropout and the residual.

``ref_order='row_col'`` reproduces the authors' reference points, stacked as (row, column)
although deformable attention reads (x = column, y = row): each query's sampling pattern is
centred on the cell mirrored across the diagonal (their bug D). ``'xy'`` is the correct order.
"""
from typing import Optional, Sequence

import torch
from torch import nn

from tgrip.models.layers import MSDeformAttn
from tgrip.models.layers.ms_deform_attn import GATHER_CHUNK_POINTS
from tgrip.registry import MODELS

from .temporal_self_attention import bev_reference_points

__all__ = ['BEVDeformableSelfAttention']


@MODELS.register_module()
class BEVDeformableSelfAttention(nn.Module):
    """``query + dropout(mlp_out(MSDA(query + pos; value = query + pos)))``, one BEV level.

    Args:
        embed_dims (int): C.
        num_heads (int): M.
        num_points (int): P per head.
        dropout (float): on the output before the residual.
        ref_order (str): ``'xy'`` or ``'row_col'`` (see the module docstring).
        impl, gather_backward, gather_chunk_points: of the deformable attention, see
            :class:`tgrip.models.layers.MSDeformAttn` (``impl='grid_sample'``: exportable).
    """

    def __init__(self, embed_dims: int = 128, num_heads: int = 4, num_points: int = 8,
                 dropout: float = 0.1, ref_order: str = 'xy', impl: str = 'auto',
                 gather_backward: str = 'auto',
                 gather_chunk_points: Optional[int] = GATHER_CHUNK_POINTS):
        super().__init__()
        if ref_order not in ('xy', 'row_col'):
            raise ValueError(f"ref_order must be 'xy' or 'row_col', got {ref_order!r}")
        self.embed_dims = embed_dims
        self.ref_order = ref_order
        self.attn = MSDeformAttn(embed_dims=embed_dims, num_heads=num_heads, num_levels=1,
                                 num_points=num_points, output_proj=True, impl=impl,
                                 gather_backward=gather_backward,
                                 gather_chunk_points=gather_chunk_points)
        self.mlp_out = nn.Linear(embed_dims, embed_dims)
        self.dropout = nn.Dropout(dropout)

    def init_weights(self):
        self.attn.init_weights()
        self.mlp_out.reset_parameters()

    def forward(self, query: torch.Tensor, bev_shape: Sequence[int],
                prev_bev: Optional[torch.Tensor] = None,
                query_pos: Optional[torch.Tensor] = None,
                reference_points: Optional[torch.Tensor] = None) -> torch.Tensor:
        """
        Args:
            query (Tensor): (B, H*W, C), row-major.
            bev_shape (tuple[int, int]): (H, W).
            prev_bev: ignored (no temporal input; accepted for the layer interface).
            query_pos (Tensor, optional): (B, H*W, C) or (H*W, C).
            reference_points: ignored; the cell centres in ``ref_order`` are used.

        Returns:
            Tensor: (B, H*W, C).
        """
        bs, num_query, _ = query.shape
        height, width = (int(s) for s in bev_shape)
        if height * width != num_query:
            raise ValueError(f'bev_shape {height}x{width} does not match {num_query} queries')
        steer = query if query_pos is None else query + query_pos
        ref = bev_reference_points(height, width, query.device,
                                   torch.promote_types(query.dtype, torch.float32))
        if self.ref_order == 'row_col':
            ref = ref.flip(-1)
        ref = ref[None].expand(bs, -1, -1)
        out = self.attn(steer, ref, steer, [(height, width)])
        return query + self.dropout(self.mlp_out(out))
