"""Reusable network layers: hand-written multi-scale deformable attention (pure PyTorch) and
the Winograd (NNPACK) 3x3 convolution of CPU inference."""
from .ms_deform_attn import MSDeformAttn, ms_deform_attn, ms_deform_attn_pytorch
from .ms_deform_attn_3d import MSDeformAttn3D
from .winograd_conv2d import WinogradConv2d, nnpack_available, use_winograd_convs

__all__ = ['ms_deform_attn', 'ms_deform_attn_pytorch', 'MSDeformAttn', 'MSDeformAttn3D',
           'WinogradConv2d', 'use_winograd_convs', 'nnpack_available']
