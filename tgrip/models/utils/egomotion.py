"""Torch ego-motion helpers: 4x4 rigid transforms -> FIERY-style 6-dof vectors.

A differentiable, device-agnostic twin of :func:`tgrip.geometry.egomotion.mat_to_pose_vec` (numpy):
same (tx, ty, tz, rx, ry, rz) layout and the same R = Rx(rx) Ry(ry) Rz(rz) decomposition, so the
model can build its ego-motion channels on the device from the packed ``ego_prev2cur`` matrices.
"""
import torch
from torch import Tensor

__all__ = ['mat_to_pose_vec', 'ego_motion_vectors']


def mat_to_pose_vec(mat: Tensor) -> Tensor:
    """(..., 4, 4) rigid transforms -> (..., 6) ``(tx, ty, tz, rx, ry, rz)`` (metres, radians)."""
    r = mat[..., :3, :3]
    rx = torch.atan2(-r[..., 1, 2], r[..., 2, 2])
    # sqrt of the sum of squares, not torch.hypot: ONNX has no hypot (the entries are <= 1)
    ry = torch.atan2(r[..., 0, 2], (r[..., 1, 2].square() + r[..., 2, 2].square()).sqrt())
    rz = torch.atan2(-r[..., 0, 1], r[..., 0, 0])
    return torch.cat([mat[..., :3, 3], torch.stack([rx, ry, rz], dim=-1)], dim=-1)


def ego_motion_vectors(ego_prev2cur: Tensor) -> Tensor:
    """Per-frame ego-motion channels of an input window.

    Args:
        ego_prev2cur (Tensor): (B, T_in, 4, 4) ego(t-1) -> ego(t), oldest frame first.

    Returns:
        Tensor: (B, T_in, 6) pose vectors in float32 (float64 inputs stay float64); entry t is
        the motion into frame t, and the oldest frame's entry is zero (FIERY / the authors: it has
        no previous frame inside the window), whatever matrix the packer put there.
    """
    if ego_prev2cur.dim() != 4 or ego_prev2cur.shape[-2:] != (4, 4):
        raise ValueError(f'ego_prev2cur must be (B, T_in, 4, 4), got {tuple(ego_prev2cur.shape)}')
    dtype = torch.promote_types(ego_prev2cur.dtype, torch.float32)
    vec = mat_to_pose_vec(ego_prev2cur.to(dtype))
    return torch.cat([torch.zeros_like(vec[:, :1]), vec[:, 1:]], dim=1)
