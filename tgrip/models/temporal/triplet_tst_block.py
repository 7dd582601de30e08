"""TripletTST block: temporal -> spatial -> temporal cross-attention over BEV patch tokens.

Hand-written (the authors' temporal step 5). The queries are updated through the three layers; the
keys/values are always the block's original tokens.
"""
from typing import Optional

from mmengine.model import BaseModule
from torch import Tensor

from .gated_transformer_layer import GatedTransformerLayer

__all__ = ['TripletTSTBlock']


class TripletTSTBlock(BaseModule):
    """Three :class:`GatedTransformerLayer` s: over T per patch, over P per frame, over T again.

    Args:
        dim (int): token width D.
        num_heads (int), mlp_ratio (float), attn_drop (float), mlp_drop (float),
        drop_path (float): passed to every layer.
    """

    def __init__(self,
                 dim: int,
                 num_heads: int = 8,
                 mlp_ratio: float = 4.0,
                 attn_drop: float = 0.1,
                 mlp_drop: float = 0.1,
                 drop_path: float = 0.1,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        kwargs = dict(dim=dim, num_heads=num_heads, mlp_ratio=mlp_ratio, attn_drop=attn_drop,
                      mlp_drop=mlp_drop, drop_path=drop_path)
        self.temporal_1 = GatedTransformerLayer(**kwargs)
        self.spatial = GatedTransformerLayer(**kwargs)
        self.temporal_2 = GatedTransformerLayer(**kwargs)

    @staticmethod
    def _temporal(layer: GatedTransformerLayer, query: Tensor, kv: Tensor) -> Tensor:
        b, t, p, d = query.shape
        out = layer(query.transpose(1, 2).reshape(b * p, t, d),
                    kv.transpose(1, 2).reshape(b * p, t, d))
        return out.view(b, p, t, d).transpose(1, 2)

    def forward(self, query: Tensor, kv: Tensor) -> Tensor:
        """Args:
            query (Tensor): (B, T_in, P, D) queries, P = patches per frame.
            kv (Tensor): (B, T_in, P, D) tokens.

        Returns:
            Tensor: (B, T_in, P, D) updated queries.
        """
        b, t, p, d = query.shape
        query = self._temporal(self.temporal_1, query, kv)
        query = self.spatial(query.reshape(b * t, p, d), kv.reshape(b * t, p, d)).view(b, t, p, d)
        return self._temporal(self.temporal_2, query, kv)
