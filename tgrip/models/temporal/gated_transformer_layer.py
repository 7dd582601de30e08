"""Pre-norm cross-attention + SwiGLU transformer layer (BEVPredFormer's "gated transformer").

Hand-written (the authors' temporal step 6). ``q + DropPath(Attn(LN(q), LN(kv)))`` with one
LayerNorm shared by queries and keys/values, bias-free q/k/v projections, a Linear output
projection and ``F.scaled_dot_product_attention``; then ``x + DropPath(SwiGLU(LN(x)))`` and a
final LayerNorm. SwiGLU and DropPath are timm's (used through its API).
"""
from typing import Optional

import torch.nn.functional as F
from mmengine.model import BaseModule, constant_init, trunc_normal_init
from timm.layers import DropPath, SwiGLU
from torch import Tensor, nn

__all__ = ['GatedTransformerLayer']


class GatedTransformerLayer(BaseModule):
    """One cross-attention layer over token sequences.

    Args:
        dim (int): token width D.
        num_heads (int): attention heads (D must be divisible).
        mlp_ratio (float): SwiGLU hidden width = ``mlp_ratio * dim``.
        attn_drop (float): attention-probability dropout (train mode only).
        mlp_drop (float): dropout after the SwiGLU gate product (one dropout, before W2).
        drop_path (float): stochastic depth on both residual branches.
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
        if dim % num_heads:
            raise ValueError(f'GatedTransformerLayer: dim {dim} not divisible by {num_heads} heads')
        self.num_heads = num_heads
        self.attn_drop = attn_drop
        self.norm_attn = nn.LayerNorm(dim)  # shared by queries and keys/values
        self.to_q = nn.Linear(dim, dim, bias=False)
        self.to_k = nn.Linear(dim, dim, bias=False)
        self.to_v = nn.Linear(dim, dim, bias=False)
        self.proj = nn.Linear(dim, dim)
        self.norm_mlp = nn.LayerNorm(dim)
        self.mlp = SwiGLU(dim, int(dim * mlp_ratio), dim, drop=(mlp_drop, 0.0))
        self.drop_path = DropPath(drop_path) if drop_path > 0 else nn.Identity()
        self.norm_out = nn.LayerNorm(dim)
        self.init_weights()

    def init_weights(self) -> None:
        """trunc-normal(0.02) Linears with zero bias, unit LayerNorms.

        Overridden (not inherited) so that a later ``model.init_weights()`` by the runner does not
        reach timm's ``SwiGLU.init_weights`` and silently switch to a different init.
        """
        for module in self.modules():
            if isinstance(module, nn.Linear):
                trunc_normal_init(module, std=0.02, bias=0.0)
            elif isinstance(module, nn.LayerNorm):
                constant_init(module, 1.0, bias=0.0)

    def _split(self, x: Tensor) -> Tensor:
        n, length, dim = x.shape
        return x.view(n, length, self.num_heads, dim // self.num_heads).transpose(1, 2)

    def forward(self, query: Tensor, kv: Tensor) -> Tensor:
        """Args:
            query (Tensor): (N, L_q, D) sequences being updated.
            kv (Tensor): (N, L_kv, D) keys/values.

        Returns:
            Tensor: (N, L_q, D).
        """
        q_in, kv_in = self.norm_attn(query), self.norm_attn(kv)
        attn = F.scaled_dot_product_attention(
            self._split(self.to_q(q_in)), self._split(self.to_k(kv_in)),
            self._split(self.to_v(kv_in)),
            dropout_p=self.attn_drop if self.training else 0.0)
        attn = attn.transpose(1, 2).flatten(2)
        x = query + self.drop_path(self.proj(attn))
        x = x + self.drop_path(self.mlp(self.norm_mlp(x)))
        return self.norm_out(x)
