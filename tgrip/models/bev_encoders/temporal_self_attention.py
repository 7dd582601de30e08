"""Temporal self-attention (TSA) of the BEVFormer encoder, hand-written on our own deformable
attention (:class:`tgrip.models.layers.MSDeformAttn`).

Grid convention: every frame's BEV lives in the *same* grid, the present (augmented) ego frame
(see :mod:`tgrip.models.bev_encoders.bevformer_encoder`). The previous frame's BEV is therefore
already aligned cell for cell with the current queries and needs no warp: ego-motion is applied
geometrically, when the pillars are projected into each frame's cameras. The reference point of
cell (r, c) is its own centre in both value maps.
"""
from typing import Optional, Sequence

import torch
from torch import nn

from tgrip.models.layers import MSDeformAttn
from tgrip.models.layers.ms_deform_attn import GATHER_CHUNK_POINTS
from tgrip.registry import MODELS

__all__ = ['TemporalSelfAttention', 'bev_reference_points']


def bev_reference_points(height: int, width: int, device=None, dtype=None) -> torch.Tensor:
    """(H*W, 2) normalised ``(x, y)`` = ``((c + 0.5) / W, (r + 0.5) / H)`` of every BEV cell,
    row-major (query index q = r W + c), i.e. the centre of the cell in a (H, W) value map.
    (x = column, y = row: the authors' bug D stacked (row, column).)"""
    rows = (torch.arange(height, device=device, dtype=dtype) + 0.5) / height
    cols = (torch.arange(width, device=device, dtype=dtype) + 0.5) / width
    yy, xx = torch.meshgrid(rows, cols, indexing='ij')
    return torch.stack([xx, yy], -1).reshape(-1, 2)


@MODELS.register_module()
class TemporalSelfAttention(nn.Module):
    """Deformable self-attention over ``[previous BEV, current query]`` (2 value "levels").

    Values: level 0 = the previous frame's BEV (``prev_bev``; the query itself for the oldest
    frame, which so attends to itself), level 1 = the current ``query + query_pos`` (the
    positional embedding enters the values too, so it is trained from the first step even though
    the offset / weight predictors start at zero). Offsets and weights are predicted from
    ``cat(prev_bev, query + query_pos)`` (2C channels), and one softmax runs over the 2 * P points
    of a head, so the model itself decides how much to read from the past versus the present
    (BEVFormer instead averages two separately normalised outputs). Output projection, dropout
    and residual.

    Args:
        embed_dims (int): C.
        num_heads (int): M.
        num_points (int): P per head and per value level.
        dropout (float): on the attention output before the residual.
        impl (str): the deformable attention's implementation (``'grid_sample'``: exportable),
            gather_backward (str) its gather's backward and gather_chunk_points (int, optional)
            its eval-mode query chunks: see :class:`tgrip.models.layers.MSDeformAttn`.
    """

    def __init__(self, embed_dims: int = 128, num_heads: int = 4, num_points: int = 8,
                 dropout: float = 0.1, impl: str = 'auto', gather_backward: str = 'auto',
                 gather_chunk_points: Optional[int] = GATHER_CHUNK_POINTS):
        super().__init__()
        self.embed_dims = embed_dims
        self.attn = MSDeformAttn(embed_dims=embed_dims, num_heads=num_heads, num_levels=2,
                                 num_points=num_points, query_dims=2 * embed_dims, impl=impl,
                                 gather_backward=gather_backward,
                                 gather_chunk_points=gather_chunk_points)
        self.dropout = nn.Dropout(dropout)

    def init_weights(self):
        self.attn.init_weights()

    def forward(self, query: torch.Tensor, bev_shape: Sequence[int],
                prev_bev: Optional[torch.Tensor] = None,
                query_pos: Optional[torch.Tensor] = None,
                reference_points: Optional[torch.Tensor] = None) -> torch.Tensor:
        """
        Args:
            query (Tensor): (B, H*W, C) current BEV queries, row-major.
            bev_shape (tuple[int, int]): (H, W).
            prev_bev (Tensor, optional): (B, H*W, C) previous frame's BEV in the same grid;
                None -> the query (oldest frame).
            query_pos (Tensor, optional): (B, H*W, C) or (H*W, C) positional embedding.
            reference_points (Tensor, optional): (B, H*W, 2) or (B, H*W, 2, 2) (per value level)
                normalised ``(x, y)``; default the cell centres (:func:`bev_reference_points`).

        Returns:
            Tensor: (B, H*W, C) = query + dropout(attention).
        """
        bs, num_query, _ = query.shape
        height, width = (int(s) for s in bev_shape)
        if height * width != num_query:
            raise ValueError(f'bev_shape {height}x{width} does not match {num_query} queries')
        if prev_bev is None:
            prev_bev = query
        current = query if query_pos is None else query + query_pos
        if reference_points is None:
            reference_points = bev_reference_points(
                height, width, query.device, torch.promote_types(query.dtype, torch.float32))
            reference_points = reference_points[None].expand(bs, -1, -1)
        value = torch.cat([prev_bev, current], dim=1)  # (B, 2 H W, C)
        out = self.attn(torch.cat([prev_bev, current], dim=-1), reference_points, value,
                        [(height, width), (height, width)])
        return query + self.dropout(out)
