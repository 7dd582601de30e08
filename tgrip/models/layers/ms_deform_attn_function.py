"""Multi-scale deformable attention: one function, the implementation named by ``impl``.

No installable library ships a deformable attention that runs on the CPU without compiled
extensions: mmcv's own "PyTorch fallback" lives in ``mmcv.ops.multi_scale_deform_attn``, whose
import loads the compiled ``mmcv._ext`` and therefore fails under mmcv-lite (our dependency).
The implementations (:data:`IMPLS`), all with the sampling convention of
:mod:`tgrip.models.layers.ms_deform_attn_reference` and the same result to float rounding:

- ``'gather'``: one weighted gather in pure PyTorch
  (:func:`tgrip.models.layers.ms_deform_attn_gather.ms_deform_attn_gather`), any device;
- ``'grid_sample'``: point-major ``F.grid_sample``
  (:func:`tgrip.models.layers.ms_deform_attn_grid.ms_deform_attn_grid`), whose ops all have
  standard ONNX equivalents (exported graphs);
- ``'reference'``: per-level ``F.grid_sample``
  (:func:`tgrip.models.layers.ms_deform_attn_reference.ms_deform_attn_pytorch`), the definition;
- ``'mmcv'``: mmcv's compiled CUDA kernel, where full mmcv is installed (never required);
- ``'auto'`` (default): ``'mmcv'`` for CUDA tensors where mmcv's kernel imports, else
  ``'gather'``.
"""
import functools

import torch

from .ms_deform_attn_gather import ms_deform_attn_gather
from .ms_deform_attn_grid import ms_deform_attn_grid
from .ms_deform_attn_reference import SpatialShapes, ms_deform_attn_pytorch, shape_list

__all__ = ['ms_deform_attn', 'IMPLS', 'check_impl', 'resolve_impl', 'mmcv_kernel']

IMPLS = ('auto', 'gather', 'grid_sample', 'reference', 'mmcv')


@functools.lru_cache(maxsize=None)
def mmcv_kernel():
    """mmcv's compiled ``MultiScaleDeformableAttnFunction``, or ``None`` (mmcv-lite, or no
    mmcv); the import is tried once."""
    try:
        from mmcv.ops.multi_scale_deform_attn import MultiScaleDeformableAttnFunction
    except Exception:  # mmcv-lite has no mmcv._ext; any import failure means "absent"
        return None
    return MultiScaleDeformableAttnFunction


def check_impl(impl: str) -> str:
    """``impl`` if it is one of :data:`IMPLS` (and ``'mmcv'`` only where mmcv's kernel
    imports), else ValueError / ImportError."""
    if impl not in IMPLS:
        raise ValueError(f'deformable attention impl must be one of {IMPLS}, got {impl!r}')
    if impl == 'mmcv' and mmcv_kernel() is None:
        raise ImportError("impl='mmcv' needs full mmcv with its compiled ops "
                          "(mmcv.ops.multi_scale_deform_attn); mmcv-lite has none: use 'auto' "
                          "or 'gather'")
    return impl


def resolve_impl(impl: str, value: torch.Tensor) -> str:
    """The implementation that runs for ``value``: ``'auto'`` resolved (see the module
    docstring); ``'mmcv'`` refuses non-CUDA tensors."""
    if impl == 'auto':
        return 'mmcv' if value.is_cuda and mmcv_kernel() is not None else 'gather'
    if impl == 'mmcv' and not value.is_cuda:
        raise ValueError(f"impl='mmcv' runs CUDA tensors only, got a {value.device.type} "
                         "tensor: use 'auto' or 'gather'")
    return check_impl(impl)


def _mmcv_attention(value, spatial_shapes, sampling_locations, attention_weights, im2col_step):
    """mmcv's kernel in the wider of the value / location dtypes (as the other forms)."""
    shapes_t = torch.as_tensor(shape_list(spatial_shapes), dtype=torch.long,
                               device=value.device)
    areas = shapes_t[:, 0] * shapes_t[:, 1]
    level_start = torch.cat([areas.new_zeros(1), areas.cumsum(0)[:-1]])
    dtype = torch.promote_types(value.dtype, sampling_locations.dtype)
    return mmcv_kernel().apply(value.to(dtype).contiguous(), shapes_t, level_start,
                               sampling_locations.to(dtype).contiguous(),
                               attention_weights.to(dtype).contiguous(), im2col_step)


def ms_deform_attn(value: torch.Tensor, spatial_shapes: SpatialShapes,
                   sampling_locations: torch.Tensor, attention_weights: torch.Tensor,
                   im2col_step: int = 64, impl: str = 'auto',
                   gather_backward: str = 'auto') -> torch.Tensor:
    """Multi-scale deformable attention by the implementation ``impl``.

    Args:
        value (Tensor): (B, S, M, D) per-head values of all levels, flattened level after level.
        spatial_shapes (Tensor | sequence): (L, 2) ``(H_l, W_l)`` per level.
        sampling_locations (Tensor): (B, Q, M, L, P, 2) normalised ``(x, y)``.
        attention_weights (Tensor): (B, Q, M, L, P).
        im2col_step (int): ``'mmcv'`` only: the kernel's im2col step.
        impl (str): one of :data:`IMPLS` (see the module docstring).
        gather_backward (str): ``'gather'`` only: its backward
            (:data:`tgrip.models.layers.weighted_row_sum.GATHER_BACKWARDS`).

    Returns:
        Tensor: (B, Q, M*D), in the wider of the value and location dtypes.
    """
    impl = resolve_impl(impl, value)
    if impl == 'mmcv':
        return _mmcv_attention(value, spatial_shapes, sampling_locations, attention_weights,
                               im2col_step)
    if impl == 'grid_sample':
        return ms_deform_attn_grid(value, spatial_shapes, sampling_locations, attention_weights)
    if impl == 'reference':
        return ms_deform_attn_pytorch(value, spatial_shapes, sampling_locations,
                                      attention_weights)
    return ms_deform_attn_gather(value, spatial_shapes, sampling_locations, attention_weights,
                                 backward=gather_backward)
