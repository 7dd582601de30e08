"""Reusable network layers: hand-written multi-scale deformable attention (pure PyTorch) and
the inference rewrites of a loaded model (``tgrip.apis.optimize_for_inference``): batch norms
folded into their convolutions, the Winograd (NNPACK) 3x3 convolution, the tanh GELU as a
sigmoid."""
from .bn_folding import fold_batch_norms, folded_conv_parameters
from .fast_gelu_tanh import FastGELUTanh, use_fast_gelu
from .ms_deform_attn import MSDeformAttn
from .ms_deform_attn_3d import MSDeformAttn3D
from .ms_deform_attn_function import ms_deform_attn
from .ms_deform_attn_reference import ms_deform_attn_pytorch
from .replace_modules import replace_modules
from .winograd_conv2d import WinogradConv2d, nnpack_available, use_winograd_convs

__all__ = ['ms_deform_attn', 'ms_deform_attn_pytorch', 'MSDeformAttn', 'MSDeformAttn3D',
           'WinogradConv2d', 'use_winograd_convs', 'nnpack_available', 'fold_batch_norms',
           'folded_conv_parameters', 'FastGELUTanh', 'use_fast_gelu', 'replace_modules']
