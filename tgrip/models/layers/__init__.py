"""Reusable network layers: hand-written multi-scale deformable attention (pure PyTorch) and
the rewrites of CPU inference: the Winograd (NNPACK) 3x3 convolution, batch norm folded into
its convolution, the tanh GELU as a sigmoid."""
from .bn_folded_conv2d import BNFoldedConv2d, fold_batch_norms
from .fast_gelu_tanh import FastGELUTanh, use_fast_gelu
from .folded_batch_norm2d import FoldedBatchNorm2d, bn_folding_active
from .ms_deform_attn import MSDeformAttn
from .ms_deform_attn_3d import MSDeformAttn3D
from .ms_deform_attn_function import ms_deform_attn
from .ms_deform_attn_reference import ms_deform_attn_pytorch
from .winograd_conv2d import WinogradConv2d, nnpack_available, use_winograd_convs

__all__ = ['ms_deform_attn', 'ms_deform_attn_pytorch', 'MSDeformAttn', 'MSDeformAttn3D',
           'WinogradConv2d', 'use_winograd_convs', 'nnpack_available', 'BNFoldedConv2d',
           'fold_batch_norms', 'FoldedBatchNorm2d', 'bn_folding_active', 'FastGELUTanh',
           'use_fast_gelu']
